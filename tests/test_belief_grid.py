"""The particle filter against an exact grid Bayes filter on the same scene, sensations and
motions (a 3-D scenario near a table corner: down onto the table, along x onto an edge,
along the edge into the corner)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter
from scipy.ndimage import shift as nd_shift
from scipy.spatial.distance import jensenshannon

from blindsearch.belief import ParticleFilter
from blindsearch.scene import Box, Scene

H = 0.0025  # grid spacing = step length, so the grid's shifts are exact
SIGMA = 0.0025  # motion noise per step
FLOOR = 1e-3
EPS = 0.01  # uniform fraction


@pytest.fixture(scope="module")
def scenario():
    scene = Scene.default().with_params(
        workspace=Box.from_bounds([0.17, 0.26, 0.0], [0.29, 0.38, 0.06]))
    axes = [np.arange(lo + H / 2, hi, H) for lo, hi in zip(scene.workspace.lo,
                                                           scene.workspace.hi, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    shape = grid.shape[:3]
    pts = grid.reshape(-1, 3)
    feasible = scene.feasible(pts).reshape(shape)
    mv = scene.sensation(pts)
    truth = [np.array([0.2175, 0.3125, 0.05])]
    moves = ([np.array([0, 0, -H])] * 8 + [np.array([H, 0, 0])] * 12
             + [np.array([0, H, 0])] * 14)
    for d in moves:
        truth.append(truth[-1] + d)
    z = scene.sensation(np.array(truth))

    def likelihood(zk):
        # scipy's jensenshannon returns the square root of the divergence.
        js = jensenshannon(np.broadcast_to(zk, mv.shape), mv, base=2, axis=1) ** 2
        return np.maximum(1.0 - js, FLOOR).reshape(shape) * feasible

    prior = feasible / feasible.sum()
    p = prior * likelihood(z[0])
    p /= p.sum()
    posts = []
    for k, d in enumerate(moves, start=1):
        q = nd_shift(p, d / H, order=0, mode="constant", cval=0.0)
        q = gaussian_filter(q, SIGMA / H, mode="constant", cval=0.0, truncate=4.0) * feasible
        q = (1 - EPS) * q / q.sum() + EPS * prior
        p = q * likelihood(z[k])
        p /= p.sum()
        w = p.reshape(-1)
        m = w @ pts
        c = ((pts - m) * w[:, None]).T @ (pts - m)
        posts.append((m, c))
    return scene, moves, z, posts


def _run(scene, moves, z, **params):
    pf = ParticleFilter(scene, 20000, np.random.default_rng(0), uniform_fraction=EPS,
                        likelihood_floor=FLOOR, **params)
    pf.update(z[0])
    out = []
    for k, d in enumerate(moves, start=1):
        pf.predict(d, SIGMA)
        pf.update(z[k])
        out.append((pf.mean(), pf.covariance()))
    return out


def test_plain_regularised_filter_matches_grid(scenario):
    scene, moves, z, posts = scenario
    got = _run(scene, moves, z, n_moves=0)
    # Tolerance: the grid's half cell (1.25 mm; the contact logistic is 1 mm wide) plus
    # Monte Carlo error (~0.5 mm at N = 20000).
    for (gm, gc), (pm, pc) in zip(posts, got, strict=True):
        assert np.all(np.abs(pm - gm) < 0.003), (pm, gm)
        # Each resampling adds the kernel's h^2 S / (n + 4) (~5 % of the variance at
        # N = 20000); at first contact the layer is ~2 grid cells thick.
        ratio = np.sqrt(np.diag(pc) / np.diag(gc))
        assert np.all((ratio > 0.8) & (ratio < 1.3)), ratio


def test_resample_move_filter_tracks_grid(scenario):
    """The default (2 Metropolis moves under the current likelihood) keeps the posterior
    mean; it widens the spread where the likelihood is flat but the motion history is
    not (documented in filter.py)."""
    scene, moves, z, posts = scenario
    got = _run(scene, moves, z)
    for (gm, gc), (pm, pc) in zip(posts, got, strict=True):
        assert np.all(np.abs(pm - gm) < 0.005), (pm, gm)
        ratio = np.sqrt(np.diag(pc) / np.diag(gc))
        assert np.all((ratio > 0.85) & (ratio < 1.7)), ratio
    # At the end (in the corner) both are tight and agree closely.
    (gm, gc), (pm, pc) = posts[-1], got[-1]
    assert np.all(np.abs(pm - gm) < 0.002)


def test_importance_sampled_redraws_match_grid(scenario):
    """Picking the re-drawn particles from a likelihood-weighted pool leaves the filter's
    target unchanged: the same grid posterior, at the plain filter's tolerance."""
    scene, moves, z, posts = scenario
    got = _run(scene, moves, z, n_moves=0, redraw_pool=200)
    for (gm, gc), (pm, pc) in zip(posts, got, strict=True):
        assert np.all(np.abs(pm - gm) < 0.003), (pm, gm)
        ratio = np.sqrt(np.diag(pc) / np.diag(gc))
        assert np.all((ratio > 0.8) & (ratio < 1.3)), ratio
