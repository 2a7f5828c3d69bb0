"""CLI: ``blindsearch evaluate``: the paper's experiments on a policy, with a report."""

from __future__ import annotations

import argparse
import sys

from blindsearch.argtypes import add_jump_bayes_factor, add_settle_steps
from blindsearch.errors import BadInput


def _count(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {v}")
    return v


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``evaluate`` to the ``blindsearch`` command line."""
    from blindsearch.evaluate.plan import ALL_CONTROLLERS, EvaluationConfig

    d = EvaluationConfig.__dataclass_fields__
    p = subparsers.add_parser(
        "evaluate", help="the paper's experiments on a policy (every controller from the "
                         "same starts, start regions, ablations, false beliefs) -> report",
        description="Run the paper's experiments on MODEL: every controller from the same "
                    "starts uniform over the table (paired), from each start region, the "
                    "learned policy without each safety reflex, and false beliefs "
                    "(teleports); write DIR/report.json, DIR/report.md and the figures. "
                    "Each run's record is written as it finishes; --resume completes an "
                    "interrupted evaluation.")
    p.add_argument("model", metavar="MODEL", help="policy model directory (blindsearch fit "
                   "or import-model), or one of the authors' folders")
    p.add_argument("--out", "-o", required=True, metavar="DIR", help="evaluation directory")
    p.add_argument("--runs", type=_count, default=d["runs"].default, metavar="N",
                   help="paired starts uniform over the table, per controller (default "
                        "%(default)s, the thesis's)")
    p.add_argument("--region-runs", type=_count, default=d["region_runs"].default,
                   metavar="N", help="paired starts per start region, per controller "
                                     "(default %(default)s)")
    p.add_argument("--ablation-runs", type=_count, default=d["ablation_runs"].default,
                   metavar="N", help="runs of each ablation (the first N uniform starts, "
                                     "so at most --runs; default %(default)s; 0: none)")
    p.add_argument("--teleport-runs", type=_count, default=d["teleport_runs"].default,
                   metavar="N", help="false-belief runs per paper place (default "
                                     "%(default)s, the paper's)")
    p.add_argument("--random-places", type=_count, default=d["random_places"].default,
                   metavar="N", help="random teleport places, one run each (default "
                                     "%(default)s)")
    p.add_argument("--teleport-at", type=float, default=d["teleport_at"].default,
                   metavar="S", help="when the tip is moved (s; default %(default)s)")
    p.add_argument("--controllers", default=",".join(ALL_CONTROLLERS), metavar="LIST",
                   help="controllers to compare, comma-separated (default %(default)s)")
    p.add_argument("--reflexes", choices=("all", "default"), default="all",
                   help="all: every controller runs with every safety reflex (a fair "
                        "comparison; the default); default: the paper's setting, reflexes "
                        "for the learned controllers only")
    p.add_argument("--reference-model", metavar="DIR", default=None,
                   help="also run the learned controller on this model (the authors' "
                        "model_full) as gmr-reference")
    p.add_argument("--demonstrations", metavar="DATASET", default=None,
                   help="a dataset whose demonstrations the trajectory figure shows above "
                        "the policy's (Figure 6)")
    p.add_argument("--arm", choices=("wam", "point"), default="wam",
                   help="the simulated WAM (default) or the kinematic point probe")
    p.add_argument("--time-budget", type=float, default=d["time_budget"].default,
                   metavar="S", help="simulated seconds a run (default %(default)s)")
    p.add_argument("--particles", type=int, default=d["n_particles"].default, metavar="N",
                   help="belief particles (default %(default)s)")
    p.add_argument("--belief-every", type=int, default=d["belief_every"].default,
                   metavar="K", help="belief update every K control periods (default "
                                     "%(default)s: 50 Hz)")
    p.add_argument("--summary-hold", type=int, default=d["summary_hold"].default,
                   metavar="K", help="belief steps that may hold the belief GMM between "
                                     "refits while the particles have not changed "
                                     "materially (default %(default)s; 0 refits at every "
                                     "step)")
    add_jump_bayes_factor(p)
    add_settle_steps(p)
    p.add_argument("--seed", type=int, default=0, help="root of every random choice")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", "-j", type=int, default=None, metavar="W",
                   help="local worker processes (default: every core)")
    g.add_argument("--cluster", metavar="ADDRESS", default=None,
                   help="run on this Dask distributed scheduler (tcp://host:port)")
    p.add_argument("--resume", action="store_true",
                   help="complete the evaluation in DIR (only runs without a record run)")
    p.set_defaults(func=run_evaluate)


def run_evaluate(args: argparse.Namespace) -> int:
    from blindsearch.evaluate import evaluate
    from blindsearch.evaluate.plan import EvaluationConfig

    controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    if args.belief_every < 1:
        raise BadInput(f"must be at least 1, got {args.belief_every}",
                       where="option --belief-every")
    config = EvaluationConfig(
        controllers=controllers, runs=args.runs, region_runs=args.region_runs,
        ablation_runs=min(args.ablation_runs, args.runs), teleport_runs=args.teleport_runs,
        random_places=args.random_places, teleport_at=args.teleport_at,
        reflexes=args.reflexes, reference=args.reference_model is not None, arm=args.arm,
        seed=args.seed, time_budget=args.time_budget, n_particles=args.particles,
        belief_every=args.belief_every, summary_hold=args.summary_hold,
        jump_bayes_factor=args.jump_bayes_factor, settle_steps=args.settle_steps)
    report = evaluate(args.model, args.out, config, reference_model=args.reference_model,
                      workers=args.workers, cluster=args.cluster, resume=args.resume,
                      demonstrations=args.demonstrations)
    from blindsearch.evaluate.report import summary_text
    from blindsearch.viz.evaluation_view import record_evaluation

    rrd = record_evaluation(args.out, f"{args.out}/evaluation.rrd")
    print(summary_text(report))
    run = report["run"]
    print(f"\nwrote {args.out}/report.md, report.json and {rrd.name} ({run['runs']} runs, "
          f"{run['runs_this_time']} this time, {run['wall_s']:.0f} s)",
          file=sys.stderr)
    return 0
