"""End to end on the default scene: a scripted corner-then-edge search localises (a rate
over seeds: the outcome is chaotic in the particles)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binom, binomtest

from blindsearch.belief import BeliefTracker
from blindsearch.scene import Scene


def _segments(start, *targets, step=0.002):
    p = [np.asarray(start, float)]
    for to in targets:
        to = np.asarray(to, float)
        n = int(np.ceil(np.linalg.norm(to - p[-1]) / step))
        a = p[-1]
        p.extend(a + (to - a) * (i / n) for i in range(1, n + 1))
    return np.array(p)


@pytest.fixture(scope="module")
def scene():
    return Scene.default()


def _run(tracker, path, scene):
    sens = scene.sensation(path)
    out = []
    for i in range(1, len(path)):
        s = tracker.step(path[i] - path[i - 1], sens[i])
        out.append((s.U, float(np.linalg.norm(s.x_hat - path[i])), s.sigma_max))
    return np.array(out)


# Down onto the table, +x onto the right edge, along it (+y) into the corner, then along
# the far edge (-x).
PATH = _segments([0.05, 0.0, 0.12], [0.05, 0.0, 0.03], [0.248, 0.0, 0.03],
                 [0.248, 0.348, 0.03], [0.10, 0.348, 0.03])


def _localises(scene, seed: int) -> bool:
    """One run of the corner-then-edge search from the "above" region: U falls in stages
    (air -> on the table -> on an edge -> after the corner) and x̂ stays within 2 cm of
    the truth from 20 steps after the corner to the end."""
    tr = BeliefTracker(scene, 1000, np.random.default_rng(seed),
                       init=scene.start_region("above"))
    u0 = tr.summary().U
    res = _run(tr, PATH, scene)
    u, err = res[:, 0], res[:, 1]
    contact = np.flatnonzero(scene.sensation(PATH)[1:, 3] < 0.5)[0]
    corner = np.flatnonzero(scene.sensation(PATH)[1:, 0] > 0.5)[0]
    return bool(u[contact + 20] < u0 - 2.0
                and np.median(u[corner + 10:]) < np.median(u[contact + 20:contact + 60]) - 2.0
                and err[-1] < 0.02 and np.all(err[corner + 20:] < 0.02))


#: Seeds 0-199 of ``_localises`` (measured on commit 750e079): 197 localise. 85, 118 and 196
#: do not: x̂ jumps to another hypothesis after the corner and ends 3.8 to 5.7 cm off (the
#: U stages hold in all 200). The outcome is chaotic in the particles, so the test is a rate.
LOCALISED_OF = (197, 200)
LOCALISE_SEEDS, LOCALISE_AT_LEAST = 10, 7


def test_corner_then_edge_localises(scene):
    """At least 7 of seeds 0-9 localise. At the Wilson 95 % lower bound of the measured rate
    (0.957) fewer than 7 of 10 has probability 6e-4 (at the measured 0.985, 1e-5): the
    bound's false-failure probability is below 1e-3 for any 10 seeds."""
    p_low = binomtest(*LOCALISED_OF).proportion_ci(0.95, method="wilson").low
    assert binom.cdf(LOCALISE_AT_LEAST - 1, LOCALISE_SEEDS, p_low) < 1e-3
    failed = [s for s in range(LOCALISE_SEEDS) if not _localises(scene, s)]
    assert LOCALISE_SEEDS - len(failed) >= LOCALISE_AT_LEAST, f"seeds {failed} did not localise"


# The paper's false-belief experiment (localised on the far edge by PATH, the hand moved
# 47 cm to the middle of the table, then along x to an edge, along it to a corner, along the
# next edge) used to be a test here on seed 0, the first of seeds 0-23 that recovers. Over
# seeds 0-119 the belief re-converges on the truth within that search in 39 (Wilson 95 %:
# 0.25 to 0.41); the others settle on a mirror image of the table (under it, or along another
# edge) that explains every touch since the move as well as the truth. A rate test with a
# false-failure probability below 1e-3 would need 25 or more seeds at 4 s each, so the
# mechanism, a false belief recovering through the uniform re-draws, is tested against the
# exact grid filter instead (test_belief_grid.py,
# test_a_false_belief_recovers_through_the_uniform_component_as_the_exact_filter_does).
