"""Numerical edge cases (issue #19, item 3): degenerate but valid data is handled, never NaN.

1. The particle filter: zero and underflowing likelihoods, every particle infeasible, the
   weighted particles becoming impossible while only weightless ones explain the touch,
   no motion for many steps, a 1 m jump, N = 2.
2. The belief GMM: one cluster, identical particles, a coplanar cloud, N = 1 and 2.
3. The policy fit: duplicated triples, a constant column, more components than triples.
4. GMR queried far from every component (1e3 m, U = 1e6).
5. The authors' ASCII models with a non positive definite covariance.

Every stochastic check runs over many seeds; references are closed forms, scipy, or the
definition recomputed independently.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.special import logsumexp, softmax
from scipy.stats import multivariate_normal

from blindsearch.belief import BeliefTracker, ParticleFilter, entropy_bounds, fit_belief_mixture
from blindsearch.belief.models import TouchModel
from blindsearch.errors import BadInput
from blindsearch.models import (
    DirectionConsistentGMR,
    ModelRepairWarning,
    PlainGMR,
    SampledGMR,
    fit_policy,
    import_chambrier,
)
from blindsearch.models.fit import training_matrix
from blindsearch.models.model import DIRECTION_DIMS, INPUT_DIMS
from blindsearch.models.testing import synthetic_triples
from blindsearch.scene import AIR, SURFACE, Scene

REPO = Path(__file__).resolve().parents[1]
MODELS = REPO.parent / "shared" / "reference-models" / "chambrier2013"
SEEDS = range(8)
LOG_2PI_E = float(np.log(2.0 * np.pi * np.e))


@pytest.fixture(scope="module")
def scene() -> Scene:
    return Scene.default()


# ---- checks ----------------------------------------------------------------------------
def assert_distribution(w: np.ndarray, n: int) -> None:
    assert w.shape == (n,)
    assert np.all(np.isfinite(w)) and np.all(w >= 0)
    assert abs(w.sum() - 1.0) < 1e-12


def assert_filter_ok(pf: ParticleFilter) -> None:
    assert pf.particles.shape == (pf.n, 3) and np.all(np.isfinite(pf.particles))
    assert_distribution(pf.weights, pf.n)
    assert 1.0 - 1e-9 <= pf.ess <= pf.n + 1e-9
    assert np.all(np.isfinite(pf.mean())) and np.all(np.isfinite(pf.covariance()))


def assert_gmm_ok(w: np.ndarray, mu: np.ndarray, cov: np.ndarray) -> tuple[float, float]:
    k = len(w)
    assert k >= 1 and mu.shape == (k, 3) and cov.shape == (k, 3, 3)
    assert_distribution(w, k)
    assert np.all(np.isfinite(mu)) and np.all(np.isfinite(cov))
    np.testing.assert_allclose(cov, cov.transpose(0, 2, 1), rtol=0, atol=1e-18)
    np.linalg.cholesky(cov)  # raises unless every covariance is positive definite
    lo, hi = entropy_bounds(w, mu, cov)
    assert np.isfinite(lo) and np.isfinite(hi) and lo <= hi + 1e-9
    return lo, hi


def assert_summary_ok(s, scene: Scene, n: int, stepped: bool = True) -> None:
    assert s.x_hat.shape == (3,) and np.all(np.isfinite(s.x_hat))
    lo, hi = assert_gmm_ok(s.weights, s.means, s.covariances)
    assert s.U == s.H_upper and s.U == pytest.approx(hi) and s.H_lower == pytest.approx(lo)
    assert np.isfinite(s.sigma_max) and s.sigma_max > 0
    assert 1 <= s.n_modes <= len(s.weights)
    assert 1.0 - 1e-9 <= s.ess <= n + 1e-9
    if stepped:  # weighted particles are feasible after an update: x̂ is a mean of them
        assert scene.in_workspace(s.x_hat).all()


def feasible_mass(pf: ParticleFilter, scene: Scene) -> float:
    return float(pf.weights[scene.feasible(pf.particles)].sum())


def gaussian_entropy(cov: np.ndarray) -> float:
    return 0.5 * (3 * LOG_2PI_E + float(np.linalg.slogdet(cov)[1]))


def walk(scene: Scene, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """A true hand path: down onto the table top from 5 cm above it, then along +x.
    Returns the displacements (n, 3) and the sensations felt after each (n, 4)."""
    p = np.array([-0.05, 0.05, 0.08])
    pos = []
    for _ in range(n_steps):
        p = p + ([0.0, 0.0, -0.004] if p[2] > 0.03 else [0.005, 0.0, 0.0])
        pos.append(p)
    pos = np.array(pos)
    d = np.diff(np.vstack([[-0.05, 0.05, 0.08], pos]), axis=0)
    return d, scene.sensation(pos)


# ---- 1. the particle filter ----------------------------------------------------------
class ZeroModel(TouchModel):
    """Every position has likelihood exactly zero (a sensation nothing can produce)."""

    def loglik(self, points, sensation):
        return np.full(len(np.atleast_2d(points)), -np.inf)


X_STAR = np.array([0.1, -0.1, 0.15])


class UnderflowModel(TouchModel):
    """A Gaussian bump at X_STAR times exp(-1e6): exp() of every log-likelihood is 0."""

    def loglik(self, points, sensation):
        pts = np.atleast_2d(points)
        ll = -1e6 - np.sum((pts - X_STAR) ** 2, axis=1) / (2 * 0.05 ** 2)
        ll[~self.scene.feasible(pts)] = -np.inf
        return ll


@pytest.mark.parametrize("redraw_pool", [0, 200])
def test_all_zero_likelihoods_reinitialise_to_a_valid_uniform_belief(scene, redraw_pool):
    air = scene.sensation([[0.0, 0.0, 0.2]])[0]
    for seed in SEEDS:
        pf = ParticleFilter(scene, 200, seed, model=ZeroModel(scene), redraw_pool=redraw_pool)
        for step in range(3):
            pf.predict([0.01, 0.0, 0.0], 0.002)
            pf.update(air)
            assert pf.reinit and pf.n_reinit == step + 1
            assert_filter_ok(pf)
            # Nothing is known: equal weights on fresh particles over the feasible space.
            np.testing.assert_allclose(pf.weights, 1.0 / 200, rtol=1e-12)
            assert np.all(scene.feasible(pf.particles))
    tr = BeliefTracker(scene, 200, 0, model=ZeroModel(scene))
    for _ in range(3):
        assert_summary_ok(tr.step(np.zeros(3), air), scene, 200)


def test_underflowing_likelihoods_are_weighed_in_log_space(scene):
    z = scene.sensation([[0.0, 0.0, 0.2]])[0]
    closer = 0
    for seed in SEEDS:
        # No resampling, so the weights after the update are the posterior's, comparable
        # with scipy's softmax of the log-likelihoods.
        # No regeneration either: the test is of the update's arithmetic.
        pf = ParticleFilter(scene, 500, seed, model=UnderflowModel(scene),
                            resample_threshold=0.0, uniform_fraction=0.0,
                            regenerate_threshold=0.0)
        pf.predict(np.zeros(3), 0.0)
        pf.update(z)
        assert_filter_ok(pf)
        ll = UnderflowModel(scene).loglik(pf.particles, z)
        with np.errstate(invalid="ignore"):
            naive = np.exp(ll) / np.exp(ll).sum()
        assert np.all(np.isnan(naive))  # the linear-space computation gives 0 / 0
        np.testing.assert_allclose(pf.weights, softmax(ll), rtol=1e-9, atol=1e-300)
        # The information is used: the weighted mean is nearer the bump than the cloud's.
        err_w = np.linalg.norm(pf.mean() - X_STAR)
        err_u = np.linalg.norm(pf.particles.mean(axis=0) - X_STAR)
        closer += err_w < err_u
    assert closer == len(SEEDS)
    tr = BeliefTracker(scene, 300, 1, model=UnderflowModel(scene))
    for _ in range(3):
        assert_summary_ok(tr.step(np.zeros(3), z), scene, 300)


def test_weighted_particles_impossible_and_only_weightless_ones_explain(scene):
    # Half the particles in the air, half inside the table (zero weight after the first
    # update); a 10 cm rise takes the first half out of the workspace and the second into
    # the air. The posterior is 0/0: this gave NaN weights, now it is total degeneracy.
    air = scene.sensation([[0.0, 0.0, 0.2]])[0]
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        xy = rng.uniform([-0.2, -0.3], [0.2, 0.3], (50, 2))
        init = np.column_stack([xy, np.r_[np.full(25, 0.25), np.zeros(25)]])
        pf = ParticleFilter(scene, 50, rng, init=init, uniform_fraction=0.0,
                            resample_threshold=0.4)
        pf.predict(np.zeros(3), 0.0)
        pf.update(air)
        assert not pf.reinit and not pf.resampled
        assert feasible_mass(pf, scene) == pytest.approx(1.0)
        pf.predict([0.0, 0.0, 0.1], 0.0)
        pf.update(air)
        assert pf.reinit and pf.n_reinit == 1
        assert_filter_ok(pf)
        assert np.all(scene.feasible(pf.particles))


@pytest.mark.parametrize("where", ["table", "goal", "outside"])
@pytest.mark.parametrize("uniform_fraction", [0.0, 0.01])
def test_every_particle_infeasible(scene, where, uniform_fraction):
    air = scene.sensation([[0.0, 0.0, 0.2]])[0]
    box = {"table": scene.table, "goal": scene.goal}.get(where)
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        if box is not None:
            init = box.lo + rng.random((100, 3)) * (box.hi - box.lo)
        else:
            init = scene.workspace.hi + rng.uniform(0.01, 1.0, (100, 3))
        assert not np.any(scene.feasible(init))
        pf = ParticleFilter(scene, 100, rng, init=init, uniform_fraction=uniform_fraction,
                            redraw_pool=200 if seed % 2 else 0)
        pf.predict(np.zeros(3), 0.001)
        pf.update(air)
        assert_filter_ok(pf)
        assert feasible_mass(pf, scene) == pytest.approx(1.0, abs=1e-12)
        if uniform_fraction == 0.0:
            assert pf.reinit
    tr = BeliefTracker(scene, 100, 0, init=np.tile(scene.table.center, (100, 1)))
    assert_summary_ok(tr.summary(), scene, 100, stepped=False)
    for _ in range(3):
        assert_summary_ok(tr.step(np.zeros(3), air), scene, 100)


@pytest.mark.parametrize("noise", [0.0, None])
def test_no_motion_for_many_steps(scene, noise):
    # The hand rests on the table top: identical displacements of zero, with no motion
    # noise at all (the particles collapse onto copies) or the motion model's floor.
    rest = np.array([0.05, -0.1, 0.03])
    surface = scene.sensation(rest[None])[0]
    assert surface[SURFACE] > 0.99
    for seed in range(4):
        tr = BeliefTracker(scene, 100, seed, init=np.tile(rest, (100, 1)) if seed % 2 else None)
        for _ in range(40):
            s = tr.step(np.zeros(3), surface, noise_std=noise)
            assert_filter_ok(tr.filter)
            assert_summary_ok(s, scene, 100)
        # The belief explains what is felt: its particles are where a surface is felt.
        felt = tr.weights @ scene.sensation(tr.particles)
        assert felt[SURFACE] > 0.5


@pytest.mark.parametrize("jump", [(1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0)])
def test_one_metre_jump_in_one_step(scene, jump):
    air = scene.sensation([[0.0, 0.0, 0.2]])[0]
    for seed in SEEDS:
        tr = BeliefTracker(scene, 200, seed, init=scene.start_region("above"))
        for _ in range(3):
            tr.step(np.array([0.0, 0.0, -0.002]), air)
        s = tr.step(np.array(jump), air)  # every particle leaves the workspace
        assert_filter_ok(tr.filter)
        assert_summary_ok(s, scene, 200)
        assert feasible_mass(tr.filter, scene) == pytest.approx(1.0, abs=1e-12)
        # What remains explains the observation (the air), wherever it is.
        assert (tr.weights @ scene.sensation(tr.particles))[AIR] > 0.9
        for _ in range(3):
            assert_summary_ok(tr.step(np.zeros(3), air), scene, 200)


@pytest.mark.parametrize("uniform_fraction", [0.0, 0.01, 0.5, 0.9])
def test_two_particles(scene, uniform_fraction):
    # 0.9 of N = 2 re-drew both particles and divided by zero.
    d, z = walk(scene, 20)
    resamplers = ("systematic", "stratified", "multinomial", "residual")
    for seed in SEEDS:
        pf = ParticleFilter(scene, 2, seed, uniform_fraction=uniform_fraction,
                            resampler=resamplers[seed % 4])
        assert pf.n_uniform <= 1
        for di, zi in zip(d, z, strict=True):
            pf.predict(di, 0.002)
            pf.update(zi)
            assert_filter_ok(pf)
    for seed in range(4):
        tr = BeliefTracker(scene, 2, seed, uniform_fraction=uniform_fraction)
        for di, zi in zip(d, z, strict=True):
            assert_summary_ok(tr.step(di, zi), scene, 2)


# ---- 2. the belief GMM ---------------------------------------------------------------
KERNELS = ("flat", "gaussian")
FLOOR = 0.002


@pytest.mark.parametrize("kernel", KERNELS)
def test_one_cluster_is_one_component_with_the_weighted_moments(kernel):
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        x = rng.uniform([-0.2, -0.3, 0.05], [0.2, 0.3, 0.2]) + rng.normal(
            size=(1000, 3)) * [0.01, 0.02, 0.005]
        w = rng.random(1000)
        g = fit_belief_mixture(x, w, kernel=kernel)
        lo, hi = assert_gmm_ok(g.weights, g.means, g.covariances)
        wn = w / w.sum()
        m = wn @ x
        c = ((x - m) * wn[:, None]).T @ (x - m) + FLOOR ** 2 * np.eye(3)
        assert len(g.weights) == 1 and g.n_modes == 1
        np.testing.assert_allclose(g.means[0], m, atol=1e-4)
        np.testing.assert_allclose(g.covariances[0], c, rtol=0, atol=1e-2 * np.abs(c).max())
        assert hi == pytest.approx(gaussian_entropy(g.covariances[0]), rel=1e-12)
        # One component: H_upper is its entropy, H_lower = -log N(mu; mu, 2 Sigma).
        assert lo == pytest.approx(hi - 1.5 * np.log(np.e / 2), rel=1e-12)


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("n", [1, 2, 50, 1000])
def test_identical_particles(kernel, n):
    h = gaussian_entropy(FLOOR ** 2 * np.eye(3))  # 1.5 log(2 pi e) + 3 log(floor)
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        p = rng.uniform([-0.4, -0.5, -0.05], [0.4, 0.5, 0.3])
        w = rng.random(n) + 1e-3
        g = fit_belief_mixture(np.tile(p, (n, 1)), w, kernel=kernel)
        lo, hi = assert_gmm_ok(g.weights, g.means, g.covariances)
        assert len(g.weights) == 1 and g.n_modes == 1
        np.testing.assert_allclose(g.means[0], p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.covariances[0], FLOOR ** 2 * np.eye(3), rtol=0, atol=1e-15)
        assert hi == pytest.approx(h, rel=1e-9)
        assert lo == pytest.approx(h - 1.5 * np.log(np.e / 2), rel=1e-9)


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("shape", ["plane", "line"])
def test_coplanar_and_collinear_clouds(kernel, shape):
    # A belief spread over the table top has no spread in z (a line: none in y either).
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        x = rng.uniform([-0.25, -0.35, 0.0], [0.25, 0.35, 0.0], (1000, 3))
        x[:, 2] = 0.025
        if shape == "line":
            x[:, 1] = 0.35
        g = fit_belief_mixture(x, rng.random(1000), kernel=kernel)
        assert_gmm_ok(g.weights, g.means, g.covariances)
        flat_axes = [2] if shape == "plane" else [1, 2]
        for a in flat_axes:
            np.testing.assert_allclose(g.means[:, a], x[0, a], rtol=0, atol=1e-12)
            np.testing.assert_allclose(g.covariances[:, a, a], FLOOR ** 2, rtol=1e-9)
            others = [b for b in range(3) if b != a]
            np.testing.assert_allclose(g.covariances[:, a, others], 0.0, atol=1e-15)


@pytest.mark.parametrize("kernel", KERNELS)
def test_two_particles_near_and_far(kernel):
    w = np.array([0.3, 0.7])
    h = gaussian_entropy(FLOOR ** 2 * np.eye(3))
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        a = rng.uniform([-0.4, -0.5, -0.05], [0.4, 0.5, 0.3])
        # Far apart (50 cm): two components on the particles, the heavier first.
        b = a + [0.5, 0.0, 0.0]
        g = fit_belief_mixture(np.array([a, b]), w, kernel=kernel)
        lo, hi = assert_gmm_ok(g.weights, g.means, g.covariances)
        np.testing.assert_allclose(g.weights, [0.7, 0.3], rtol=1e-12)
        np.testing.assert_allclose(g.means, [b, a], atol=1e-12)
        np.testing.assert_allclose(g.covariances, np.broadcast_to(FLOOR ** 2 * np.eye(3),
                                                                  (2, 3, 3)), atol=1e-15)
        assert hi == pytest.approx(float(np.sum(w * (h - np.log(w)))), rel=1e-9)
        # Near (5 mm): one component with their weighted mean and covariance.
        b = a + rng.normal(size=3) * 0.003
        g = fit_belief_mixture(np.array([a, b]), w, kernel=kernel)
        assert_gmm_ok(g.weights, g.means, g.covariances)
        m = 0.3 * a + 0.7 * b
        c = 0.3 * np.outer(a - m, a - m) + 0.7 * np.outer(b - m, b - m) + FLOOR ** 2 * np.eye(3)
        assert len(g.weights) == 1
        np.testing.assert_allclose(g.means[0], m, atol=1e-12)
        np.testing.assert_allclose(g.covariances[0], c, atol=1e-15)


def test_invalid_belief_gmm_settings_are_refused(scene, tmp_path):
    x = np.tile([0.0, 0.0, 0.1], (10, 1))
    with pytest.raises(ValueError, match="covariance_floor must be positive"):
        fit_belief_mixture(x, np.ones(10), covariance_floor=0.0)
    with pytest.raises(ValueError, match="bandwidth must be positive"):
        fit_belief_mixture(x, np.ones(10), bandwidth=-0.03)
    with pytest.raises(ValueError, match="weights must be finite"):
        fit_belief_mixture(x, np.zeros(10))
    with pytest.raises(ValueError, match="weights must be finite"):
        fit_belief_mixture(x, np.r_[np.nan, np.ones(9)])
    with pytest.raises(ValueError, match="particles must be finite"):
        fit_belief_mixture(np.r_[x[:9], [[np.inf, 0, 0]]], np.ones(10))
    with pytest.raises(ValueError, match="covariance_floor"):
        BeliefTracker(scene, 10, 0, covariance_floor=0.0)
    from blindsearch.belief.reconstruct import reconstruct_dataset
    from blindsearch.belief.scripted import scripted_dataset

    ds = scripted_dataset(tmp_path / "ds", 1, seed=1, fps=25.0, speed=(0.2, 0.2))
    for bad in (0.0, -1.0, float("nan"), "wide"):
        with pytest.raises(BadInput, match="covariance_floor must be a positive number"):
            reconstruct_dataset(ds, tmp_path / "t.parquet", n_particles=20,
                                covariance_floor=bad)
    assert not (tmp_path / "t.parquet").exists()


# ---- 3. the policy fit ---------------------------------------------------------------
@pytest.fixture(scope="module")
def triples():
    return synthetic_triples(300, np.random.default_rng(0))


def assert_model_ok(model, df) -> None:
    cov = model.gmm.covariances
    np.linalg.cholesky(cov)  # regularised: every covariance positive definite
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    X, _, _ = training_matrix(df, model.u_feature, model.u_bounds)
    assert np.isfinite(model.gmm.score(X))
    assert np.all(np.isfinite(model.gmm.logpdf(X)))


def test_duplicated_triples(triples):
    one = triples.iloc[np.zeros(200, dtype=int)].reset_index(drop=True)
    with pytest.warns(UserWarning, match=r"segment 'all' has 1 distinct triples, fewer than "
                                         r"K = 3: number of components reduced"):
        model, report = fit_policy(one, segmentation="none", k_values=[1, 2, 3], workers=1)
    assert model.n_components == 1 and report.segments[0].k_values == [1]
    assert_model_ok(model, one)
    ten = triples.iloc[np.repeat(np.arange(10), 20)].reset_index(drop=True)
    with pytest.warns(UserWarning, match="10 distinct triples, fewer than K = 12"):
        model, report = fit_policy(ten, segmentation="none", k_values=[1, 2, 3, 12],
                                   workers=1)
    assert report.segments[0].k_values == [1, 2, 3] and model.n_components <= 3
    assert_model_ok(model, ten)


def test_constant_columns(triples):
    df = triples.assign(bz=0.025, dz=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # nothing to reduce here
        model, report = fit_policy(df, k_values=[1, 2, 3], workers=1, min_segment_size=20)
    assert_model_ok(model, df)
    # The constant columns keep the regularised variance (reg_covar, unit scale there).
    for a in (2, 5):
        np.testing.assert_allclose(model.gmm.covariances[:, a, a], 1e-6, rtol=1e-6)
        np.testing.assert_allclose(model.gmm.means[:, a], df.iloc[0, df.columns.get_loc(
            ("dx", "dy", "dz", "bx", "by", "bz")[a])], atol=1e-12)


def test_more_components_than_triples(triples):
    few = triples.iloc[:40].reset_index(drop=True)
    with pytest.warns(UserWarning, match="40 distinct triples, fewer than K = 60: number of "
                                         "components reduced, K in 40..40"):
        model, report = fit_policy(few, segmentation="none", k_values=[60], workers=1,
                                   min_segment_size=10, n_restarts_chosen=1)
    assert report.segments[0].k_values == [40] and model.n_components == 40
    assert_model_ok(model, few)
    with pytest.warns(UserWarning, match="K in 2..2"):
        model, report = fit_policy(few, segmentation="none", k_values=[2, 60], workers=1,
                                   min_segment_size=10)
    assert report.segments[0].k_values == [2] and model.n_components == 2
    assert_model_ok(model, few)
    # Per segment: each gets at most its own number of triples.
    with pytest.warns(UserWarning, match="number of components reduced"):
        model, report = fit_policy(triples, k_values=[1, 80], workers=1, min_segment_size=10,
                                   n_restarts_chosen=1)
    for s in report.segments:
        assert s.k_values == [1] and s.chosen_k == 1
    assert_model_ok(model, triples)


# ---- 4. GMR far from every component -------------------------------------------------
@pytest.fixture(scope="module")
def policy_models(triples):
    models = {"fitted": fit_policy(synthetic_triples(600, np.random.default_rng(1)),
                                   k_values=[1, 2, 3], workers=1)[0]}
    if (MODELS / "model_full" / "sigma.txt").is_file():
        models["model_full"] = import_chambrier(MODELS / "model_full")
    return models


FAR = [np.array(q, dtype=float) for q in ((1e3, 1e3, 1e3), (-1e3, 0, 0), (0, 0, -1e3),
                                          (0, 1e3, 0.03))]


def reference_gmr(gmm, x: np.ndarray) -> np.ndarray:
    """Plain GMR's conditional mean at input x, from scipy densities and solves."""
    i, o = list(INPUT_DIMS), list(DIRECTION_DIMS)
    logw, means = [], []
    for w, mu, s in zip(gmm.weights, gmm.means, gmm.covariances, strict=True):
        logw.append(np.log(w) + multivariate_normal(mu[i], s[np.ix_(i, i)]).logpdf(x))
        means.append(mu[o] + s[np.ix_(o, i)] @ np.linalg.solve(s[np.ix_(i, i)], x - mu[i]))
    p = np.exp(np.array(logw) - logsumexp(logw))
    return p @ np.array(means)


