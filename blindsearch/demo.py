"""``blindsearch demo``: the whole pipeline on built-in defaults, from a fresh install.

1. **synth**: simulated blind demonstrators on the default scene -> a dataset;
2. **belief**: reconstruct each demonstrator's belief -> training triples;
3. **fit**: the segmented, BIC-selected 7-D policy GMM;
4. **rollout**: a few closed-loop runs per controller (gmr, gmr-plain, greedy, hybrid,
   infogain; and the authors' ``model_full`` with ``--reference-model DIR``), one start
   region after another, on the simulated WAM (or ``--arm point``);
5. **recordings**: a Rerun recording (``.rrd``) of every view, with its headless PNG render,
   under ``OUT/viz/`` (:func:`blindsearch.viz.record_demo`): ``dataset.rrd`` (demonstration
   0 with its reconstructed belief: particles re-run, belief GMM, U), ``model.rrd`` (the
   policy GMM and its conditional modes) and ``rollout_<controller>.rrd`` (run 0 of each
   controller: the arm, true tip vs belief, particles, active modes). Open one with
   ``rerun OUT/viz/model.rrd``. ``--no-recordings`` skips this stage;
6. a short table (success rate, median path length and time of the successful runs, wall
   time per controller) and where everything was written.

Everything goes under ``--out`` (default ``blindsearch-demo``), built under a temporary
sibling and moved into place at the end, with ``config.json`` (the resolved settings, the
recordings written and the seconds of each stage). The recordings are written inside that
temporary directory too, so they appear (or not) with the rest.

Choices where the issues are silent: each rollout recording draws the modes of the model
that rollout ran (``model`` for gmr / gmr-plain / hybrid, the authors' model for the
reference run, none for greedy and infogain, which use no policy), not the demo's model for
all; the rollouts keep ``record_particles`` particles every 10th belief step (the loop's
default stride) so that their recordings show the cloud; the animated run is run 0 (the
first start region), every run's path is drawn.
``--quick`` shrinks every stage (fewer demonstrations, particles, components, runs) for a
smoke test. Every random choice is seeded from ``--seed``.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from blindsearch.errors import BadInput


@dataclass(frozen=True)
class DemoSettings:
    """Sizes of every stage (the defaults are the full demo; :meth:`quick` the smoke test).

    ``subjects x trials`` demonstrations (regions rotating), ``particles`` for both the
    reconstruction and the robot's filter, policy K up to ``k_max`` per segment,
    ``runs_per_region`` runs per start region per controller, ``time_budget`` simulated
    seconds per run; ``record_particles`` particles kept per recorded belief step of a
    rollout (for its recording; 0 = none).
    """

    subjects: int = 8
    trials: int = 8
    particles: int = 500
    k_max: int = 20
    runs_per_region: int = 1
    time_budget: float = 90.0
    belief_every: int = 2
    record_particles: int = 300

    @classmethod
    def quick(cls) -> DemoSettings:
        return cls(subjects=3, trials=4, particles=150, k_max=6, runs_per_region=1,
                   time_budget=20.0, belief_every=4, record_particles=150)


DEMO_CONTROLLERS = ("gmr", "gmr-plain", "greedy", "hybrid", "infogain")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``demo`` to the ``blindsearch`` command line."""
    p = subparsers.add_parser(
        "demo", help="the whole pipeline on built-in defaults (synth -> belief -> fit -> "
                     "rollouts), with a summary table",
        description="Synthesise blind demonstrations, reconstruct their beliefs, fit the "
                    "policy, run a few closed-loop searches per controller and print a "
                    "table. Needs no input file.")
    p.add_argument("--out", type=Path, default=Path("blindsearch-demo"),
                   help="output directory (default ./blindsearch-demo; replaced)")
    p.add_argument("--reference-model", type=Path, default=None, metavar="DIR",
                   help="also run the authors' model (a folder with mu/sigma/pi.txt, "
                        "e.g. .../chambrier2013/model_full)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--quick", action="store_true", help="a much smaller, faster run")
    p.add_argument("--workers", type=int, default=0,
                   help="worker processes (0: all cores; default)")
    p.add_argument("--arm", choices=("wam", "point"), default=None,
                   help="embodiment for the rollouts (default: the WAM when available)")
    p.add_argument("--runs-per-region", type=int, default=None,
                   help="rollouts per start region and controller (default 1)")
    p.add_argument("--no-recordings", dest="recordings", action="store_false",
                   help="do not write the Rerun recordings (OUT/viz/*.rrd and their PNGs)")
    p.set_defaults(func=cmd_demo)


