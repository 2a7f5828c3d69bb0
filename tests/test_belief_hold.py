"""Holding the belief GMM between refits (``BeliefTracker(summary_hold=K)``).

A held step moves the last fit by the step's displacement instead of refitting; it is
allowed only while the particle set has not changed materially. These tests check the
rule (never across a resampling, a change of the felt feature, or more than K steps in a
row; never at all with K = 0) and what it costs against the exact summary refitted on the
same particles, over scripted searches from several seeds.
"""

from __future__ import annotations

import numpy as np
import pytest

from blindsearch.belief import ROBOT_MOTION, BeliefTracker, entropy_bounds
from blindsearch.belief.gmm import fit_belief_mixture
from blindsearch.belief.scripted import scripted_path
from blindsearch.control.loop import ROBOT_SUMMARY_HOLD, make_tracker
from blindsearch.scene import Scene

SCENE = Scene.default()


def _search(seed: int, hold: int, step: float = 0.004):
    """Run a scripted search; yield (tracker, summary, held, displacement) a step."""
    rng = np.random.default_rng([seed, 7])
    region = SCENE.start_regions[seed % len(SCENE.start_regions)]
    path = scripted_path(SCENE, region.sample(1, rng)[0], rng, step=step)
    tr = BeliefTracker(SCENE, 1000, np.random.default_rng(seed), init=region,
                       motion=ROBOT_MOTION, dt=0.02, uniform_fraction=0.002,
                       summary_hold=hold)
    sens = SCENE.sensation(path)
    for i in range(1, len(path)):
        before = tr.n_held
        d = path[i] - path[i - 1]
        s = tr.step(d, sens[i])
        yield tr, s, tr.n_held > before, d, sens[i]


def test_no_hold_by_default_and_the_robot_tracker_holds():
    tr = BeliefTracker(SCENE, 100, 0)
    assert tr.summary_hold == 0
    for _ in range(20):
        tr.step(np.zeros(3), [0.0, 0.0, 0.0, 1.0])
    assert tr.n_held == 0
    robot = make_tracker(SCENE, 100, np.random.default_rng(0), None)
    assert robot.summary_hold == ROBOT_SUMMARY_HOLD > 0


@pytest.mark.parametrize("bad", [{"summary_hold": -1}, {"hold_tv": -0.1},
                                 {"hold_tv": float("nan")}])
def test_bad_hold_settings_are_refused(bad):
    with pytest.raises(ValueError, match="summary_hold"):
        BeliefTracker(SCENE, 100, 0, **bad)


def test_a_held_step_never_follows_a_material_change():
    """Across seeds: no held step after a resampling or a change of the felt feature, at
    most K held steps in a row, and a held summary is the last one moved by the step."""
    k = 3
    n_held = 0
    for seed in range(3):
        run, last_feature, prev = 0, None, None
        for tr, s, held, d, z in _search(seed, k):
            feature = int(np.argmax(z))
            if held:
                n_held += 1
                run += 1
                assert run <= k
                assert not s.resampled and not tr.filter.resampled
                assert feature == last_feature
                np.testing.assert_allclose(s.means, prev.means + d, atol=1e-12)
                assert s.U == prev.U and np.array_equal(s.covariances, prev.covariances)
            else:
                run = 0
            last_feature, prev = feature, s
    assert n_held > 100  # the rule does hold: a scripted search is mostly calm steps


@pytest.mark.slow
def test_held_summaries_stay_close_to_the_exact_refit():
    """Where a step holds, refit the exact summary on the same particles: x̂ within 1 cm
    and U within 0.1 nats in most held steps. (Measured over 8 seeds at 2 mm steps: 95 %
    and 98.7 %; the larger differences are beliefs whose heaviest mode is not unique, a
    dozen modes of ~0.12-0.15 each, where the exact x̂ itself jumps between them.)"""
    dx, du = [], []
    for seed in range(4):
        for tr, s, held, _, _ in _search(seed, ROBOT_SUMMARY_HOLD):
            if not held:
                continue
            g = fit_belief_mixture(tr.particles, tr.weights, tr.bandwidth,
                                   covariance_floor=tr.covariance_floor)
            dx.append(float(np.linalg.norm(s.x_hat - g.means[0])))
            du.append(abs(s.U - entropy_bounds(g.weights, g.means, g.covariances)[1]))
    dx, du = np.array(dx), np.array(du)
    assert len(dx) > 200
    assert np.mean(dx < 0.01) >= 0.9, np.quantile(dx, [0.5, 0.9, 0.99])
    assert np.mean(du < 0.1) >= 0.95, np.quantile(du, [0.5, 0.9, 0.99])
