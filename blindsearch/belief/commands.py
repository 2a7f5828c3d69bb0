"""CLI: ``blindsearch belief DATASET --out TRIPLES.parquet``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from blindsearch.argtypes import add_settle_steps, settle_steps


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``belief`` to the ``blindsearch`` command line."""
    p = subparsers.add_parser(
        "belief", help="reconstruct the demonstrators' belief -> training triples (Parquet)",
        description="Run the touch particle filter over every demonstration of a dataset "
                    "and write one row per filtered frame: direction of motion, believed "
                    "position, uncertainty and diagnostics (see docs/belief.md).")
    p.add_argument("dataset", type=Path, metavar="DATASET", help="dataset directory")
    p.add_argument("--out", type=Path, required=True, metavar="TRIPLES.parquet",
                   help="output Parquet file (config written beside it)")
    p.add_argument("--particles", type=int, default=1000, help="particles (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--workers", type=int, default=0,
                   help="worker processes (0: all cores; default)")
    p.add_argument("--init", choices=("region", "workspace"), default="region",
                   help="initial belief: the episode's start region (default) or the "
                        "whole workspace")
    p.add_argument("--filter", choices=("particles", "grid"), default="particles",
                   help="belief filter: the particle filter (default) or the exact grid "
                        "filter (5 mm cells; ~30x slower a step: a reference)")
    p.add_argument("--bandwidth", type=float, default=0.03,
                   help="mean-shift bandwidth of the belief GMM, m (default 0.03)")
    p.add_argument("--motion-fraction", type=float, default=0.1,
                   help="motion noise as a fraction of the displacement (default 0.1)")
    p.add_argument("--motion-diffusion", type=float, default=0.003,
                   help="motion noise floor, m/sqrt(s) (default 0.003)")
    add_settle_steps(p)
    p.set_defaults(func=cmd_belief)


def cmd_belief(args: argparse.Namespace) -> int:
    from blindsearch.belief.reconstruct import reconstruct_dataset
    from blindsearch.errors import BadInput

    for name in ("bandwidth", "motion_fraction", "motion_diffusion"):
        if not getattr(args, name) >= 0:
            raise BadInput(f"--{name.replace('_', '-')} must be non-negative")
    if not args.bandwidth > 0:
        raise BadInput("--bandwidth must be positive")
    settle = settle_steps(args)
    df = reconstruct_dataset(args.dataset, args.out, n_particles=args.particles,
                             seed=args.seed, workers=args.workers, init=args.init,
                             bandwidth=args.bandwidth, motion_fraction=args.motion_fraction,
                             motion_diffusion=args.motion_diffusion, filter=args.filter,
                             settle_steps=settle)
    n_ep = df["episode_index"].nunique() if len(df) else 0
    print(f"{args.out}: {len(df)} frames of {n_ep} episodes, {int(df['moving'].sum())} "
          f"triples; median |x̂ - x| {df['err'].median() * 100:.1f} cm", file=sys.stderr)
    return 0
