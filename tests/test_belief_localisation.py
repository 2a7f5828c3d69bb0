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


def test_a_false_belief_on_the_surface_splits_like_the_exact_posterior(scene):
    """The paper's false-belief experiment on the surface: localised on the far edge by
    PATH, the hand is moved unseen 47 cm to the middle of the table, then searches along x
    to an edge, along it to a corner and along the next edge. Every move since is
    horizontal, so the table's top and its underside explain every touch equally well:
    the exact grid filter ends with 0.4996 of its mass within 2 cm of the hand and 0.4996
    within 2 cm of its mirror image under the table (5 mm cells, measured once: 2 min). The
    particle filter must split the same way and put nothing elsewhere (seeds 0-5 measured:
    0.44 to 0.60 on top, 0.37 to 0.56 underneath, at most 0.04 elsewhere). Before the
    regeneration from the motion history it settled on one mirror image or another (the
    truth in 39 of 120 seeds). At least 3 of 4 seeds (6 of 6 measured)."""
    corner = [0.248, -0.348, 0.03]
    second = _segments([-0.05, -0.1, 0.03], [0.248, -0.1, 0.03], corner)
    second = np.vstack([second, np.repeat([corner], 10, axis=0),
                        _segments(corner, [0.1, -0.348, 0.03])[1:]])
    truth = second[-1]
    mirror = truth * [1.0, 1.0, 0.0] + [0.0, 0.0, -0.03]
    ok = 0
    for seed in range(4):
        tr = BeliefTracker(scene, 1000, np.random.default_rng(seed),
                           init=scene.start_region("above"))
        assert _run(tr, PATH, scene)[-1, 1] < 0.02
        tr.step(np.zeros(3), scene.sensation(second[:1])[0])  # the unseen move
        _run(tr, second, scene)
        x, w = tr.particles, tr.weights
        top = w[np.linalg.norm(x - truth, axis=1) < 0.02].sum()
        under = w[np.linalg.norm(x - mirror, axis=1) < 0.02].sum()
        ok += top + under > 0.9 and min(top, under) > 0.25
    assert ok >= 3, ok
