"""Contract 1: the public interface of blindsearch.belief, and its basic invariants."""

from __future__ import annotations

import numpy as np
import pytest

from blindsearch.belief import (
    BeliefSummary,
    BeliefTracker,
    ParticleFilter,
    entropy_bounds,
    fit_belief_gmm,
)
from blindsearch.belief.filter import sample_uniform_feasible
from blindsearch.belief.models import TouchModel
from blindsearch.scene import Scene


@pytest.fixture(scope="module")
def scene() -> Scene:
    return Scene.default()


def test_filter_interface_and_init_forms(scene):
    rng = np.random.default_rng(0)
    pf = ParticleFilter(scene, 300, rng)
    assert pf.particles.shape == (300, 3)
    assert np.all(scene.feasible(pf.particles))
    assert pf.weights.shape == (300,)
    assert np.isclose(pf.weights.sum(), 1.0)
    assert np.isclose(pf.ess, 300.0)
    region = scene.start_region("front")
    pf = ParticleFilter(scene, 200, rng, init=region)
    assert np.all(region.contains(pf.particles))
    pf = ParticleFilter(scene, 200, rng, init=region.box)
    assert np.all(region.contains(pf.particles))
    pts = np.tile([[0.0, 0.0, 0.1]], (5, 1))
    pf = ParticleFilter(scene, 50, rng, init=pts)
    assert np.allclose(pf.particles, [0.0, 0.0, 0.1])


def test_predict_update_keep_weights_normalised_and_finite(scene):
    rng = np.random.default_rng(1)
    pf = ParticleFilter(scene, 500, rng)
    surface = scene.sensation(np.array([[0.0, 0.0, 0.03]]))[0]
    for _ in range(20):
        pf.predict([0.0, 0.0, -0.002], 0.0005)
        pf.update(surface)
        w = pf.weights
        assert np.all(np.isfinite(w)) and np.isclose(w.sum(), 1.0)
        assert 1.0 <= pf.ess <= 500.0 + 1e-9


def test_total_degeneracy_reinitialises_without_nan(scene):
    rng = np.random.default_rng(2)
    # Every particle in the air in front of the table, then a "surface" reading: nobody
    # explains it.
    pf = ParticleFilter(scene, 1000, rng, init=scene.start_region("front"), uniform_fraction=0.0)
    surface = scene.sensation(np.array([[0.0, 0.0, 0.03]]))[0]
    pf.predict(np.zeros(3), 0.0)
    pf.update(surface)
    assert pf.reinit and pf.n_reinit == 1
    assert np.all(np.isfinite(pf.weights))
    # The new belief sits where a surface is felt (table top, sides, underside, goal).
    felt = pf.weights @ scene.sensation(pf.particles)
    prior = scene.sensation(ParticleFilter(scene, 4000, rng).particles).mean(axis=0)
    assert felt[2] > 10 * prior[2]


def test_tracker_summary_fields(scene):
    tr = BeliefTracker(scene, 300, rng=np.random.default_rng(3), init=scene.start_region("above"))
    s0 = tr.summary()
    assert isinstance(s0, BeliefSummary)
    s = tr.step(np.array([0.0, 0.0, -0.002]), scene.sensation(np.array([[0, 0, 0.12]]))[0])
    for f in ("x_hat", "U", "H_lower", "H_upper", "sigma_max", "n_modes", "ess", "resampled",
              "reinit", "weights", "means", "covariances"):
        assert hasattr(s, f)
    assert s.x_hat.shape == (3,)
    assert s.U == s.H_upper and s.H_lower <= s.H_upper
    k = s.n_modes
    assert 1 <= k <= len(s.weights) and np.isclose(s.weights.sum(), 1.0)
    # x̂ is the heaviest mode component; the modes come first, heaviest first.
    assert np.allclose(s.x_hat, s.means[0]) and s.weights[0] == s.weights[:k].max()
    assert np.all(np.diff(s.weights[:k]) <= 0)
    assert tr.particles.shape == (300, 3) and tr.weights.shape == (300,)
    s1 = tr.reset(scene.start_region("front"))
    assert np.all(scene.start_region("front").contains(tr.particles))
    assert s1 is tr.summary()


def test_fit_belief_gmm_and_entropy_on_two_clusters():
    rng = np.random.default_rng(4)
    a = rng.normal([0.1, 0.0, 0.03], 0.004, size=(300, 3))
    b = rng.normal([-0.2, 0.2, 0.03], 0.004, size=(100, 3))
    x = np.vstack([a, b])
    w = np.ones(len(x))
    pi, mu, cov = fit_belief_gmm(x, w, 0.03)
    assert len(pi) == 2
    assert np.allclose(pi, [0.75, 0.25], atol=0.01)
    assert np.allclose(mu[0], [0.1, 0.0, 0.03], atol=0.002)
    lo, hi = entropy_bounds(pi, mu, cov)
    assert lo <= hi


@pytest.mark.parametrize("feature", ["edge", "surface", "air"])
def test_redraw_pool_estimates_mean_likelihood(feature):
    """The pool's estimate of Z = E_U[p(z | x)] (what the re-drawn particles carry) is
    unbiased: its average over repeats matches a 400k-point plain Monte Carlo mean."""
    scene = Scene.default()
    z = {"edge": [0.0, 1.0, 0.0, 0.0], "surface": [0.0, 0.0, 1.0, 0.0],
         "air": [0.0, 0.0, 0.0, 1.0]}[feature]
    z = np.asarray(z)
    rng = np.random.default_rng(1)
    ref_pts = sample_uniform_feasible(scene, scene.workspace, 400_000, rng)
    ref = float(np.mean(TouchModel(scene).likelihood(ref_pts, z)))
    pf = ParticleFilter(scene, 1000, rng, redraw_pool=200)
    est = []
    for _ in range(300):
        idx = np.arange(10)
        pf._x[idx] = sample_uniform_feasible(scene, scene.workspace, 10, rng)
        ll = TouchModel(scene).loglik(pf.particles, z)
        est.append(np.exp(pf._importance_redraw(idx, ll, z)))
        # the picks are where the observation is likely, and ll says so
        assert np.allclose(ll[idx], TouchModel(scene).loglik(pf.particles[idx], z))
    est = np.array(est)
    # 4 standard errors, plus 1 % for the feasible volume counted on a 48^3 grid
    assert abs(est.mean() - ref) < 4 * est.std() / np.sqrt(len(est)) + 0.01 * ref
