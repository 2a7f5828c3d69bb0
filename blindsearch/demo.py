"""``blindsearch demo``: the whole pipeline on built-in defaults, from a fresh install.

1. **synth**: simulated blind demonstrators on the default scene -> a dataset;
2. **belief**: reconstruct each demonstrator's belief -> training triples;
3. **fit**: the segmented, BIC-selected 7-D policy GMM;
4. **evaluate**: :func:`blindsearch.evaluate.evaluate` on the fitted model at a reduced
   size: the paper's controllers and the thesis's third (gmr, greedy, hybrid, coastal; and
   the authors' ``model_full`` as ``gmr-reference`` with ``--reference-model DIR``) from the
   same starts uniform over the table (the paper's setting, paired), on the simulated WAM
   (or ``--arm point``), into ``OUT/evaluation/`` (``report.md``, ``report.json``, the
   figures); the command's output opens with its headline table and the paired verdicts,
   which say "underpowered" where the runs are too few to tell two controllers apart;
5. **recordings**: one rollout per controller from the evaluation's first start (the
   controllers side by side over the workers; ``OUT/rollouts/<controller>/``, full
   trajectories) and a Rerun recording (``.rrd``) of
   every view, with its headless PNG render, under ``OUT/viz/``
   (:func:`blindsearch.viz.record_demo`): ``dataset.rrd`` (demonstration 0 with its
   reconstructed belief: particles re-run, belief GMM, U), ``model.rrd`` (the policy GMM
   and its conditional modes), ``rollout_<controller>.rrd`` (the arm, true tip vs belief,
   particles, active modes) and ``evaluation.rrd`` (every evaluation run's path). Open one
   with ``rerun OUT/viz/model.rrd``. ``--no-recordings`` skips this stage;
6. where everything was written.

Everything goes under ``--out`` (default ``blindsearch-demo``), built under a temporary
sibling and moved into place at the end, with ``config.json`` (the resolved settings, the
recordings written and the seconds of each stage). The recordings are written inside that
temporary directory too, so they appear (or not) with the rest.

Choices where the issues are silent: each rollout recording draws the modes of the model
that rollout ran (``model`` for gmr / gmr-plain / hybrid, the authors' model for the
reference run, none for the others); the rollouts keep ``record_particles`` particles every
10th belief step (the loop's default stride) so that their recordings show the cloud; the
demo's evaluation runs no ablations and no teleports (``blindsearch evaluate`` does, at the
paper's sizes), with every controller given every safety reflex (a fair comparison).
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
    reconstruction and the robot's filter, policy K up to ``k_max`` per segment, ``runs``
    paired evaluation runs per controller from starts uniform over the table,
    ``time_budget`` simulated seconds per run; ``record_particles`` particles kept per
    recorded belief step of a rollout (for its recording; 0 = none).

    The data stages are the pipeline's own defaults (``data/make_policy_model.sh``'s), so
    the demo's table shows the pipeline the README's results are about (a smaller
    pipeline, 8 x 8 demonstrations at 500 particles, gave a weaker policy whose table said
    the opposite of the full evaluation); 8 paired runs a controller is what keeps the
    whole demo near 5 minutes on 2 cores.
    """

    subjects: int = 15
    trials: int = 10
    particles: int = 1000
    k_max: int = 40
    runs: int = 8
    time_budget: float = 90.0
    belief_every: int = 2
    record_particles: int = 300

    @classmethod
    def quick(cls) -> DemoSettings:
        return cls(subjects=3, trials=4, particles=150, k_max=6, runs=2,
                   time_budget=20.0, belief_every=4, record_particles=150)


