"""Honest statistics for comparing search controllers run from the same starts.

Runs of two controllers from the same seeded starts are *paired*: the comparison uses
the pairs, not two independent samples.

* :func:`success_interval`: a success rate with its Wilson score interval (scipy's
  ``binomtest(...).proportion_ci(method="wilson")``), which keeps its coverage at small n
  and at rates near 0 or 1, where the Wald interval does not.
* :func:`compare_success`: the paired difference of two success rates with Newcombe's
  interval for paired proportions (method 10 of Newcombe 1998, *Statistics in Medicine*
  17: 2635-2650, built from the two Wilson intervals and the phi correlation of the
  pairs) and the exact McNemar test (a binomial test on the discordant pairs), with a
  verdict.
* :func:`compare_paired`: a continuous measure (distance or time to the goal) on the
  pairs where both reached the goal, by the Wilcoxon signed-rank test (scipy).

Verdicts, for "A against B" at a practical margin ``margin`` on the rate difference:
``improved`` (the interval lies above 0), ``regressed`` (below 0), ``held`` (within
``[-margin, margin]``), else ``underpowered`` (it straddles 0 and is wider than the
margin: more runs are needed to say anything).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

VERDICTS = ("improved", "regressed", "held", "underpowered")


def success_interval(successes: int, runs: int, confidence: float = 0.95
                     ) -> tuple[float, float]:
    """The Wilson score interval of ``successes`` out of ``runs`` (``(0, 1)`` for no runs)."""
    from scipy.stats import binomtest

    if runs == 0:
        return 0.0, 1.0
    if not 0 <= successes <= runs:
        raise ValueError(f"successes must be 0 to runs={runs}, got {successes}")
    ci = binomtest(int(successes), int(runs)).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)


def _verdict(lo: float, hi: float, margin: float) -> str:
    if lo > 0:
        return "improved"
    if hi < 0:
        return "regressed"
    if -margin <= lo and hi <= margin:
        return "held"
    return "underpowered"


def compare_success(a: Sequence[bool], b: Sequence[bool], confidence: float = 0.95,
                    margin: float = 0.1) -> dict[str, Any]:
    """Paired success of controllers A and B from the same starts (``a[i]``, ``b[i]``).

    Returns
    -------
    dict
        ``runs``, ``rate_a``, ``rate_b``, ``difference`` (A - B), ``difference_ci`` (the
        Newcombe paired interval), ``discordant`` ((A only, B only)), ``p_mcnemar`` (exact,
        two-sided) and ``verdict`` (see the module docstring).
    """
    from scipy.stats import binomtest

    a, b = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"a and b must be paired 1-D outcomes, got {a.shape} and {b.shape}")
    n = a.size
    both, a_only = int(np.sum(a & b)), int(np.sum(a & ~b))
    b_only, neither = int(np.sum(~a & b)), int(np.sum(~a & ~b))
    if n == 0:
        return {"runs": 0, "rate_a": math.nan, "rate_b": math.nan, "difference": math.nan,
                "difference_ci": (-1.0, 1.0), "discordant": (0, 0), "p_mcnemar": 1.0,
                "verdict": "underpowered"}
    p1, p2 = (both + a_only) / n, (both + b_only) / n
    l1, u1 = success_interval(both + a_only, n, confidence)
    l2, u2 = success_interval(both + b_only, n, confidence)
    # phi of the 2x2 table, with Newcombe's continuity correction of a positive numerator.
    num = both * neither - a_only * b_only
    if num > 0:
        num = max(num - n / 2.0, 0.0)
    den = math.sqrt((both + a_only) * (b_only + neither) * (both + b_only) * (a_only + neither))
    phi = num / den if den > 0 else 0.0
    d = p1 - p2
    lo = d - math.sqrt(max((p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2,
                           0.0))
    hi = d + math.sqrt(max((u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2,
                           0.0))
    lo, hi = max(lo, -1.0), min(hi, 1.0)
    disc = a_only + b_only
    p = float(binomtest(a_only, disc, 0.5).pvalue) if disc else 1.0
    return {"runs": n, "rate_a": p1, "rate_b": p2, "difference": d,
            "difference_ci": (lo, hi), "discordant": (a_only, b_only), "p_mcnemar": p,
            "verdict": _verdict(lo, hi, margin)}


def compare_paired(x: Sequence[float], y: Sequence[float]) -> dict[str, Any]:
    """A measure of A (``x``) and B (``y``) on the same starts, NaN where a run has none
    (e.g. distance to the goal of a run that never reached it): the Wilcoxon signed-rank
    test on the pairs where both have a value.

    Returns
    -------
    dict
        ``pairs``, ``median_difference`` (of x - y), ``p_wilcoxon`` (two-sided; NaN with
        fewer than two differing pairs).
    """
    from scipy.stats import wilcoxon

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"x and y must be paired 1-D values, got {x.shape} and {y.shape}")
    ok = np.isfinite(x) & np.isfinite(y)
    diff = x[ok] - y[ok]
    p = math.nan
    if np.count_nonzero(diff) >= 2:
        p = float(wilcoxon(x[ok], y[ok]).pvalue)
    return {"pairs": int(ok.sum()),
            "median_difference": float(np.median(diff)) if diff.size else math.nan,
            "p_wilcoxon": p}
