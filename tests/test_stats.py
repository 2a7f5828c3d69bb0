"""blindsearch.stats against exact computations: the coverage of the intervals by
enumerating every outcome (binomial and multinomial probabilities), the exact McNemar and
Wilcoxon p-values in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import binom, multinomial

from blindsearch.stats import compare_paired, compare_success, success_interval


@pytest.mark.parametrize("n", [20, 70])
@pytest.mark.parametrize("p", [0.5, 0.8, 0.9, 0.97])
def test_wilson_interval_has_its_coverage(n, p):
    # Exact coverage: the probability of every k whose interval holds p. Wilson's swings
    # around the nominal 95 % (0.932 at n = 70, p = 0.9); the Wald interval falls to ~0.6
    # at p = 0.97, n = 20.
    coverage = sum(binom.pmf(k, n, p) for k in range(n + 1)
                   if success_interval(k, n)[0] <= p <= success_interval(k, n)[1])
    assert coverage > 0.925


def _pairs(both, a_only, b_only, neither):
    a = [True] * (both + a_only) + [False] * (b_only + neither)
    b = [True] * both + [False] * a_only + [True] * b_only + [False] * neither
    return a, b


@pytest.mark.parametrize("probs", [(0.6, 0.15, 0.05, 0.2), (0.4, 0.2, 0.2, 0.2),
                                   (0.85, 0.1, 0.0, 0.05)])
def test_paired_difference_interval_has_its_coverage(probs):
    n = 15
    truth = probs[1] - probs[2]
    coverage = 0.0
    for both in range(n + 1):
        for a_only in range(n + 1 - both):
            for b_only in range(n + 1 - both - a_only):
                cells = [both, a_only, b_only, n - both - a_only - b_only]
                pm = multinomial.pmf(cells, n, probs)
                lo, hi = compare_success(*_pairs(*cells))["difference_ci"]
                coverage += pm * (lo <= truth <= hi)
    assert 0.95 <= coverage <= 0.999  # Newcombe's method 10 errs on the safe side


def test_mcnemar_and_verdicts():
    r = compare_success(*_pairs(10, 6, 0, 4))
    assert r["discordant"] == (6, 0) and r["p_mcnemar"] == pytest.approx(2 * 0.5 ** 6)
    assert r["rate_a"] == 0.8 and r["rate_b"] == 0.5 and r["verdict"] == "improved"
    assert compare_success(*_pairs(10, 0, 6, 4))["verdict"] == "regressed"
    assert compare_success(*_pairs(600, 2, 2, 396), margin=0.05)["verdict"] == "held"
    r = compare_success(*_pairs(5, 2, 2, 1))
    assert r["verdict"] == "underpowered" and r["p_mcnemar"] == 1.0
    lo, hi = r["difference_ci"]
    assert -1 <= lo < 0 < hi <= 1
    with pytest.raises(ValueError):
        compare_success([True, False], [True])


def test_wilcoxon_on_the_pairs_both_have():
    x = np.arange(10.0) + 1.0
    y = np.arange(10.0)
    x[3] = np.nan  # did not reach the goal: that pair is left out
    r = compare_paired(x, y)
    assert r["pairs"] == 9 and r["median_difference"] == 1.0
    # Every difference positive: the exact two-sided p is 2 / 2^9.
    assert r["p_wilcoxon"] == pytest.approx(2 / 2 ** 9)
    assert math.isnan(compare_paired([1.0], [2.0])["p_wilcoxon"])
