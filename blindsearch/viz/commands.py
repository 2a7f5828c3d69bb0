"""``blindsearch view PATH --rrd OUT.rrd``: a Rerun recording of a dataset, a model or a rollout.

What PATH is decides the view:

* a dataset directory (``meta/info.json``): the dataset view of ``--episode`` (default 0),
  with the belief overlay when ``--belief TRIPLES`` is given;
* a policy model (a directory with ``model.json``, or a model ``.npz`` / ``.json``): the
  model view;
* a rollout directory (``run_*/trajectory.parquet``) or one run directory: the rollout view
  of run ``--episode``.

The recording is written to ``--rrd`` (offline, the default); ``--spawn`` also opens the
viewer. ``--png`` writes a headless render of the same data. The resolved configuration
goes to ``OUT.rrd.config.json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from blindsearch.errors import BadInput


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "view", help="write a Rerun recording of a dataset, a model or a rollout",
        description=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("path", metavar="PATH", help="dataset dir, model, or rollout dir")
    p.add_argument("--rrd", metavar="OUT.rrd", help="recording to write (required unless "
                   "--spawn)")
    p.add_argument("--episode", type=int, default=0, metavar="E",
                   help="episode (dataset) or run (rollout) to show (default 0)")
    p.add_argument("--belief", metavar="TRIPLES", help="triples file: add the belief overlay "
                   "to a dataset view")
    p.add_argument("--no-particles", action="store_true",
                   help="with --belief: only the per-step summaries (no filter re-run)")
    p.add_argument("--model", metavar="MODEL", help="policy model for a rollout's modes "
                   "(default: the rollout config's)")
    p.add_argument("--particles-every", type=int, default=1, metavar="K",
                   help="log the particles of every K-th step only (default 1)")
    p.add_argument("--max-particles", type=int, default=1000, metavar="M",
                   help="at most M particles per step, evenly strided (default 1000; "
                   "0 = none)")
    p.add_argument("--scene", metavar="SCENE.toml", help="scene for a model or rollout "
                   "(default: the rollout's own, else the default scene)")
    p.add_argument("--png", metavar="OUT.png", help="also write a headless render")
    p.add_argument("--spawn", action="store_true", help="also open the Rerun viewer")
    p.set_defaults(func=run_view)


def detect_kind(path: str | Path) -> str:
    """"dataset", "model" or "rollout" for ``path``; :class:`BadInput` when none fits."""
    from blindsearch.viz.rollout_view import is_rollout_dir

    p = Path(path)
    if not p.exists():
        raise BadInput("no such file or directory", p)
    if p.is_dir() and (p / "meta" / "info.json").is_file():
        return "dataset"
    if p.is_dir() and (p / "model.json").is_file():
        return "model"
    if p.is_file() and p.suffix in (".npz", ".json"):
        if (p.parent / "model.json").is_file():  # MODEL/gmm.npz or MODEL/model.json
            return "model"
        header = p if p.suffix == ".json" else p.with_suffix(".json")
        from blindsearch.inputs import read_json_object

        fmt = read_json_object(header).get("format") if header.is_file() else None
        if fmt == "blindsearch-policy-model":
            return "model"
    if p.is_dir() and is_rollout_dir(p):
        return "rollout"
    raise BadInput("not a dataset (meta/info.json), a policy model (model.json) or a rollout "
                   "directory (run_*/trajectory.parquet)", p)


def run_view(args: argparse.Namespace) -> int:
    from blindsearch.outputs import write_config

    if args.rrd is None and not args.spawn:
        raise BadInput("give --rrd OUT.rrd (or --spawn to open the viewer)", None, "--rrd")
    if args.particles_every < 1:
        raise BadInput("--particles-every must be >= 1", None, "--particles-every")
    if args.max_particles < 0:
        raise BadInput("--max-particles must be >= 0", None, "--max-particles")
    kind = detect_kind(args.path)
    scene = None
    if args.scene:
        from blindsearch.scene import Scene

        scene = Scene.load(args.scene)
    common = {"spawn": args.spawn, "png": args.png}
    out = args.rrd
    if kind == "dataset":
        from blindsearch.viz.dataset_view import record_dataset

        if args.model:
            raise BadInput("--model applies to a rollout, not a dataset", None, "--model")
        record_dataset(args.path, out, episode=args.episode, triples=args.belief,
                       particles=not args.no_particles, particles_every=args.particles_every,
                       max_particles=args.max_particles, **common)
    elif kind == "model":
        from blindsearch.viz.model_view import record_model

        if args.belief:
            raise BadInput("--belief applies to a dataset, not a model", None, "--belief")
        mp = Path(args.path)
        if mp.is_file() and (mp.parent / "model.json").is_file():
            mp = mp.parent  # a file of a model directory: load the directory
        record_model(mp, out, scene=scene, **common)
    else:
        from blindsearch.viz.rollout_view import record_rollout

        if args.belief:
            raise BadInput("--belief applies to a dataset, not a rollout", None, "--belief")
        record_rollout(args.path, out, run=args.episode, model=args.model, scene=scene,
                       particles_every=args.particles_every,
                       max_particles=args.max_particles, **common)
    if out is not None:
        write_config(out, {"command": "view", "kind": kind, "path": str(args.path),
                           "rrd": str(out), "episode": args.episode, "belief": args.belief,
                           "particles": not args.no_particles, "model": args.model,
                           "particles_every": args.particles_every,
                           "max_particles": args.max_particles, "scene": args.scene,
                           "png": args.png, "spawn": args.spawn})
        print(f"wrote {out} ({kind} view); open it with: rerun {out}")
    return 0
