"""CLI: ``blindsearch rollout``: closed-loop runs of a controller on the simulated arm."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from blindsearch.argtypes import (
    add_jump_bayes_factor,
    add_settle_steps,
    settle_steps,
    unit_or_keyword,
)
from blindsearch.errors import BadInput

CONTROLLERS = ("gmr", "gmr-plain", "greedy", "hybrid", "infogain", "coastal")


def _vec3(text: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y,z (three numbers), got {text!r}") \
            from None
    if len(vals) != 3:
        raise argparse.ArgumentTypeError(f"expected x,y,z (three numbers), got {text!r}")
    return vals  # type: ignore[return-value]


def _u_floor(text: str) -> float | str | None:
    return unit_or_keyword(text, ("auto", "none"))


def _unit_or_auto(text: str) -> float | str:
    return unit_or_keyword(text, ("auto",))


def add_reflex_arguments(p: argparse.ArgumentParser) -> None:
    """The safety reflexes' options (blindsearch.control.reflexes), for any controller."""
    g = p.add_argument_group(
        "safety reflexes", "one layer around any controller; the first active reflex in "
        "priority order acts, else the controller (blindsearch.control.reflexes)")
    g.add_argument("--reflexes", default="default", metavar="LIST",
                   help="reflexes in priority order, from lift,blocked,descend,return; "
                        "'all', 'none', or 'default' (all for gmr, gmr-plain and hybrid, "
                        "none for greedy and infogain, as in the paper)")
    g.add_argument("--lift-after", type=float, default=None, metavar="S",
                   help="lift: after S seconds pushed sideways against a solid without "
                        "moving, lift straight up (default 1; 0: not on this trigger)")
    g.add_argument("--wall-after", type=float, default=None, metavar="S",
                   help="lift: after S seconds against a side face of the table (below "
                        "its rim), lift up and over it (default 0.5; 0: not on this trigger)")
    g.add_argument("--lift-hold", type=float, default=None, metavar="S",
                   help="lift: how long a lift lasts (default 1 s)")
    g.add_argument("--blocked-after", type=float, default=None, metavar="S",
                   help="blocked: after S seconds held back without contact (the arm's "
                        "reach), head for the goal (default 1; 0: no blocked reflex)")
    g.add_argument("--blocked-hold", type=float, default=None, metavar="S",
                   help="blocked: how long it heads for the goal (default 10 s)")
    g.add_argument("--fallback-at-centre", action="store_true",
                   help="blocked: head for the block's centre (default: its footprint on "
                        "the table's top, so the tip slides on the top and keeps feeling it)")
    g.add_argument("--air-after", type=float, default=None, metavar="S",
                   help="descend: after S seconds without touching anything while x̂ is "
                        "over the table, go straight down until touching (default 5; 0: no "
                        "descend reflex)")
    g.add_argument("--return-above", type=float, default=None, metavar="H",
                   help="return: also when x̂ is more than 4 cm beside the table and less "
                        "than H metres over its top (a tip that slid off an edge; 0: not)")
    g.add_argument("--no-return", action="store_true",
                   help="no return reflex (heading for the goal when x̂ is beside the "
                        "table, below its top or, more than 4 cm out, level with it)")


