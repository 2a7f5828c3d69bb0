"""Systematic resampling: ours (cumsum + searchsorted) vs filterpy 2.0's (a Python loop).

Side by side in one run, BLAS pinned to one thread; the ratio is what counts (the issue
asks for >= 10x). Both are checked to return the same ancestors for the same offset.
Times are the best of 5 repeats of 200 calls (timeit), on Dirichlet(0.3) weights (a
skewed belief: a few heavy particles, many light ones).

    python benchmarks/bench_belief_resampling.py
"""

from __future__ import annotations

import json
import os
import timeit

import numpy as np
from filterpy.monte_carlo import systematic_resample
from threadpoolctl import threadpool_limits

from blindsearch.belief.resampling import systematic


class _FixedU:
    """A stand-in Generator whose random() returns a fixed offset (for the equality check)."""

    def __init__(self, u: float):
        self.u = u

    def random(self, *a, **k):
        return self.u


def measure() -> dict:
    """Both resamplers at N = 1000 and 5000: microseconds a call, ratio, same ancestors."""
    out = {"loadavg_before": os.getloadavg(), "cases": []}
    with threadpool_limits(1):
        for n in (1000, 5000):
            rng = np.random.default_rng(0)
            w = rng.dirichlet(np.full(n, 0.3))
            # Same offset -> same ancestors. filterpy draws its offset from numpy's legacy
            # global RandomState, so that is the one stream seeded here.
            np.random.seed(1)  # noqa: NPY002
            u = np.random.random()  # noqa: NPY002
            np.random.seed(1)  # noqa: NPY002
            ref = systematic_resample(w)
            ours = systematic(w, _FixedU(u))
            same = bool(np.array_equal(np.sort(ref), np.sort(ours)))
            reps = 200
            t_ref = min(timeit.repeat(lambda w=w: systematic_resample(w), number=reps,
                                      repeat=5)) / reps
            t_ours = min(timeit.repeat(lambda w=w, r=rng: systematic(w, r), number=reps,
                                       repeat=5)) / reps
            out["cases"].append({"n": n, "ours_us": round(t_ours * 1e6, 1),
                                 "filterpy_us": round(t_ref * 1e6, 1),
                                 "speedup": round(t_ref / t_ours, 1), "same_ancestors": same})
    out["loadavg_after"] = os.getloadavg()
    return out


def main() -> None:
    print(json.dumps(measure(), indent=1))


if __name__ == "__main__":
    main()
