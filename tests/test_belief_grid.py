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
MOVES = ([np.array([0, 0, -H])] * 8 + [np.array([H, 0, 0])] * 12
         + [np.array([0, H, 0])] * 14)


def _grid_filter(moves, wrong=None):
    """The exact grid filter over ``moves`` from (0.2175, 0.3125, 0.05): the scene, the
    sensations, the true positions, the posterior (mean, covariance) after each move and its
    mass within 1 cm of the truth at the end. The initial belief is uniform over the feasible
    cells, or over those inside the box ``wrong`` = (lo, hi)."""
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
    for d in moves:
        truth.append(truth[-1] + d)
    truth = np.array(truth)
    z = scene.sensation(truth)

    def likelihood(zk):
        # scipy's jensenshannon returns the square root of the divergence.
        js = jensenshannon(np.broadcast_to(zk, mv.shape), mv, base=2, axis=1) ** 2
        return np.maximum(1.0 - js, FLOOR).reshape(shape) * feasible

    prior = feasible / feasible.sum()
    if wrong is None:
        p = prior * likelihood(z[0])
    else:
        p = np.all((grid >= wrong[0]) & (grid <= wrong[1]), axis=-1) * likelihood(z[0])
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
    near = np.linalg.norm(pts - truth[-1], axis=1) < 0.01
    return scene, z, truth, posts, float(p.reshape(-1)[near].sum())


@pytest.fixture(scope="module")
def scenario():
    scene, z, _, posts, _ = _grid_filter(MOVES)
    return scene, MOVES, z, posts


def _run(scene, moves, z, **params):
    # The mechanisms under the default, without its regeneration (tested against the
    # GridFilter in test_belief_oracle.py).
    pf = ParticleFilter(scene, 20000, np.random.default_rng(0), uniform_fraction=EPS,
                        likelihood_floor=FLOOR, **{"regenerate_threshold": 0.0, **params})
    pf.update(z[0])
    out = []
    for k, d in enumerate(moves, start=1):
        pf.predict(d, SIGMA)
        pf.update(z[k])
        out.append((pf.mean(), pf.covariance()))
    return out


def test_plain_regularised_filter_matches_grid(scenario):
    scene, moves, z, posts = scenario
    got = _run(scene, moves, z, n_moves=0, redraw_pool=0)  # plain re-draws (not the default)
    # The grid's half cell (1.25 mm; the contact logistic is 1 mm wide) plus Monte Carlo
    # error. Over filter seeds 0-39 the largest deviation of the mean over the 34 steps is
    # 2.2 +- 0.4 mm (at most 3.4 mm) and the sd ratios span 0.82 to 1.25: the bounds lie
    # 5 to 7 sd beyond the means of those statistics (a maximum's Gumbel tail puts that
    # below 1e-3 together), so they hold for any seed, not only for seed 0.
    for (gm, gc), (pm, pc) in zip(posts, got, strict=True):
        assert np.all(np.abs(pm - gm) < 0.005), (pm, gm)
        # Each resampling adds the kernel's h^2 S / (n + 4) (~5 % of the variance at
        # N = 20000); at first contact the layer is ~2 grid cells thick.
        ratio = np.sqrt(np.diag(pc) / np.diag(gc))
        assert np.all((ratio > 0.75) & (ratio < 1.35)), ratio


def test_resample_move_filter_tracks_grid(scenario):
    """The default (2 Metropolis moves under the current likelihood) keeps the posterior
    mean; it widens the spread where the likelihood is flat but the motion history is
    not (documented in filter.py). Bounds as above (seeds 0-39: largest deviation of the
    mean 3.5 +- 0.6 mm, at most 4.6; sd ratios 0.98 to 1.56; 1.0 mm at most at the end)."""
    scene, moves, z, posts = scenario
    got = _run(scene, moves, z)
    for (gm, gc), (pm, pc) in zip(posts, got, strict=True):
        assert np.all(np.abs(pm - gm) < 0.007), (pm, gm)
        ratio = np.sqrt(np.diag(pc) / np.diag(gc))
        assert np.all((ratio > 0.85) & (ratio < 1.75)), ratio
    # At the end (in the corner) both are tight and agree closely.
    (gm, gc), (pm, pc) = posts[-1], got[-1]
    assert np.all(np.abs(pm - gm) < 0.002)


