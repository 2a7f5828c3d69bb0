"""The touch likelihood 1 - JSD (bits), floored, zero where infeasible; the motion model."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import jensenshannon

from blindsearch.belief import HUMAN_MOTION, MotionModel, TouchModel
from blindsearch.belief.models import jsd_bits
from blindsearch.scene import Scene


def test_jsd_bits_matches_scipy():
    rng = np.random.default_rng(0)
    p = rng.dirichlet(np.ones(4))
    q = rng.dirichlet(np.full(4, 0.3), size=100)
    q[:10] = np.eye(4)[rng.integers(0, 4, 10)]  # exact zeros too
    ref = jensenshannon(np.broadcast_to(p, q.shape), q, base=2, axis=1) ** 2
    assert np.allclose(jsd_bits(p, q), ref, atol=1e-12)
    assert np.allclose(jsd_bits(np.eye(4)[0], np.eye(4)), [0, 1, 1, 1])


def test_touch_likelihood_broadcasts_pairs_and_floors():
    """The one touch likelihood (the filter's and the planner's): ``1 - JSD`` per pair of
    rows, broadcast (hypotheses x particles), floored; one-hot opposites sit on the floor."""
    from blindsearch.belief.models import touch_likelihood

    rng = np.random.default_rng(3)
    p = rng.dirichlet(np.ones(4), size=5)
    q = rng.dirichlet(np.ones(4), size=7)
    out = touch_likelihood(p[:, None, :], q[None, :, :], 0.0)
    ref = np.array([[1.0 - jensenshannon(a, b, base=2) ** 2 for b in q] for a in p])
    assert out.shape == (5, 7)
    np.testing.assert_allclose(out, ref, atol=1e-10)
    onehot = np.eye(4)
    assert touch_likelihood(onehot[0], onehot[1], 1e-3) == pytest.approx(1e-3)


def test_likelihood_floor_and_feasibility():
    scene = Scene.default()
    model = TouchModel(scene, floor=1e-3)
    pts = np.array([
        [0.0, 0.0, 0.03],      # on the top surface
        [0.0, 0.0, 0.2],       # in the air
        [0.0, 0.0, 0.0],       # inside the table
        [0.16, 0.15, 0.04],    # inside the goal block
        [2.0, 0.0, 0.1],       # outside the workspace
    ])
    surface = scene.sensation(pts[:1])[0]
    lik = model.likelihood(pts, surface)
    assert np.isclose(lik[0], 1.0, atol=1e-6)
    assert lik[1] < 0.05  # air vs a 99 %-surface reading: JSD ~0.96 bit
    assert np.all(lik[2:] == 0.0)
    pure_air = np.array([0.0, 0.0, 0.0, 1.0])
    # A pure-surface reading at a point that feels 99 % surface, 1 % air.
    assert 0.99 < model.likelihood(pts[:1], [0.0, 0.0, 1.0, 0.0])[0] < 1.0
    assert np.isclose(model.likelihood(np.array([[0.0, 0.0, 0.2]]), [1.0, 0, 0, 0])[0], 1e-3)
    assert np.isclose(model.likelihood(np.array([[0.0, 0.0, 0.2]]), pure_air)[0], 1.0)


def test_motion_noise_law():
    m = MotionModel(diffusion=0.003, fraction=0.1)
    assert np.isclose(m.noise_std(np.zeros(3), 0.01), 0.0003)
    d = np.array([0.003, 0.004, 0.0])
    assert np.isclose(m.noise_std(d, 0.0), 0.0005)
    assert np.isclose(m.noise_std(d, 0.01), np.hypot(0.0003, 0.0005))
    assert HUMAN_MOTION.fraction > 0
