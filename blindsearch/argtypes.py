"""argparse value types and options shared by the subcommands."""

from __future__ import annotations

import argparse


def unit_or_keyword(text: str, keywords: tuple[str, ...] = ("none",)) -> float | str | None:
    """A number in [0, 1], or one of ``keywords`` ("none" gives None, others themselves)."""
    low = text.strip().lower()
    if low in keywords:
        return None if low == "none" else low
    words = " or ".join(repr(k) for k in keywords)
    try:
        q = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1] or {words}, got "
                                         f"{text!r}") from None
    if not 0.0 <= q <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}")
    return q


def add_jump_bayes_factor(parser: argparse.ArgumentParser) -> None:
    """``--jump-bayes-factor F`` (default 0, off), as ``rollout`` and ``evaluate`` take it:
    ``ParticleFilter(jump_bayes_factor=F)`` over its default window of 10 steps."""
    parser.add_argument("--jump-bayes-factor", type=float, default=0.0, metavar="F",
                        help="also regenerate the belief when the last 10 steps favour 'the "
                             "hand jumped' by more than F (default 0: off; docs/belief.md, "
                             "'The jump test')")


def add_settle_steps(parser: argparse.ArgumentParser) -> None:
    """``--settle-steps S`` (default :data:`~blindsearch.belief.filter.DEFAULT_SETTLE_STEPS`,
    3; 0 off), as ``belief``, ``rollout`` and ``evaluate`` take it:
    ``ParticleFilter(settle_steps=S)`` at its default tolerance."""
    from blindsearch.belief.filter import DEFAULT_SETTLE_STEPS

    parser.add_argument("--settle-steps", type=int, default=DEFAULT_SETTLE_STEPS,
                        metavar="S",
                        help="regenerate the belief once after each change of the felt "
                             "feature, when the sensation has been steady for S belief steps "
                             f"(default {DEFAULT_SETTLE_STEPS}; 0: off; docs/belief.md, 'The "
                             "settled regeneration')")


def settle_steps(args: argparse.Namespace) -> int:
    """``args.settle_steps``, checked: a negative value is bad input (exit 2 with one line;
    an argparse type error would print the usage too)."""
    from blindsearch.errors import BadInput

    if args.settle_steps < 0:
        raise BadInput(f"--settle-steps must be >= 0, got {args.settle_steps}")
    return int(args.settle_steps)