def test_importance_sampled_redraws_match_grid(scenario):
    """Picking the re-drawn particles from a likelihood-weighted pool leaves the filter's
    target unchanged: the same grid posterior, at the plain filter's tolerance (seeds 0-39:
    largest deviation of the mean 2.2 +- 0.4 mm, at most 3.1; sd ratios 0.84 to 1.27)."""
    scene, moves, z, posts = scenario
    got = _run(scene, moves, z, n_moves=0, redraw_pool=200)
    for (gm, gc), (pm, pc) in zip(posts, got, strict=True):
        assert np.all(np.abs(pm - gm) < 0.005), (pm, gm)
        ratio = np.sqrt(np.diag(pc) / np.diag(gc))
        assert np.all((ratio > 0.75) & (ratio < 1.35)), ratio


def test_a_false_belief_recovers_through_the_uniform_component_as_the_exact_filter_does():
    """The false-belief experiment against the exact filter: the belief starts uniform
    over a 1 cm cube in the air beside the table, 5.4 cm from the hand, which feels air there
    too; at touch-down the cube is contradicted. The exact filter's transition keeps a
    uniform component (1 - EPS) K + EPS U, and that component is what the filter's 1 %
    re-drawn particles (importance-sampled, the default) represent: the particle filter
    (default settings) must follow the exact posterior away from the cube onto the truth,
    step by step, and end on it as the grid does (the path ends with a pause in the corner).

    Deterministic in the mechanism, not a lucky seed: over filter seeds 0-29 the largest
    deviation from the grid's mean is 4.3 +- 1.5 mm (at most 8.1, in the steps after the
    touch), 0.2 +- 0.06 mm at the end, the mass within 1 cm of the truth at the end 0.59
    +- 0.007 (the grid's 0.63 on its 2.5 mm cells): the bounds are mean + 5 sd or looser.
    Regeneration is off here (the mechanism under it). On the default scene the paper's
    version on the surface ends split between the truth and its mirror image under the
    table, as the exact posterior does (test_belief_localisation.py)."""
    moves = MOVES + [np.zeros(3)] * 8
    wrong = (np.array([0.265, 0.29, 0.045]), np.array([0.275, 0.30, 0.055]))
    scene, z, truth, posts, grid_mass = _grid_filter(moves, wrong)
    rng = np.random.default_rng(0)
    pf = ParticleFilter(scene, 20000, rng, init=wrong[0] + rng.random((20000, 3)) * 0.01,
                        uniform_fraction=EPS, likelihood_floor=FLOOR, regenerate_threshold=0.0)
    pf.update(z[0])
    means = []
    for k, d in enumerate(moves, start=1):
        pf.predict(d, SIGMA)
        pf.update(z[k])
        assert not pf.reinit  # recovered by the uniform component, not by a restart
        means.append(pf.mean())
    means, grid = np.array(means), np.array([m for m, _ in posts])
    # Wrong before the touch (the grid too), then the exact filter's recovery, followed.
    assert np.all(np.linalg.norm(means[:6] - truth[1:7], axis=1) > 0.04)
    assert np.all(np.linalg.norm(grid[:6] - truth[1:7], axis=1) > 0.04)
    assert np.all(np.linalg.norm(means - grid, axis=1) < 0.012)
    assert np.linalg.norm(means[-1] - grid[-1]) < 0.0005
    assert np.linalg.norm(grid[-1] - truth[-1]) < 0.01
    near = np.linalg.norm(pf.particles - truth[-1], axis=1) < 0.01
    assert grid_mass > 0.5 and pf.weights[near].sum() > 0.5  # most of it (none at first)