@pytest.mark.parametrize("name", ["fitted", "model_full"])
@pytest.mark.parametrize("clip_u", [True, False])
def test_gmr_far_from_every_component_gives_a_unit_direction(policy_models, name, clip_u):
    if name not in policy_models:
        pytest.skip(f"{MODELS / name} is not available")
    model = policy_models[name]
    for q in FAR:
        for raw_u in (1e6, -1e6):
            plain = PlainGMR(model, clip_u=clip_u)
            d = plain.direction(q, raw_u)
            assert np.all(np.isfinite(d)) and np.linalg.norm(d) == pytest.approx(1.0, abs=1e-12)
            ref = reference_gmr(model.gmm, model.inputs(q, raw_u, clip=clip_u).reshape(-1))
            np.testing.assert_allclose(d, ref / np.linalg.norm(ref), atol=1e-6)
            assert np.all(np.isfinite(plain.last_weights))
            assert plain.last_weights.sum() == pytest.approx(1.0)
            for seed in range(5):
                rng = np.random.default_rng(seed)
                dc = DirectionConsistentGMR(model, rng, clip_u=clip_u)
                for heading in (None, rng.normal(size=3), np.zeros(3)):
                    d = dc.direction(q, raw_u, heading)
                    assert np.all(np.isfinite(d))
                    assert np.linalg.norm(d) == pytest.approx(1.0, abs=1e-12)
                    assert np.all(np.isfinite(dc.last_weights))
                    assert dc.last_weights.sum() == pytest.approx(1.0)
                d = SampledGMR(model, rng, clip_u=clip_u).direction(q, raw_u)
                assert np.linalg.norm(d) == pytest.approx(1.0, abs=1e-12)