DEMO_CONTROLLERS = ("gmr", "greedy", "hybrid", "coastal")
"""The paper's three controllers and the thesis's third comparator (``blindsearch evaluate``
runs gmr-plain and infogain too): what fits in the demo's minutes."""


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
    p.add_argument("--runs", type=int, default=None,
                   help="paired evaluation runs per controller, from starts uniform over "
                        "the table (default 6; --quick 2)")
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
             runs: int | None = None, settings: DemoSettings | None = None,
             recordings: bool = True, log: Any = None) -> dict[str, Any]:
    """Run the demo pipeline into ``out``; returns the evaluation's report (a dict, as
    ``OUT/evaluation/report.json``) with ``report["demo"]``: ``recordings`` (relative to
    ``out``) and ``stage_seconds``.

    ``settings`` overrides the stage sizes (default :class:`DemoSettings`, or
    :meth:`DemoSettings.quick` with ``quick``); ``runs`` the evaluation's runs per
    controller; ``recordings`` writes the rollouts and the Rerun recordings under
    ``out/viz``; ``log`` is a callable for progress lines (default: print to stderr).
    """
    from blindsearch.belief.reconstruct import reconstruct_dataset
    from blindsearch.control.arm import default_arm
    from blindsearch.evaluate import EvaluationConfig, evaluate
    from blindsearch.models import fit_policy, save
    from blindsearch.outputs import atomic_directory, write_config
    from blindsearch.scene import Scene

    say = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    if settings is None:
        settings = DemoSettings.quick() if quick else DemoSettings()
    if runs is not None:
        if runs < 1:
            raise BadInput("--runs must be at least 1")
        settings = replace(settings, runs=runs)
    ref = None
    if reference_model is not None:
        ref = Path(reference_model)
        if not (ref / "mu.txt").is_file() and not (ref / "mu.mat").is_file():
            raise BadInput("not an authors' model folder (no mu.txt)", ref)
    arm = arm or default_arm()
    scene = Scene.default()
    out = Path(out)
    times: dict[str, float] = {}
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
        model, fit_report = fit_policy(triples, k_max=settings.k_max, seed=seed,
                                       workers=workers, scene_name=scene.name,
                                       source=str(tmp / "triples.parquet"))
        save(model, tmp / "model")
        times["fit"] = time.perf_counter() - t0
        say(f"      {model.n_components} components")

        t0 = time.perf_counter()
        config = EvaluationConfig(controllers=DEMO_CONTROLLERS, runs=settings.runs,
                                  region_runs=0, ablation_runs=0, teleport_runs=0,
                                  random_places=0, reference=ref is not None, arm=arm,
                                  seed=seed, time_budget=settings.time_budget,
                                  n_particles=settings.particles,
                                  belief_every=settings.belief_every)
        n_conf = len(DEMO_CONTROLLERS) + (ref is not None)
        say(f"[4/{stages}] evaluate: {n_conf} controllers x {settings.runs} paired starts "
            f"uniform over the table, on the {arm}")
        report = evaluate(tmp / "model", tmp / "evaluation", config, reference_model=ref,
                          workers=workers, show_progress=False,
                          command=f"blindsearch demo --seed {seed}",
                          model_name=f"{out}/model", demonstrations=ds)
        times["evaluate"] = time.perf_counter() - t0
        if recordings:
            t0 = time.perf_counter()
            say("[5/5] recordings: one rollout per controller, dataset, model, rollouts "
                "and evaluation -> viz/")
            rollout_dirs = _rollouts(tmp, report, settings, ref, workers, arm, scene, seed)
            rrds = [p.relative_to(tmp).as_posix()
                    for p in _record(tmp, rollout_dirs, settings.record_particles)]
            times["recordings"] = time.perf_counter() - t0
        report["demo"] = {"recordings": rrds, "stage_seconds": times}
        write_config(tmp, {"command": "demo", "seed": seed, "quick": quick, "arm": arm,
                           "settings": settings.__dict__, "workers": workers,
                           "reference_model": str(ref) if ref else None,
                           "controllers": list(report["comparison"]),
                           "stage_seconds": times, "recordings": rrds,
                           "policy_components": model.n_components,
                           "fit_report": fit_report.to_dict()})
    return report


def _rollouts(tmp: Path, report: dict[str, Any], settings: DemoSettings, ref: Path | None,
              workers: int | None, arm: str, scene: Any, seed: int) -> list[Path]:
    """One full-trajectory rollout per configuration from the evaluation's first start
    (what the rollout recordings animate), under ``tmp/rollouts/<name>``."""
    from blindsearch.control.controllers import NEEDS_MODEL
    from blindsearch.parallel import map_tasks

    episode = {"n_particles": settings.particles, "time_budget": settings.time_budget,
               "belief_every": settings.belief_every}
    if settings.record_particles > 0:
        episode["record_particles"] = settings.record_particles
    jobs = [(c, c, tmp / "model") for c in DEMO_CONTROLLERS]
    if ref is not None:  # the authors' folder as it is: run_rollouts imports it
        jobs.append(("gmr-reference", "gmr", ref))
    tasks = [(str(model_dir) if controller in NEEDS_MODEL else None, controller,
              tmp / "rollouts" / name, scene, report["starts"][0], seed, arm, episode,
              report["comparison"][name]["reflexes"]) for name, controller, model_dir in jobs]
    # one run each: the controllers run side by side, one per worker
    map_tasks(_one_rollout, tasks, workers=workers, show_progress=False)
    return [t[2] for t in tasks]


def _one_rollout(model: str | None, controller: str, out: Path, scene: Any, start: Any,
                 seed: int, arm: str, episode: dict[str, Any], reflexes: list[str]) -> None:
    from blindsearch.control.rollout import run_rollouts

    run_rollouts(model, controller, 1, out, scene=scene, start=start, seed=seed, workers=1,
                 arm=arm, episode=episode, controller_params={"reflexes": reflexes})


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
    from blindsearch.viz.evaluation_view import record_evaluation

    paths.append(record_evaluation(tmp / "evaluation", viz / "evaluation.rrd"))
    return paths


def cmd_demo(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    report = run_demo(args.out, reference_model=args.reference_model, seed=args.seed,
                      quick=args.quick, workers=args.workers, arm=args.arm, runs=args.runs,
                      recordings=args.recordings)
    from blindsearch.evaluate.report import summary_text

    print(summary_text(report))
    print(format_outputs(args.out, report["demo"]["recordings"], time.perf_counter() - t0))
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
             f"  {out}/evaluation/         the comparison: report.md (readable on its own), "
             "report.json, figures",
             f"  {out}/rollouts/<controller>/  one full run each (with recordings)"]
    if recordings:
        lines.append(f"  {out}/viz/                Rerun recordings (each with a PNG render); "
                     "open one with:")
        lines += [f"      rerun {out / r}" for r in recordings]
    else:
        lines.append("  (no recordings: --no-recordings)")
    return "\n".join(lines)
