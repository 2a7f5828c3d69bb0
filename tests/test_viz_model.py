"""Model view: conditional modes against a closed form, recording read back and verified."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import multivariate_normal

from blindsearch.models.mixture import GaussianMixture
from blindsearch.models.model import PolicyModel
from blindsearch.scene import Scene
from blindsearch.viz.blueprints import model_blueprint
from blindsearch.viz.model_view import (
    INPUT_DIMS,
    belief_grid,
    conditional_modes,
    model_data,
    record_model,
)
from blindsearch.viz.recording import read_summary
from blindsearch.viz.shapes import covariance_ellipsoids

try:
    from viz_helpers import assert_blueprint_shows, assert_verified, rerun_cli  # noqa: F401
except ImportError:  # tests/ as a package
    from tests.viz_helpers import (  # noqa: F401
        assert_blueprint_shows,
        assert_verified,
        rerun_cli,
    )


def _random_spd(rng: np.random.Generator, d: int, scale: float) -> np.ndarray:
    a = rng.standard_normal((d, d)) * scale
    return a @ a.T + np.eye(d) * scale**2


def _model(rng: np.random.Generator, k: int = 4) -> PolicyModel:
    means = np.column_stack([
        rng.standard_normal((k, 3)),  # direction
        rng.uniform(-0.2, 0.2, (k, 1)), rng.uniform(-0.3, 0.3, (k, 1)),
        rng.uniform(0.02, 0.1, (k, 1)), rng.uniform(0, 1, (k, 1))])
    cov = np.stack([_random_spd(rng, 7, 0.1) for _ in range(k)])
    w = rng.dirichlet(np.ones(k))
    return PolicyModel(GaussianMixture(w, means, cov), u_feature="H_upper",
                       u_bounds=(-12.0, 2.0), scene_name="chambrier2013")


def test_conditional_modes_match_closed_form():
    rng = np.random.default_rng(1)
    model = _model(rng)
    g = model.gmm
    queries = np.array([[0.0, 0.1, 0.03], [-0.1, -0.2, 0.1]])
    levels = np.array([0.2, 0.9])
    W, M = conditional_modes(g, queries, levels)
    inp, out = list(INPUT_DIMS), [0, 1, 2]
    for i, u in enumerate(levels):
        for q, x in enumerate(queries):
            xin = np.append(x, u)
            lik = np.array([g.weights[k] * multivariate_normal(
                g.means[k, inp], g.covariances[k][np.ix_(inp, inp)]).pdf(xin)
                for k in range(g.n_components)])
            np.testing.assert_allclose(W[i, q], lik / lik.sum(), rtol=1e-8, atol=1e-12)
            for k in range(g.n_components):
                c = g.covariances[k]
                m = g.means[k, out] + c[np.ix_(out, inp)] @ np.linalg.solve(
                    c[np.ix_(inp, inp)], xin - g.means[k, inp])
                np.testing.assert_allclose(M[i, q, k], m / np.linalg.norm(m), atol=1e-9)


def test_ellipsoids_reconstruct_covariances():
    rng = np.random.default_rng(2)
    cov = np.stack([_random_spd(rng, 3, 0.05) for _ in range(20)])
    half, quat = covariance_ellipsoids(cov, n_std=2.0)
    R = Rotation.from_quat(quat).as_matrix()
    back = R @ (np.eye(3) * (half / 2.0)[:, None, :] ** 2) @ np.swapaxes(R, 1, 2)
    np.testing.assert_allclose(back, cov, atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)


def test_model_recording(tmp_path, rerun_cli):
    try:
        from blindsearch.models import save
    except ImportError:
        from blindsearch.models.files import save
    rng = np.random.default_rng(3)
    model = _model(rng, k=5)
    path = save(model, tmp_path / "model")
    out = tmp_path / "model.rrd"
    levels = (0.0, 0.5, 1.0)
    record_model(path, out, u_levels=levels, grid=(3, 4))
    s = read_summary(out)
    assert s.static_rows["/world/model/components"] == 1
    assert s.instances[("/world/model/components", "Ellipsoids3D:centers")] == 5
    assert s.instances[("/world/model/directions", "Arrows3D:vectors")] == 5
    assert s.instances[("/plots/model/weights", "BarChart:values")] == 1
    assert s.rows["/world/model/modes"] == len(levels)
    assert s.timelines["/world/model/modes"] == {"u_level"}
    # Modes drawn = conditional weights >= 0.05 over the grid, computed independently.
    data = model_data(model, Scene.default(), levels, (3, 4))
    assert data.queries.shape == (24, 3)
    n_expected = int((data.mode_weights >= 0.05).sum())
    assert s.instances[("/world/model/modes", "Arrows3D:vectors")] == n_expected
    assert s.rows["/plots/modes/mean_modes_per_belief"] == len(levels)
    np.testing.assert_allclose(data.weights, model.gmm.weights)
    np.testing.assert_allclose(data.means, model.gmm.means[:, 3:6])
    assert_blueprint_shows(model_blueprint(), s)
    assert_verified(rerun_cli, out)


def test_belief_grid_on_table():
    scene = Scene.default()
    g = belief_grid(scene, 4, 5)
    assert g.shape == (40, 3)
    low = g[:20]
    assert np.all(np.abs(low[:, 0]) < 0.25) and np.all(np.abs(low[:, 1]) < 0.35)
    assert scene.feasible(g).all()
    # The default 7 x 9 grid has one point inside the goal block, which is left out.
    full = belief_grid(scene)
    assert full.shape == (2 * 63 - 1, 3) and scene.feasible(full).all()
    # Just above the surface: in contact (the surface is what a belief on the table feels).
    assert np.all(scene.sensation(low)[:, 3] < 0.5)


def test_missing_model_is_bad_input(tmp_path):
    from blindsearch.errors import BadInput

    with pytest.raises(BadInput):
        record_model(tmp_path / "nope", tmp_path / "x.rrd")
    assert not (tmp_path / "x.rrd").exists()
