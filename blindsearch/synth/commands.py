"""``blindsearch synth``: generate a synthetic dataset of blind searches.

The output directory is a normal dataset (:func:`blindsearch.ingest.dataset.write_dataset`)
with, per frame, the ground truth real recordings lack (``belief_x/y/z``: the
demonstrator's own believed position; ``strategy``: what it was doing), per episode
``subject``, ``trial``, ``start_region``, ``style`` (JSON of the trial's parameters),
``risk``, ``turn``, ``reached``, ``path_length``; plus ``config.json`` (the resolved
configuration), ``synth_summary.json``, ``trajectories.png`` and, with ``--format``,
``export/<format>/`` (one file per episode, via :func:`blindsearch.ingest.export.export_dataset`).
Everything is built in a temporary directory and moved into place at the end.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

COLUMN_DOCS = {
    "belief_x": {"dtype": "float64", "unit": "m",
                 "description": "the demonstrator's own believed position (ground truth)"},
    "belief_y": {"dtype": "float64", "unit": "m",
                 "description": "the demonstrator's own believed position (ground truth)"},
    "belief_z": {"dtype": "float64", "unit": "m",
                 "description": "the demonstrator's own believed position (ground truth)"},
    "strategy": {"dtype": "str", "unit": "",
                 "description": "strategy of the action taken at this frame (ground truth)"},
    "confidence": {"dtype": "float64", "unit": "",
                   "description": "demonstrator's belief mass near its x_hat"},
    "corner_belief": {"dtype": "float64", "unit": "",
                      "description": "demonstrator's belief mass at the nearest corner"},
    "cmd_vx": {"dtype": "float64", "unit": "m/s", "description": "commanded hand velocity"},
    "cmd_vy": {"dtype": "float64", "unit": "m/s", "description": "commanded hand velocity"},
    "cmd_vz": {"dtype": "float64", "unit": "m/s", "description": "commanded hand velocity"},
    "s_corner": {"dtype": "float64", "unit": "", "description": "true touch sensation"},
    "s_edge": {"dtype": "float64", "unit": "", "description": "true touch sensation"},
    "s_surface": {"dtype": "float64", "unit": "", "description": "true touch sensation"},
    "s_air": {"dtype": "float64", "unit": "", "description": "true touch sensation"},
}


def synthesize(out: str | Path, *, scene: Any = None, subjects: int = 15, trials: int = 10,
               seed: int = 0, workers: int | None = 0, formats: tuple[str, ...] = (),
               fps: float | None = None, sim_rate: float | None = None,
               time_limit: float | None = None, regions: tuple[str, ...] | None = None,
               belief_backend: str = "filter", plot: bool = True) -> Path:
    """Simulate the protocol and write the dataset directory ``out`` (see module doc).

    Parameters
    ----------
    out : path
        Dataset directory (replaced only once the new one is complete).
    scene : Scene, path or None
        The map (default :meth:`Scene.default`).
    subjects, trials : int
        Protocol size (default 15 x 10 = 150 episodes).
    seed : int
        Seeds everything; the same seed gives the same dataset for any ``workers``.
    workers : int or None
        Processes (0 / None: all cores).
    formats : tuple of str
        Also export as these formats (``motive-csv``, ``mcap``, ``mcap-ros2``).
    fps, sim_rate, time_limit, regions, belief_backend
        See :class:`blindsearch.synth.protocol.ProtocolParams`.
    """
    from blindsearch.errors import BadInput
    from blindsearch.ingest.dataset import EpisodeRecord, write_dataset
    from blindsearch.outputs import atomic_directory, write_config, write_json
    from blindsearch.scene import Scene
    from blindsearch.synth.protocol import ProtocolParams, decimation, simulate
    from blindsearch.synth.summary import plot_trajectories, summarize_synth

    if scene is None:
        scene = Scene.default()
    elif not isinstance(scene, Scene):
        scene = Scene.load(scene)
    if subjects < 1 or trials < 1:
        raise BadInput("--subjects and --trials must be at least 1")
    from blindsearch.ingest.files import _check_out

    # Before the simulation: a wrong --out must not cost a minute first, and must never
    # replace someone's directory.
    _check_out(Path(out), "config.json", "a blindsearch dataset")
    params = ProtocolParams(subjects=int(subjects), trials=int(trials),
                            belief_backend=belief_backend)
    repl: dict[str, Any] = {}
    if fps is not None:
        repl["fps"] = float(fps)
    if sim_rate is not None:
        repl["sim_rate"] = float(sim_rate)
    if time_limit is not None:
        if not time_limit > 0:
            raise BadInput("--time-limit must be positive")
        repl["time_limit"] = float(time_limit)
    if regions:
        for r in regions:
            scene.start_region(r)  # BadInput naming the known regions
        repl["regions"] = tuple(regions)
    params = dataclasses.replace(params, **repl)
    try:
        decimation(params.fps, params.sim_rate)
    except ValueError as e:
        raise BadInput(str(e), where="options --fps/--sim-rate") from None
    if belief_backend not in ("filter", "tracker"):
        raise BadInput(f"unknown belief backend {belief_backend!r} (filter, tracker)")
    from blindsearch.ingest.export import FORMATS

    for f in formats:
        if f not in FORMATS:
            raise BadInput(f"unknown format {f!r} (use {', '.join(FORMATS)})",
                           where="option --format")

    episodes = simulate(scene, params, seed=seed, workers=workers)
    out = Path(out)
    config = {
        "command": "synth",
        "out": str(out),
        "seed": int(seed),
        "workers": workers,
        "formats": list(formats),
        "protocol": dataclasses.asdict(params),
        "scene": scene.to_dict(),
    }
    with atomic_directory(out) as tmp:
        write_dataset(tmp, [EpisodeRecord(f, m) for f, m in episodes], fps=params.fps,
                      scene=scene, column_docs=COLUMN_DOCS,
                      extra_info={"source": "blindsearch synth", "seed": int(seed),
                                  "synth": config["protocol"]})
        summary = summarize_synth(tmp)
        write_json(tmp / "synth_summary.json", summary)
        if plot:
            plot_trajectories(tmp, tmp / "trajectories.png")
        for f in formats:
            from blindsearch.ingest.export import export_dataset

            export_dataset(tmp, f, tmp / "export" / f, recorded_as=Path(out))
        write_config(tmp, config)
    return out


def _synth(args: argparse.Namespace) -> int:
    import json

    from blindsearch.synth.summary import format_synth_summary

    formats = tuple(f.strip() for f in (args.format or "").split(",") if f.strip())
    regions = tuple(r.strip() for r in (args.regions or "").split(",") if r.strip()) or None
    out = synthesize(args.out, scene=args.scene, subjects=args.subjects, trials=args.trials,
                     seed=args.seed, workers=args.workers, formats=formats, fps=args.fps,
                     sim_rate=args.sim_rate, time_limit=args.time_limit, regions=regions,
                     belief_backend=args.belief, plot=not args.no_plot)
    if not args.quiet:
        s = json.loads((Path(out) / "synth_summary.json").read_text())
        print(format_synth_summary(s))
        print(f"wrote {out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``synth`` to the ``blindsearch`` command line."""
    p = sub.add_parser(
        "synth", help="simulated blind demonstrators -> dataset",
        description="Simulate blind demonstrators (touch and drifting odometry only, each "
                    "acting on its own particle-filter belief) searching for the block; "
                    "write a dataset with ground-truth belief and strategy columns, a "
                    "summary and a trajectory plot.")
    p.add_argument("--out", required=True, metavar="DATASET", help="dataset directory to write")
    p.add_argument("--subjects", type=int, default=15, help="demonstrators (default 15)")
    p.add_argument("--trials", type=int, default=10, help="trials each (default 10)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--workers", type=int, default=0,
                   help="processes (default 0: all cores; 1: in this process)")
    p.add_argument("--format", metavar="F[,F]",
                   help="also export as motive-csv, mcap and/or mcap-ros2 (DATASET/export/F/)")
    p.add_argument("--scene", metavar="S", help="scene TOML (default: the original experiment)")
    p.add_argument("--fps", type=float, default=None,
                   help="recorded frame rate, Hz (default 10; must divide --sim-rate)")
    p.add_argument("--sim-rate", type=float, default=None,
                   help="demonstrator control rate, Hz (default 10)")
    p.add_argument("--time-limit", type=float, default=None,
                   help="seconds before an episode is given up (default 90)")
    p.add_argument("--regions", metavar="R[,R]",
                   help="start regions to rotate through (default: all of the scene's)")
    p.add_argument("--belief", default="filter", choices=("filter", "tracker"),
                   help="demonstrator belief summary: cheap (default) or the full tracker")
    p.add_argument("--no-plot", action="store_true", help="skip trajectories.png")
    p.add_argument("--quiet", action="store_true", help="print nothing")
    p.set_defaults(func=_synth)
