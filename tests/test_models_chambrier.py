"""The authors' published models (read from ../shared when present) and the ASCII importer."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from blindsearch.errors import BadInput
from blindsearch.models import (
    DEFAULT_U_BOUNDS,
    DirectionConsistentGMR,
    ModelRepairWarning,
    PlainGMR,
    import_chambrier,
    load,
)

REPO = Path(__file__).resolve().parents[1]
MODELS = REPO.parent / "shared" / "reference-models" / "chambrier2013"


def need(name: str) -> Path:
    d = MODELS / name
    if not (d / "sigma.txt").is_file():
        pytest.skip(f"{d} is not available")
    return d


def test_model_full_imports_cleanly():
    d = need("model_full")
    with warnings.catch_warnings():
        warnings.simplefilter("error", ModelRepairWarning)
        m = import_chambrier(d)
    assert m.n_components == 101
    assert m.provenance["repairs"] == []
    assert m.u_bounds == DEFAULT_U_BOUNDS["H_upper"]
    # Independent read of the published files: the same numbers, in our layout.
    pi = np.loadtxt(d / "pi.txt")
    mu = np.loadtxt(d / "mu.txt")
    sigma = np.loadtxt(d / "sigma.txt")
    np.testing.assert_allclose(m.gmm.weights, pi / pi.sum())
    np.testing.assert_array_equal(m.gmm.means, mu.T)
    for k in (0, 50, 100):
        np.testing.assert_array_equal(m.gmm.covariances[k], sigma[:, 7 * k:7 * k + 7])


def test_model_air_component_2_is_repaired_and_reported():
    d = need("model_air")
    with pytest.warns(ModelRepairWarning, match=r"component 2 \(0-based\) is not positive "
                                                 r"definite \(smallest eigenvalue -0\.009"):
        m = import_chambrier(d)
    assert [r["component"] for r in m.provenance["repairs"]] == [2]
    rep = m.provenance["repairs"][0]
    assert rep["min_eigenvalue"] == pytest.approx(-0.0096, abs=1e-4)
    # Measured (the README's "zero variance on U" is the authors' 2e-5 floor): three
    # negative eigenvalues, from a position block of exactly diag(0.01) whose
    # cross-covariances with the direction do not fit it.
    assert rep["variances"][6] == pytest.approx(2e-5)
    assert rep["eigenvalues_clipped"] == 3
    assert rep["variances"][3:6] == pytest.approx([0.01, 0.01, 0.01])
    ev = np.linalg.eigvalsh(m.gmm.covariances[2])
    assert ev[0] == pytest.approx(2e-5, rel=1e-6)
    # Eigenvalue clipping only raises eigenvalues: every direction's variance grows.
    raw = np.loadtxt(d / "sigma.txt")[:, 14:21]
    assert np.all(np.linalg.eigvalsh(m.gmm.covariances[2] - raw) > -1e-12)
    # The other 14 components are untouched.
    for k in (0, 1, 3, 14):
        np.testing.assert_array_equal(m.gmm.covariances[k],
                                      np.loadtxt(d / "sigma.txt")[:, 7 * k:7 * k + 7])


def belief_grid() -> tuple[np.ndarray, np.ndarray]:
    # The table top (z = 0.025) and the air above it (to 0.2 m), beyond its edges by 5 cm,
    # over the whole U range and a little outside it.
    xs = np.linspace(-0.30, 0.30, 9)
    ys = np.linspace(-0.40, 0.40, 9)
    zs = np.array([0.025, 0.05, 0.1, 0.2])
    lo, hi = DEFAULT_U_BOUNDS["H_upper"]
    us = np.linspace(lo - 1.0, hi + 1.0, 6)
    g = np.stack(np.meshgrid(xs, ys, zs, us, indexing="ij"), axis=-1).reshape(-1, 4)
    return g[:, :3], g[:, 3]


def test_policies_give_finite_unit_directions_over_the_table_and_the_air():
    m = import_chambrier(need("model_full"))
    xs, us = belief_grid()
    plain = PlainGMR(m)
    e = plain.expectation(xs, us)
    assert np.all(np.isfinite(e))
    rng = np.random.default_rng(0)
    for i, (x, u) in enumerate(zip(xs, us, strict=True)):
        pol = DirectionConsistentGMR(m, rng=np.random.default_rng(i))
        heading = rng.normal(size=3) if i % 2 else None
        for _ in range(2):
            d = pol.direction(x, u, heading)
            assert np.all(np.isfinite(d)) and abs(np.linalg.norm(d) - 1) < 1e-9, (x, u, d)
            heading = d
        d = plain.direction(x, u)
        assert np.all(np.isfinite(d)) and abs(np.linalg.norm(d) - 1) < 1e-9


def test_u_bounds_and_feature_are_parameters():
    d = need("model_full")
    m = import_chambrier(d, u_bounds=(-12.0, -3.0))
    assert m.u_bounds == (-12.0, -3.0) and m.scale_u(-7.5) == pytest.approx(0.5)
    assert m.provenance["u_scaling"]["bounds"] == [-12.0, -3.0]
    s = import_chambrier(d, u_feature="sigma_max")
    assert s.u_bounds == DEFAULT_U_BOUNDS["sigma_max"]
    with pytest.raises(BadInput, match="u-bounds"):
        import_chambrier(d, u_bounds=(1.0, 1.0))


def write_model(d: Path, pi, mu, sigma):
    d.mkdir(parents=True, exist_ok=True)
    np.savetxt(d / "pi.txt", np.atleast_1d(pi))
    np.savetxt(d / "mu.txt", mu)
    np.savetxt(d / "sigma.txt", sigma)


def test_importer_on_a_synthetic_folder_and_bad_input(tmp_path):
    rng = np.random.default_rng(0)
    k = 3
    a = rng.normal(size=(k, 7, 7)) * 0.1
    cov = a @ a.transpose(0, 2, 1) + 1e-3 * np.eye(7)
    mu = rng.normal(size=(7, k))
    sigma = cov.transpose(1, 2, 0).reshape(7, 7 * k, order="F")
    np.testing.assert_array_equal(sigma[:, 7:14], cov[1])  # the README's layout
    write_model(tmp_path / "ok", [0.2, 0.3, 0.5], mu, sigma)
    m = import_chambrier(tmp_path / "ok")
    np.testing.assert_allclose(m.gmm.covariances, cov)
    np.testing.assert_allclose(m.gmm.means, mu.T)

    write_model(tmp_path / "shape", [0.2, 0.3, 0.5], mu[:, :2], sigma)
    with pytest.raises(BadInput, match=r"mu\.txt: expected 7 x 3"):
        import_chambrier(tmp_path / "shape")
    write_model(tmp_path / "neg", [0.2, -0.3, 0.5], mu, sigma)
    with pytest.raises(BadInput, match=r"pi\.txt, entry 2: priors must be non-negative"):
        import_chambrier(tmp_path / "neg")
    write_model(tmp_path / "text", [0.2, 0.3, 0.5], mu, sigma)
    (tmp_path / "text" / "mu.txt").write_text("1 2 x\n")
    with pytest.raises(BadInput, match=r"mu\.txt: not a numeric ASCII matrix"):
        import_chambrier(tmp_path / "text")
    write_model(tmp_path / "nan", [0.2, 0.3, 0.5], mu, sigma)
    (tmp_path / "nan" / "pi.txt").write_text("0.2\nnan\n0.5\n")
    with pytest.raises(BadInput, match=r"pi\.txt, entry 2: non-finite"):
        import_chambrier(tmp_path / "nan")
    (tmp_path / "missing").mkdir()
    with pytest.raises(BadInput, match=r"pi\.txt: missing file"):
        import_chambrier(tmp_path / "missing")
    with pytest.raises(BadInput, match="not a directory"):
        import_chambrier(tmp_path / "nowhere")


def test_cli_import_model_reports_the_repair(tmp_path, capsys):
    from blindsearch.cli import main

    d = need("model_air")
    rc = main(["import-model", str(d), "--out", str(tmp_path / "air"), "--u-bounds=-13,-1"])
    err = capsys.readouterr().err
    assert rc == 0
    assert "warning:" in err and "component 2" in err
    m = load(tmp_path / "air")
    assert m.n_components == 15 and m.u_bounds == (-13.0, -1.0)
    assert (tmp_path / "air" / "config.json").is_file()
    assert (tmp_path / "air" / "import_report.json").is_file()
    rc = main(["import-model", str(tmp_path / "nowhere"), "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "not a directory" in err
    assert not (tmp_path / "x").exists()