# ---- 5. the authors' non positive definite components --------------------------------
def _spd(rng: np.random.Generator, eig: np.ndarray) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(7, 7)))
    s = (q * eig) @ q.T
    return 0.5 * (s + s.T)  # exactly symmetric, as the published files are


def write_ascii_model(d: Path, covs: list[np.ndarray], rng: np.random.Generator) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    k = len(covs)
    np.savetxt(d / "pi.txt", rng.uniform(0.5, 1.5, k), fmt="%.17g")
    mu = np.vstack([rng.normal(scale=0.03, size=(3, k)), rng.uniform(-0.2, 0.2, (3, k)),
                    rng.uniform(0, 1, (1, k))])
    np.savetxt(d / "mu.txt", mu, fmt="%.17g")
    np.savetxt(d / "sigma.txt", np.hstack(covs), fmt="%.17g")
    return d


@pytest.mark.parametrize("bad_eig", [-0.01, -1e-7, 0.0, 1e-9])
def test_non_positive_definite_component_is_repaired_to_the_nearest_with_a_warning(
        tmp_path, bad_eig):
    floor = 2e-5
    for seed in range(4):
        rng = np.random.default_rng(seed)
        good = [_spd(rng, rng.uniform(floor, 0.01, 7)) for _ in range(2)]
        eig = np.r_[bad_eig, rng.uniform(floor, 0.01, 6)]
        bad = _spd(rng, eig)
        d = write_ascii_model(tmp_path / f"m{seed}_{bad_eig}", [good[0], bad, good[1]], rng)
        with pytest.warns(ModelRepairWarning, match=r"component 1 \(0-based\) is not positive "
                                                    r"definite"):
            m = import_chambrier(d)
        raw = np.loadtxt(d / "sigma.txt")[:, 7:14]
        fixed = m.gmm.covariances[1]
        ev_raw = np.linalg.eigvalsh(0.5 * (raw + raw.T))
        ev = np.linalg.eigvalsh(fixed)
        assert ev[0] == pytest.approx(floor, rel=1e-6)
        np.linalg.cholesky(fixed)
        # The nearest matrix (Frobenius) with eigenvalues >= floor: only the eigenvalues
        # below the floor move, up to it, so the distance is the clipping's, closed form.
        dist = np.sqrt(np.sum(np.clip(floor - ev_raw, 0.0, None) ** 2))
        assert np.linalg.norm(fixed - raw) == pytest.approx(dist, rel=1e-6, abs=1e-15)
        assert np.all(np.linalg.eigvalsh(fixed - raw) > -1e-12)  # only raised
        np.testing.assert_array_equal(m.gmm.covariances[0], np.loadtxt(d / "sigma.txt")[:, :7])
        np.testing.assert_array_equal(m.gmm.covariances[2], np.loadtxt(d / "sigma.txt")[:, 14:])
        (rep,) = m.provenance["repairs"]
        assert rep["component"] == 1 and rep["eigenvalues_clipped"] == 1
        assert rep["min_eigenvalue"] == pytest.approx(bad_eig, abs=1e-12)
        # The repaired model conditions and steers.
        for q in (np.array([0.0, 0.0, 0.05]), FAR[0]):
            for pol in (PlainGMR(m), DirectionConsistentGMR(m, rng)):
                v = pol.direction(q, -5.0)
                assert np.linalg.norm(v) == pytest.approx(1.0, abs=1e-12)