def reflexes_from_args(args: argparse.Namespace, controller: str) -> list[dict]:
    """The reflex spec (``make_controller(reflexes=...)``) the options ask for: names in
    priority order, each with the settings given on the command line (the others keep
    the reflex's defaults); a 0 that switches a reflex off drops it."""
    from blindsearch.control.reflexes import reflex_names

    try:
        names = reflex_names(args.reflexes, controller)
    except ValueError as e:
        raise BadInput(str(e), where="option --reflexes") from None
    settings = {
        "lift": {"pressed_after": args.lift_after, "wall_after": args.wall_after,
                 "hold": args.lift_hold},
        "blocked": {"after": args.blocked_after, "hold": args.blocked_hold,
                    "on_top": False if args.fallback_at_centre else None},
        "descend": {"after": args.air_after},
        "return": {"above": args.return_above},
    }
    off = {"lift": args.lift_after == 0 and args.wall_after == 0,
           "blocked": args.blocked_after == 0, "descend": args.air_after == 0,
           "return": args.no_return}
    for n, values in settings.items():  # a setting for a reflex that will not run
        # (a 0 switches the reflex off, which it is already)
        given = [k for k, v in values.items()
                 if v is not None and (isinstance(v, bool) or v != 0)]
        if given and n not in names:
            raise BadInput(f"a setting of the '{n}' reflex is given ({', '.join(given)}) but "
                           f"{controller} runs without it: add it to --reflexes (or 'all')")
    return [{"name": n, **{k: v for k, v in settings[n].items() if v is not None}}
            for n in names if not off[n]]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``rollout`` to the ``blindsearch`` command line."""
    p = subparsers.add_parser(
        "rollout", help="run a search controller in closed loop on the simulated arm",
        description="Run N seeded closed-loop searches (belief filter + controller + arm) "
                    "and write DIR/run_XXX/{trajectory.parquet,summary.json}, "
                    "DIR/summary.parquet, DIR/trajectories.png and DIR/config.json.")
    p.add_argument("model", nargs="?", type=Path, default=None, metavar="MODEL",
                   help="policy model (from 'blindsearch fit' / 'import-model', or an "
                        "authors' folder with mu/sigma/pi.txt); not needed for greedy, "
                        "infogain")
    p.add_argument("--controller", "-c", choices=CONTROLLERS, default="gmr",
                   help="controller (default gmr)")
    p.add_argument("--runs", "-n", type=int, default=10, help="number of runs (default 10)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--start-region", default=None, metavar="R",
                       help="start region name (default: the scene's regions in turn)")
    where.add_argument("--start", type=_vec3, default=None, metavar="X,Y,Z",
                       help="fixed start of the fingertip (m, table frame)")
    p.add_argument("--belief-init", default=None, choices=("region", "workspace", "perfect"),
                   help="initial belief: uniform over the start region (default for "
                        "region starts), the workspace (default for --start), or perfect")
    p.add_argument("--teleport", type=_vec3, default=None, metavar="X,Y,Z",
                   help="fault injection: move the true tip there once localised")
    p.add_argument("--teleport-at", type=float, default=None, metavar="T",
                   help="teleport at time T (s) instead of once localised")
    p.add_argument("--teleport-below", type=float, default=0.01, metavar="S",
                   help="'localised': sigma_max below S metres (default 0.01)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--workers", type=int, default=1,
                   help="worker processes (0: all cores; default 1)")
    p.add_argument("--arm", choices=("wam", "point"), default=None,
                   help="embodiment: the MuJoCo WAM (default when available) or the "
                        "kinematic point probe")
    p.add_argument("--scene", type=Path, default=None, help="scene TOML (default: built in)")
    p.add_argument("--particles", type=int, default=1000, help="filter particles (1000)")
    p.add_argument("--filter", choices=("particles", "grid"), default="particles",
                   help="belief filter: the particle filter (default) or the exact grid "
                        "filter (5 mm cells; slower than real time: a reference)")
    p.add_argument("--time-budget", type=float, default=120.0,
                   help="simulated seconds per run (default 120)")
    p.add_argument("--belief-every", type=int, default=2,
                   help="belief update every N control periods (default 2: 50 Hz)")
    p.add_argument("--summary-hold", type=int, default=None, metavar="K",
                   help="belief steps that may hold the belief GMM between refits while "
                        "the particles have not changed materially (default 4; 0 refits "
                        "at every step)")
    add_jump_bayes_factor(p)
    add_settle_steps(p)
    p.add_argument("--kp", type=float, default=0.5, help="speed gain (1/s, default 0.5)")
    p.add_argument("--beta-min", type=float, default=0.01, help="min speed (m/s, 0.01)")
    p.add_argument("--beta-max", type=float, default=0.05, help="max speed (m/s, 0.05)")
    p.add_argument("--temperature", type=float, default=1.0,
                   help="direction-consistency temperature of gmr/hybrid (default 1)")
    add_reflex_arguments(p)
    p.add_argument("--u-floor", type=_u_floor, default="auto", metavar="U",
                   help="gmr/gmr-plain/hybrid: condition the policy on max(rescaled U, U): a robot "
                        "localises more tightly than the demonstrators, and below their "
                        "data the conditional is decided by the tails of broad components "
                        "(default auto: the model's u_floor, the 10 %% quantile of its "
                        "training U; none: no floor)")
    p.add_argument("--frame-offset", type=_vec3, default=(0.0, 0.0, 0.0), metavar="DX,DY,DZ",
                   help="gmr/gmr-plain/hybrid: added to x̂ before the model is conditioned "
                        "(m; the model's frame relative to the fingertip's; default 0,0,0)")
    p.add_argument("--hybrid-threshold", type=_unit_or_auto, default="auto",
                   metavar="U|auto",
                   help="hybrid: switch to greedy below this rescaled U (default auto: the "
                        "authors' 0.062 carried to the model's U scale, the same belief "
                        "width; exactly 0.062 on the authors' models)")
    p.add_argument("--record-particles", type=int, default=0, metavar="N",
                   help="keep N particles every 10 belief steps for the viewer (default 0)")
    p.set_defaults(func=cmd_rollout)


def cmd_rollout(args: argparse.Namespace) -> int:
    import numpy as np

    from blindsearch.control.arm import default_arm
    from blindsearch.control.rollout import aggregate, run_rollouts
    from blindsearch.scene import Scene

    scene = Scene.load(args.scene) if args.scene else Scene.default()
    if args.model is None and args.controller in ("gmr", "gmr-plain", "hybrid"):
        raise BadInput(f"controller '{args.controller}' needs a MODEL")
    if args.model is not None and not args.model.exists():
        raise BadInput("no such model", args.model)
    if args.particles < 10:
        raise BadInput("--particles must be at least 10")
    if args.time_budget <= 0:
        raise BadInput("--time-budget must be positive")
    if args.start is not None and not bool(scene.feasible(np.asarray(args.start))[0]):
        raise BadInput(f"start {args.start} is outside the workspace or inside a solid")
    arm = args.arm or default_arm()
    params: dict = {"kp": args.kp, "beta_min": args.beta_min, "beta_max": args.beta_max,
                    "reflexes": reflexes_from_args(args, args.controller)}
    if args.controller in ("gmr", "gmr-plain", "hybrid"):
        params.update(temperature=args.temperature, frame_offset=list(args.frame_offset),
                      u_floor=args.u_floor)
    if args.controller == "hybrid":
        params["threshold"] = args.hybrid_threshold
    teleport = None
    if args.teleport is not None:
        teleport = {"target": list(args.teleport), "at_time": args.teleport_at,
                    "below": args.teleport_below}
    episode = {"n_particles": args.particles, "time_budget": args.time_budget,
               "belief_every": args.belief_every, "init": args.belief_init,
               "record_particles": args.record_particles}
    if args.summary_hold is not None and args.summary_hold < 0:
        raise BadInput("--summary-hold must be >= 0")
    tracker_params: dict = {}
    if args.filter != "particles":
        tracker_params["filter"] = args.filter
    if args.summary_hold is not None:
        tracker_params["summary_hold"] = args.summary_hold
    from blindsearch.belief.filter import jump_factor_ok

    if not jump_factor_ok(args.jump_bayes_factor):
        raise BadInput(f"--jump-bayes-factor must be 0 (off) or above 1, got "
                       f"{args.jump_bayes_factor}")
    if args.jump_bayes_factor:
        tracker_params["jump_bayes_factor"] = args.jump_bayes_factor
    # Always written: a rollout's record says which filter ran (the default changed).
    tracker_params["settle_steps"] = settle_steps(args)
    episode["tracker_params"] = tracker_params
    table = run_rollouts(str(args.model) if args.model is not None else None,
                         args.controller, args.runs, args.out, scene=scene,
                         start_region=args.start_region, start=args.start, teleport=teleport,
                         seed=args.seed, workers=args.workers, arm=arm,
                         controller_params=params, episode=episode)
    by = ("controller", "start_region") if table["start_region"].notna().any() else \
        ("controller",)
    agg = aggregate(table, by=by)
    print(agg.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(f"wrote {args.out} ({len(table)} runs, arm {arm})", file=sys.stderr)
    return 0
