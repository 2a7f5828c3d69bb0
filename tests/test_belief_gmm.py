"""Weighted EM against scikit-learn on replicated data; weighted mean-shift; the belief GMM."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from sklearn.cluster import MeanShift
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

from blindsearch.belief import fit_belief_gmm
from blindsearch.belief.em import component_logpdf, labelled_moments, weighted_em
from blindsearch.belief.linalg3 import (
    SYM3_IU,
    det3,
    max_eigval_sym3,
    sym3_cofactors,
    sym3_quadform,
)
from blindsearch.belief.meanshift import (
    _first_of_each,
    cell_keys,
    grid_keys,
    weighted_mean_shift,
)


def test_closed_form_3x3():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50, 3, 3))
    s = a @ np.swapaxes(a, 1, 2) + 0.1 * np.eye(3)
    iu = ([0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2])  # 00, 11, 22, 01, 02, 12
    assert np.array_equal(SYM3_IU, iu)
    c6, det = sym3_cofactors(s[:, iu[0], iu[1]].T)
    inv = np.linalg.inv(s)
    assert np.allclose(c6 / det, inv[:, iu[0], iu[1]].T)
    assert np.allclose(det, np.linalg.det(s)) and np.allclose(det3(s), det)
    assert np.allclose(max_eigval_sym3(s), np.linalg.eigvalsh(s)[:, -1])
    assert np.allclose(max_eigval_sym3(np.eye(3)[None] * 2.0), 2.0)
    d = rng.normal(size=(50, 3))
    q, det6 = sym3_quadform(s[:, iu[0], iu[1]].T, d)
    assert np.allclose(q, np.einsum("pa,pab,pb->p", d, np.linalg.inv(s), d))
    assert np.allclose(det6, np.linalg.det(s))


def test_component_logpdf_matches_scipy():
    from scipy.stats import multivariate_normal

    rng = np.random.default_rng(1)
    x = rng.normal(size=(40, 3)) * 0.1
    mu = rng.normal(size=(3, 3)) * 0.1
    a = rng.normal(size=(3, 3, 3)) * 0.05
    cov = a @ np.swapaxes(a, 1, 2) + 1e-4 * np.eye(3)
    got = component_logpdf(x, mu, cov)
    for k in range(3):
        assert np.allclose(got[:, k], multivariate_normal(mu[k], cov[k]).logpdf(x))


@pytest.mark.parametrize("n_iter", [1, 5])
def test_weighted_em_equals_sklearn_on_replicated_data(n_iter):
    rng = np.random.default_rng(2)
    x = np.vstack([rng.normal([0, 0, 0], 0.02, (60, 3)), rng.normal([0.1, 0.05, 0], 0.03,
                                                                   (40, 3))])
    counts = rng.integers(1, 6, size=len(x))
    rep = np.repeat(x, counts, axis=0)
    pi0 = np.array([0.5, 0.5])
    mu0 = np.array([[0.01, 0.0, 0.0], [0.08, 0.04, 0.01]])
    cov0 = np.stack([np.eye(3) * 0.03 ** 2] * 2)
    reg = 1e-6
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        ref = GaussianMixture(2, covariance_type="full", max_iter=n_iter, tol=0.0, n_init=1,
                              reg_covar=reg, weights_init=pi0, means_init=mu0,
                              precisions_init=np.linalg.inv(cov0)).fit(rep)
    pi, mu, cov, _ = weighted_em(x, counts.astype(float), pi0, mu0, cov0, n_iter=n_iter,
                                 reg_covar=reg)
    assert np.allclose(pi, ref.weights_, atol=1e-10)
    assert np.allclose(mu, ref.means_, atol=1e-10)
    assert np.allclose(cov, ref.covariances_, atol=1e-12)


def test_weighted_mean_shift_matches_sklearn_flat_kernel_on_replicated_data():
    rng = np.random.default_rng(3)
    centers = np.array([[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0.05]])
    x = np.vstack([rng.normal(c, 0.01, (50, 3)) for c in centers])
    counts = rng.integers(1, 4, size=len(x))
    bw = 0.05
    ref = MeanShift(bandwidth=bw, seeds=x[::5]).fit(np.repeat(x, counts, axis=0))
    modes, _ = weighted_mean_shift(x, counts.astype(float), x[::5], bw, kernel="flat",
                                   max_iter=100, tol=1e-6)
    assert len(modes) == len(ref.cluster_centers_) == 3
    for m in ref.cluster_centers_:
        assert np.min(np.linalg.norm(modes - m, axis=1)) < 1e-4


def test_gaussian_mean_shift_climbs_to_the_weighted_mode():
    # Particles on a regular 5 mm lattice (so the kernel density has no sampling bumps).
    g = np.arange(-0.1, 0.1001, 0.005)
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    target = np.array([0.03, -0.02, 0.01])
    w = np.exp(-np.sum((x - target) ** 2, axis=1) / (2 * 0.02 ** 2))
    modes, dens = weighted_mean_shift(x, w, np.zeros((1, 3)), 0.01, max_iter=200, tol=1e-5)
    # The weighted KDE of a Gaussian weight profile is a Gaussian with the same centre.
    assert np.linalg.norm(modes[0] - target) < 0.001


def test_belief_gmm_finds_every_hypothesis_and_the_edge_tail():
    rng = np.random.default_rng(5)
    corners = np.array([[0.25, 0.35, 0.03], [-0.25, 0.35, 0.03], [0.25, -0.35, 0.03]])
    x = np.vstack([rng.normal(c, 0.003, (300, 3)) for c in corners])
    w = np.concatenate([np.full(300, 0.5), np.full(300, 0.3), np.full(300, 0.2)])
    pi, mu, cov = fit_belief_gmm(x, w, 0.03)
    assert len(pi) == 3
    assert np.allclose(pi, [0.5, 0.3, 0.2], atol=0.01)
    assert np.allclose(mu, corners, atol=0.001)
    # Covariance: sample covariance + floor^2 (2 mm).
    assert np.allclose(np.sqrt(cov[0].diagonal()), np.sqrt(0.003 ** 2 + 0.002 ** 2), rtol=0.15)
    # A long thin tail along an edge far from the main mode is represented, not folded in.
    tail = np.column_stack([rng.uniform(-0.2, 0.2, 400), np.full(400, -0.348),
                            np.full(400, 0.03)])
    x2 = np.vstack([rng.normal(corners[0], 0.003, (600, 3)), tail])
    w2 = np.concatenate([np.full(600, 0.9 / 600), np.full(400, 0.1 / 400)])
    for kernel in ("flat", "gaussian"):  # n_seeds=8: the Gaussian summary's second pass
        pi2, mu2, _ = fit_belief_gmm(x2, w2, 0.03, n_seeds=8, kernel=kernel)
        near_tail = np.abs(mu2[:, 1] + 0.348) < 0.01
        assert near_tail.any() and np.isclose(pi2[near_tail].sum(), 0.1, atol=0.02), kernel
        assert np.allclose(mu2[0], corners[0], atol=0.001), kernel


def _sklearn_reference_u(x: np.ndarray, bandwidth: float, floor: float) -> float:
    """U of the benchmark's reference: MeanShift (flat kernel of the same smoothing,
    radius sqrt(7) h, a seed at every point) + GaussianMixture from its centres."""
    from blindsearch.belief import entropy_bounds

    ms = MeanShift(bandwidth=np.sqrt(7.0) * bandwidth).fit(x)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm = GaussianMixture(len(ms.cluster_centers_), covariance_type="full",
                             means_init=ms.cluster_centers_, reg_covar=floor ** 2,
                             random_state=0).fit(x)
    return entropy_bounds(gm.weights_, gm.means_, gm.covariances_)[1]


def test_outliers_do_not_inflate_the_mode_and_u_matches_sklearn():
    """A localised belief (sd 4 mm) plus 0.3 % of its points scattered over the workspace,
    as the uniform re-draws leave them. Folded into the mode, the outliers inflate its
    covariance tenfold in volume; as their own components (the Gaussian summary's cubes, the
    flat summary's centres) they leave it alone and U agrees with the MeanShift +
    GaussianMixture reference."""
    from blindsearch.belief import entropy_bounds
    from blindsearch.belief.gmm import fit_belief_mixture

    rng = np.random.default_rng(11)
    core = rng.normal([0.2, 0.3, 0.03], 0.004, (997, 3))
    stray = rng.uniform([-0.45, -0.55, -0.1], [0.45, 0.55, 0.28], (3, 3))
    x = np.vstack([core, stray])
    w = np.ones(len(x))
    g = fit_belief_mixture(x, w, 0.03, kernel="gaussian")
    assert g.n_modes == 1 and len(g.weights) == 4
    assert np.isclose(g.weights.sum(), 1.0) and np.isclose(g.weights[0], 0.997)
    want = np.cov(core.T, bias=True) + 0.002 ** 2 * np.eye(3)
    np.testing.assert_allclose(g.covariances[0], want, rtol=0.02, atol=1e-8)
    u = entropy_bounds(g.weights, g.means, g.covariances)[1]
    ref = _sklearn_reference_u(x, 0.03, 0.002)
    assert abs(u - ref) < 0.05
    flat = fit_belief_mixture(x, w, 0.03, kernel="flat")
    assert len(flat.weights) == 4 and np.isclose(flat.weights[0], 0.997)
    assert abs(entropy_bounds(flat.weights, flat.means, flat.covariances)[1] - ref) < 0.05
    # Negative control: folding them into the mode (the earlier behaviour) is far off.
    folded = fit_belief_gmm(x, w, 0.03, kernel="gaussian", outlier_factor=None)
    assert entropy_bounds(*folded)[1] - ref > 1.0
    # The tuple interface is the same mixture.
    np.testing.assert_array_equal(fit_belief_gmm(x, w, 0.03, kernel="gaussian")[1], g.means)


def test_one_stretch_of_edge_is_not_split_into_a_chain():
    """A hypothesis spread 20 cm along an edge: modes closer than the flat kernel's
    radius are one mode (as MeanShift suppresses centres within its radius), so U agrees
    with the reference; half-bandwidth merging leaves a chain of overlapping components
    whose upper bound overstates U. (The Gaussian summary's merge radius; the flat summary
    suppresses centres within its radius by construction.)"""
    from blindsearch.belief import entropy_bounds

    rng = np.random.default_rng(12)
    x = np.column_stack([rng.normal(0.248, 0.002, 1000), rng.uniform(0.0, 0.2, 1000),
                         rng.normal(0.027, 0.002, 1000)])
    w = np.ones(len(x))
    ref = _sklearn_reference_u(x, 0.03, 0.002)
    for kernel in ("gaussian", "flat"):
        pi, mu, cov = fit_belief_gmm(x, w, 0.03, kernel=kernel)
        assert len(pi) <= 2, kernel
        assert abs(entropy_bounds(pi, mu, cov)[1] - ref) < 0.05, kernel
    chain = fit_belief_gmm(x, w, 0.03, kernel="gaussian", merge_radius=0.015)
    assert len(chain[0]) >= 4 and entropy_bounds(*chain)[1] - ref > 0.5


def test_weighted_belief_gmm_agrees_with_meanshift_and_gaussianmixture_on_an_edge():
    """kernel="flat": the issue's agreement tolerances against the scikit-learn reference, on
    the kind of belief where the Gaussian kernel's summary can differ: two stretches of the
    same edge (a ridge each) and a few strays, with integer weights, so that the reference
    can be fitted on the replicated, unweighted particles. Every heavy (>= 5 %) reference
    component's mean is within half a bandwidth of one of our modes and U is within 0.05
    nats."""
    from blindsearch.belief import entropy_bounds

    rng = np.random.default_rng(21)

    def ridge(y0, y1, n):
        return np.column_stack([rng.normal(0.248, 0.003, n), rng.uniform(y0, y1, n),
                                rng.normal(0.028, 0.003, n)])

    x = np.vstack([ridge(-0.15, 0.05, 300), ridge(0.15, 0.30, 200),
                   rng.uniform([-0.45, -0.55, -0.1], [0.45, 0.55, 0.28], (4, 3))])
    counts = rng.integers(1, 4, size=len(x))
    g_pi, g_mu, g_cov = fit_belief_gmm(x, counts.astype(float), 0.03, kernel="flat")
    rep = np.repeat(x, counts, axis=0)
    ms = MeanShift(bandwidth=np.sqrt(7.0) * 0.03).fit(rep)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm = GaussianMixture(len(ms.cluster_centers_), covariance_type="full",
                             means_init=ms.cluster_centers_, reg_covar=0.002 ** 2,
                             random_state=0).fit(rep)
    heavy = gm.means_[gm.weights_ >= 0.05]
    assert len(heavy) >= 2
    for m in heavy:
        assert np.min(np.linalg.norm(g_mu - m, axis=1)) < 0.015
    u_ref = entropy_bounds(gm.weights_, gm.means_, gm.covariances_)[1]
    assert abs(entropy_bounds(g_pi, g_mu, g_cov)[1] - u_ref) < 0.05


def test_flat_kernel_keeps_isolated_particles_as_light_components():
    """kernel="flat": strays are components of their own (as MeanShift leaves them clusters
    of their own) but not modes when lighter than min_weight; the mode's covariance is the
    core's, and U agrees with the reference on the replicated particles."""
    from blindsearch.belief import entropy_bounds
    from blindsearch.belief.gmm import fit_belief_mixture

    rng = np.random.default_rng(11)
    core = rng.normal([0.2, 0.3, 0.03], 0.004, (997, 3))
    stray = rng.uniform([-0.45, -0.55, -0.1], [0.45, 0.55, 0.28], (3, 3))
    x = np.vstack([core, stray])
    # The core's particles weigh twice as much: each stray holds 0.05 % of the mass.
    w = np.concatenate([np.full(len(core), 2.0), np.ones(len(stray))])
    g = fit_belief_mixture(x, w, 0.03, kernel="flat")
    assert g.n_modes == 1 and len(g.weights) == 4
    assert np.isclose(g.weights.sum(), 1.0) and np.isclose(g.weights[0], 1994 / 1997)
    want = np.cov(core.T, bias=True) + 0.002 ** 2 * np.eye(3)
    np.testing.assert_allclose(g.covariances[0], want, rtol=0.02, atol=1e-8)
    ref = _sklearn_reference_u(np.repeat(x, w.astype(int), axis=0), 0.03, 0.002)
    assert abs(entropy_bounds(g.weights, g.means, g.covariances)[1] - ref) < 0.05


def test_belief_gmm_rejects_unknown_settings():
    x = np.random.default_rng(0).normal(size=(50, 3)) * 0.01
    with pytest.raises(ValueError, match="kernel"):
        fit_belief_gmm(x, np.ones(50), 0.03, kernel="epanechnikov")
    with pytest.raises(ValueError, match="em_init"):
        fit_belief_gmm(x, np.ones(50), 0.03, kernel="flat", em_init="kmeans")


def test_tracker_passes_its_gmm_settings_to_the_summary():
    from blindsearch.belief import BeliefTracker
    from blindsearch.scene import Scene

    scene = Scene.default()
    with pytest.raises(ValueError, match="kernel"):
        BeliefTracker(scene, 200, 0, gmm={"kernel": "bogus"})
    a = BeliefTracker(scene, 300, 0, init=scene.start_region("above"))
    b = BeliefTracker(scene, 300, 0, init=scene.start_region("above"), gmm={"kernel": "gaussian"})
    sa, sb = a.step([0.0, 0.0, -0.002], [0, 0, 0, 1]), b.step([0.0, 0.0, -0.002], [0, 0, 0, 1])
    # Same particles (the summary does not touch the filter before a resampling), other
    # summaries: the Gaussian one caps its modes differently in a belief spread in the air.
    np.testing.assert_array_equal(a.particles, b.particles)
    assert np.isfinite(sb.U) and sb.U != sa.U


def _labelled_moments_by_column(x, w, lab, k):
    """The hard-assignment moments one bincount a column: what labelled_moments' stacked
    bincounts must reproduce to the bit."""
    wk = np.bincount(lab, weights=w, minlength=k)
    safe = np.maximum(wk, 1e-300)
    mu = np.stack([np.bincount(lab, weights=w * x[:, a], minlength=k) for a in range(3)],
                  axis=1) / safe[:, None]
    d = x - mu[lab]
    cov = np.empty((k, 3, 3))
    for a in range(3):
        for b in range(a, 3):
            cov[:, a, b] = cov[:, b, a] = np.bincount(lab, weights=w * d[:, a] * d[:, b],
                                                      minlength=k) / safe
    return wk, mu, cov


@pytest.mark.parametrize("k", [1, 3, 40])
def test_labelled_moments_are_the_per_column_bincounts_to_the_bit(k):
    rng = np.random.default_rng(k)
    x = rng.normal(size=(500, 3)) * [0.3, 0.2, 0.01] + [0.1, -0.2, 0.05]
    w = rng.random(500)
    w /= w.sum()
    lab = rng.integers(0, k + 2, 500) % k  # some labels more often, none may be empty
    if k > 1:
        lab[lab == k - 1] = 0  # an empty label: mass 0, mean and covariance 0
    for got, want in zip(labelled_moments(x, w, lab, k), _labelled_moments_by_column(x, w, lab, k),
                         strict=True):
        assert np.array_equal(got, want)


def test_cell_keys_label_cells_as_grid_keys_do():
    rng = np.random.default_rng(0)
    for scale in (0.05, 1e3, 1e7):  # the last one beyond the radix: grid_keys' own path
        cells = np.floor(rng.normal(size=(400, 3)) * scale / 0.02)
        cells[::7] = cells[3]  # repeated cells
        want = np.unique(grid_keys(cells.astype(np.int64)), return_inverse=True,
                         return_index=True)
        got = np.unique(cell_keys(cells), return_inverse=True, return_index=True)
        assert np.array_equal(got[1], want[1]) and np.array_equal(got[2], want[2])


def test_first_of_each_cell_is_numpy_unique_first_index():
    rng = np.random.default_rng(1)
    thr = 0.02
    for n_same in (0, 10):
        s = rng.normal(size=(60, 3)) * 0.5
        s[10:10 + n_same] = s[0] + 1e-4  # seeds in the first one's cell
        _, first = np.unique(grid_keys(np.round(s / thr).astype(np.int64)),
                             return_index=True)
        got = _first_of_each(s, thr)
        if len(first) == len(s):
            assert got is None
        else:
            assert np.array_equal(got, np.sort(first))
    assert n_same and got is not None and len(got) <= 60 - n_same