def test_positive_definite_components_are_imported_untouched(tmp_path):
    rng = np.random.default_rng(0)
    covs = [_spd(rng, np.r_[2e-5, rng.uniform(2e-5, 0.01, 6)]) for _ in range(3)]
    d = write_ascii_model(tmp_path / "m", covs, rng)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ModelRepairWarning)
        m = import_chambrier(d)
    assert m.provenance["repairs"] == []
    for k in range(3):
        np.testing.assert_array_equal(m.gmm.covariances[k],
                                      np.loadtxt(d / "sigma.txt")[:, 7 * k:7 * k + 7])


def test_asymmetric_component_and_bad_floor_are_bad_input(tmp_path):
    rng = np.random.default_rng(0)
    covs = [_spd(rng, rng.uniform(2e-5, 0.01, 7)) for _ in range(2)]
    covs[1][0, 3] += 1e-3  # not rounding: one entry off, its transpose not
    d = write_ascii_model(tmp_path / "m", covs, rng)
    with pytest.raises(BadInput, match="component 1 \\(0-based\\) is not symmetric") as e:
        import_chambrier(d)
    assert e.value.path == str(d / "sigma.txt") and e.value.where == "columns 8-14"
    covs[1][0, 3] -= 1e-3
    d = write_ascii_model(tmp_path / "ok", covs, rng)
    assert import_chambrier(d).n_components == 2
    for bad in (0.0, -1e-5, float("nan")):
        with pytest.raises(BadInput, match="eig_floor must be positive"):
            import_chambrier(d, eig_floor=bad)