def _synthesise(scene: Any, settings: DemoSettings, seed: int, workers: int | None,
                out: Path) -> Path:
    """Synthetic demonstrations -> ``out`` (a dataset directory)."""
    from blindsearch.synth import synthesize

    synthesize(out, scene=scene, subjects=settings.subjects, trials=settings.trials, seed=seed,
               workers=workers)
    return out


def run_demo(out: str | Path, *, reference_model: str | Path | None = None, seed: int = 0,
             quick: bool = False, workers: int | None = 0, arm: str | None = None,
             runs_per_region: int | None = None, settings: DemoSettings | None = None,
             recordings: bool = True, log: Any = None) -> Any:
    """Run the demo pipeline into ``out``; returns the summary table (a DataFrame).

    ``settings`` overrides the stage sizes (default :class:`DemoSettings`, or
    :meth:`DemoSettings.quick` with ``quick``); ``recordings`` writes the Rerun recordings
    under ``out/viz`` (the table's attribute ``table.attrs["recordings"]`` lists them,
    relative to ``out``); ``log`` is a callable for progress lines (default: print to
    stderr).
    """
    import pandas as pd

    from blindsearch.belief.reconstruct import reconstruct_dataset
    from blindsearch.control.arm import default_arm
    from blindsearch.control.rollout import aggregate, run_rollouts
    from blindsearch.models import fit_policy, import_chambrier, save
    from blindsearch.outputs import atomic_directory, write_config
    from blindsearch.scene import Scene

    say = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    if settings is None:
        settings = DemoSettings.quick() if quick else DemoSettings()
    if runs_per_region is not None:
        if runs_per_region < 1:
            raise BadInput("--runs-per-region must be at least 1")
        settings = replace(settings, runs_per_region=runs_per_region)
    ref = None
    if reference_model is not None:
        ref = Path(reference_model)
        if not (ref / "mu.txt").is_file() and not (ref / "mu.mat").is_file():
            raise BadInput("not an authors' model folder (no mu.txt)", ref)
    arm = arm or default_arm()
    scene = Scene.default()
    out = Path(out)
    times: dict[str, float] = {}
    tables = []
    stages = 5 if recordings else 4
    rrds: list[str] = []
    with atomic_directory(out) as tmp:
        t0 = time.perf_counter()
        say(f"[1/{stages}] synth: {settings.subjects} subjects x {settings.trials} trials")
        ds = _synthesise(scene, settings, seed, workers, tmp / "dataset")
        times["synth"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        say(f"[2/{stages}] belief: reconstructing with {settings.particles} particles")
        triples = reconstruct_dataset(ds, tmp / "triples.parquet",
                                      n_particles=settings.particles, seed=seed,
                                      workers=workers, show_progress=False)
        times["belief"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        say(f"[3/{stages}] fit: policy GMM, K up to {settings.k_max} per segment")
        model, report = fit_policy(triples, k_max=settings.k_max, seed=seed, workers=workers,
                                   scene_name=scene.name,
                                   source=str(tmp / "triples.parquet"))
        save(model, tmp / "model")
        times["fit"] = time.perf_counter() - t0
        say(f"      {model.n_components} components")

        runs = settings.runs_per_region * len(scene.start_regions)
        episode = {"n_particles": settings.particles, "time_budget": settings.time_budget,
                   "belief_every": settings.belief_every}
        if recordings and settings.record_particles > 0:
            episode["record_particles"] = settings.record_particles
        jobs: list[tuple[str, str, Any]] = [(c, c, tmp / "model") for c in DEMO_CONTROLLERS]
        rollout_dirs: list[Path] = []
        if ref is not None:
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                authors = import_chambrier(ref)
            save(authors, tmp / "reference_model")
            jobs.append(("gmr (authors' model)", "gmr", tmp / "reference_model"))
        say(f"[4/{stages}] rollouts: {runs} per controller on the {arm}")
        for label, name, model_dir in jobs:
            t0 = time.perf_counter()
            dirname = "rollouts/" + (name if label == name else "gmr-reference")
            tab = run_rollouts(str(model_dir) if name in ("gmr", "gmr-plain", "hybrid")
                               else None, name, runs, tmp / dirname, scene=scene, seed=seed,
                               workers=workers, arm=arm, episode=episode)
            rollout_dirs.append(tmp / dirname)
            wall = time.perf_counter() - t0
            agg = aggregate(tab)
            agg["controller"] = label
            agg["wall_s"] = wall
            tables.append(agg)
            say(f"      {label}: {int(tab['reached'].sum())}/{len(tab)} reached "
                f"({wall:.0f} s)")
        times["rollouts"] = sum(float(t["wall_s"].iloc[0]) for t in tables)
        if recordings:
            t0 = time.perf_counter()
            say(f"[5/5] recordings: dataset, model and {len(rollout_dirs)} rollouts -> viz/")
            rrds = [p.relative_to(tmp).as_posix()
                    for p in _record(tmp, rollout_dirs, settings.record_particles)]
            times["recordings"] = time.perf_counter() - t0
            for t, d in zip(tables, rollout_dirs, strict=True):
                # the file record_demo names after the rollout directory
                t["recording"] = f"viz/rollout_{d.name}.rrd"
        table = pd.concat(tables, ignore_index=True)
        table.attrs["recordings"] = rrds
        from blindsearch.outputs import atomic_path

        with atomic_path(tmp / "summary.csv") as f:
            table.to_csv(f, index=False)
        write_config(tmp, {"command": "demo", "seed": seed, "quick": quick, "arm": arm,
                           "settings": settings.__dict__, "workers": workers,
                           "reference_model": str(ref) if ref else None,
                           "controllers": [j[0] for j in jobs], "stage_seconds": times,
                           "recordings": rrds,
                           "policy_components": model.n_components,
                           "fit_report": report.to_dict()})
    return table


def _record(tmp: Path, rollout_dirs: list[Path], max_particles: int) -> list[Path]:
    """The Rerun recordings (and PNGs) of the demo's outputs under ``tmp/viz``.

    Two calls of :func:`blindsearch.viz.record_demo`: the dataset and model views with the
    demo's model, then the rollouts with ``model=None``, so that each rollout's modes are
    drawn from the model named in its own ``config.json`` (the reference run's is the
    authors' model, greedy and infogain have none) rather than from the demo's model.
    """
    from blindsearch.viz import record_demo

    viz = tmp / "viz"
    dec = {"max_particles": max(1, max_particles)}
    paths = record_demo(viz, dataset=tmp / "dataset", triples=tmp / "triples.parquet",
                        model=tmp / "model", episode=0, **dec)
    paths += record_demo(viz, rollout_dirs=rollout_dirs, **dec)
    return paths


def format_table(table: Any) -> str:
    """The demo's summary table as fixed-width text (with each controller's recording)."""
    rec = "recording" in table
    lines = [f"{'controller':<22} {'runs':>4} {'success':>8} {'median path':>12} "
             f"{'median time':>12} {'wall':>7}" + ("  recording (rerun OUT/FILE)" if rec else "")]
    for _, r in table.iterrows():
        path = "-" if r["median_path_m"] != r["median_path_m"] else f"{r['median_path_m']:.2f} m"
        tm = "-" if r["median_time_s"] != r["median_time_s"] else f"{r['median_time_s']:.1f} s"
        lines.append(f"{r['controller']:<22} {int(r['runs']):>4} {r['success']:>7.0%} "
                     f"{path:>12} {tm:>12} {r['wall_s']:>6.0f}s"
                     + (f"  {r['recording']}" if rec else ""))
    return "\n".join(lines)


def cmd_demo(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    table = run_demo(args.out, reference_model=args.reference_model, seed=args.seed,
                     quick=args.quick, workers=args.workers, arm=args.arm,
                     runs_per_region=args.runs_per_region, recordings=args.recordings)
    print(format_table(table))
    print(format_outputs(args.out, table.attrs.get("recordings", []),
                         time.perf_counter() - t0))
    return 0


def format_outputs(out: str | Path, recordings: list[str], seconds: float) -> str:
    """Where the demo wrote what, and how to open the recordings (``rerun FILE.rrd``)."""
    out = Path(out)
    lines = [f"\nwrote {out}/ in {seconds:.0f} s:",
             f"  {out}/dataset/            synthetic demonstrations "
             f"(blindsearch info {out}/dataset)",
             f"  {out}/triples.parquet     reconstructed beliefs (training triples)",
             f"  {out}/model/              the fitted policy (blindsearch view {out}/model "
             f"--rrd MODEL.rrd)",
             f"  {out}/rollouts/<controller>/  runs: trajectories.png, summary.parquet, run_*/",
             f"  {out}/summary.csv         the table above"]
    if recordings:
        lines.append(f"  {out}/viz/                Rerun recordings (each with a PNG render); "
                     "open one with:")
        lines += [f"      rerun {out / r}" for r in recordings]
    else:
        lines.append("  (no recordings: --no-recordings)")
    return "\n".join(lines)
