"""Fitting: segmentation rules, BIC on known mixtures, the joint refit, determinism, CLI."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from blindsearch.errors import BadInput
from blindsearch.models import SEGMENTATIONS, fit_policy, load
from blindsearch.models.fit import heading_label, is_air, training_matrix
from blindsearch.models.testing import clustered_triples, synthetic_triples

TRUE_K = {"air": 2, "table+x": 3, "table-x": 1, "table+y": 2, "table-y": 4}


@pytest.fixture(scope="module")
def clustered():
    return clustered_triples(TRUE_K, 120, np.random.default_rng(0))


@pytest.fixture(scope="module")
def fitted(clustered):
    df, _ = clustered
    return fit_policy(df, k_values=range(1, 7), workers=1, seed=3)


def test_bic_picks_the_true_k_in_every_segment(fitted):
    model, report = fitted
    assert report.k_per_segment == TRUE_K
    assert report.total_k == model.n_components == sum(TRUE_K.values())
    for s in report.segments:
        assert s.k_values == list(range(1, 7)) and len(s.bic) == 6
        assert int(np.argmin(s.bic)) + 1 == s.chosen_k and not s.at_upper_bound


def test_final_em_does_not_lose_likelihood_against_its_initialisation(clustered, fitted):
    df, _ = clustered
    model, report = fitted
    X, _, _ = training_matrix(df, "H_upper", model.u_bounds)
    # Recomputed independently of the report's numbers.
    ll_init, ll_final = report.init_gmm.score(X), model.gmm.score(X)
    assert ll_init == pytest.approx(report.log_likelihood_init, rel=1e-12)
    assert ll_final == pytest.approx(report.log_likelihood_final, rel=1e-12)
    assert ll_final >= ll_init
    # Here the segments are the true clusters: the refit has (almost) nothing to gain.
    assert abs(report.final_em_delta) < 1e-6
    # The initialisation is the concatenation, weights scaled by segment size.
    sizes = {s.name: s.n for s in report.segments}
    w = report.init_gmm.weights
    start = 0
    for s in report.segments:
        assert w[start:start + s.chosen_k].sum() == pytest.approx(sizes[s.name] / len(X))
        start += s.chosen_k


def test_final_em_improves_when_segments_cut_through_the_clusters():
    # Segments by row parity see the same clusters: the concatenation duplicates
    # components at half weight, and only the joint EM can sort them out.
    df = synthetic_triples(1200, np.random.default_rng(8))

    def parity(t):
        return np.where(np.arange(len(t)) % 2 == 0, "even", "odd")

    model, report = fit_policy(df, segmentation=parity, k_values=[2, 3, 4], workers=1)
    X, _, _ = training_matrix(df, "H_upper", model.u_bounds)
    assert not report.final_em_kept_init and report.final_em_delta > 1e-3
    assert model.gmm.score(X) == pytest.approx(report.init_gmm.score(X)
                                                + report.final_em_delta, rel=1e-12)


def test_the_fitted_model_recovers_the_cluster_centres(clustered, fitted):
    df, centres = clustered
    model, _ = fitted
    lo, hi = model.u_bounds
    got = model.gmm.means[:, 3:]
    for cs in centres.values():
        for c in cs:
            want = np.r_[c[:3], (c[3] - lo) / (hi - lo)]
            assert np.min(np.abs(got - want).max(axis=1)) < 0.01


def test_u_scaling_default_is_the_training_range_and_recorded(fitted, clustered):
    df, _ = clustered
    model, report = fitted
    assert model.u_bounds == (df["H_upper"].min(), df["H_upper"].max())
    assert report.u_bounds == model.u_bounds
    p = model.provenance
    assert p["seed"] == 3 and len(p["data_sha256"]) == 64 and p["n_triples"] == len(df)
    assert p["k_per_segment"] == TRUE_K
    # The conditioning floor: the 10 % quantile of the rescaled training U, 10 % below it.
    X, _, _ = training_matrix(df)
    assert model.u_floor == report.u_floor == pytest.approx(np.quantile(X[:, 6], 0.1))
    assert np.mean(X[:, 6] < model.u_floor) == pytest.approx(0.1, abs=2.0 / len(X))


def test_u_floor_quantile_option(clustered):
    df, _ = clustered
    kw = dict(k_values=[1, 2], workers=1, seed=0, segmentation="none")
    m0, _ = fit_policy(df, u_floor_quantile=None, **kw)
    assert m0.u_floor is None
    m1, _ = fit_policy(df, u_floor_quantile=0.0, **kw)
    assert m1.u_floor == 0.0  # the training minimum: the default clip
    with pytest.raises(BadInput, match="u_floor_quantile"):
        fit_policy(df, u_floor_quantile=1.5, **kw)


def test_patience_stops_the_sweep_past_a_clear_minimum():
    df, _ = clustered_triples({"air": 2, "table+x": 1}, 150, np.random.default_rng(6))
    _, short = fit_policy(df, k_values=range(1, 21), patience=3, workers=1, n_restarts_chosen=1)
    _, full = fit_policy(df, k_values=range(1, 9), patience=0, workers=1, n_restarts_chosen=1)
    for s in short.segments:
        # Waves of 4 K values: it stops after the first wave with >= 3 K past the best.
        assert s.stopped_at is not None and s.stopped_at < 20
        assert s.k_values == list(range(1, s.stopped_at + 1))
        assert s.k_values[-1] - s.chosen_k >= 3
    assert short.k_per_segment == full.k_per_segment == {"air": 2, "table+x": 1}
    assert all(s.stopped_at is None and s.k_values == list(range(1, 9)) for s in full.segments)


def test_same_seed_same_model_whatever_the_worker_count():
    df = synthetic_triples(1500, np.random.default_rng(5))
    a, _ = fit_policy(df, k_values=[1, 2, 3], workers=1, seed=11)
    b, _ = fit_policy(df, k_values=[1, 2, 3], workers=2, seed=11)
    np.testing.assert_array_equal(a.gmm.means, b.gmm.means)
    np.testing.assert_array_equal(a.gmm.covariances, b.gmm.covariances)
    c, _ = fit_policy(df, k_values=[1, 2, 3], workers=1, seed=12)
    assert not np.array_equal(a.gmm.means, c.gmm.means)


def test_segmentation_rules():
    df = pd.DataFrame({"dx": [0.9, -0.8, 0.1, 0.2, 0.5, 0.0], "dy": [0.1, 0.3, 0.9, -0.7, 0.5, 0],
                       "dz": [0, 0, 0, 0, 0, -1.0], "s_air": [0, 0, 0, 0, 0.2, 0.9]})
    np.testing.assert_array_equal(heading_label(df)[:5], ["+x", "-x", "+y", "-y", "+x"])
    np.testing.assert_array_equal(is_air(df), [0, 0, 0, 0, 0, 1])
    np.testing.assert_array_equal(
        SEGMENTATIONS["air+heading"](df),
        ["table+x", "table-x", "table+y", "table-y", "table+x", "air"])
    np.testing.assert_array_equal(SEGMENTATIONS["air+table"](df), ["table"] * 5 + ["air"])
    assert set(SEGMENTATIONS["none"](df)) == {"all"}


def test_custom_rule_and_u_feature_and_dropped_rows():
    df = synthetic_triples(800, np.random.default_rng(1))
    df.loc[:49, "moving"] = False
    df.loc[50:59, "dx"] = np.nan
    df.loc[60:64, ["dx", "dy", "dz"]] = 0.0

    def by_height(t):
        return np.where(t["bz"] > 0.04, "high", "low")

    m, r = fit_policy(df, u_feature="sigma_max", segmentation=by_height, k_values=[1, 2],
                      workers=1)
    assert set(r.k_per_segment) == {"high", "low"} and r.segmentation == "by_height"
    assert r.n_dropped == 65 and r.n_triples == 735
    assert m.u_feature == "sigma_max"
    used = df["sigma_max"].to_numpy()[65:]
    assert m.u_bounds == (used.min(), used.max())
    X, keep, _ = training_matrix(df, "sigma_max")
    assert X[:, 6].min() == 0.0 and X[:, 6].max() == 1.0
    np.testing.assert_allclose(np.linalg.norm(X[:, :3], axis=1), 1.0)


def test_bad_input_names_the_column_or_option():
    df = synthetic_triples(300, np.random.default_rng(2))
    with pytest.raises(BadInput, match="t.parquet, column 'bz': missing column"):
        fit_policy(df.drop(columns="bz"), source="t.parquet")
    with pytest.raises(BadInput, match="column 's_air'"):
        fit_policy(df.drop(columns="s_air"), k_values=[1])
    with pytest.raises(BadInput, match="unknown segmentation"):
        fit_policy(df, segmentation="by-mood")
    with pytest.raises(BadInput, match="unknown u_feature"):
        fit_policy(df, u_feature="mood")
    with pytest.raises(BadInput, match="no usable training triples"):
        fit_policy(df.assign(moving=False))
    with pytest.raises(BadInput, match="too few triples"):
        fit_policy(df.iloc[:20], k_values=[1])


def test_cli_fit_writes_a_complete_model_directory(tmp_path, capsys):
    from blindsearch.cli import main

    df, _ = clustered_triples({"air": 1, "table+x": 2}, 100, np.random.default_rng(4))
    src = tmp_path / "triples.parquet"
    df.to_parquet(src)
    (tmp_path / "triples.parquet.config.json").write_text(json.dumps({"scene": "tbl"}))
    out = tmp_path / "model"
    rc = main(["fit", str(src), "--out", str(out), "--k-max", "3", "--workers", "1",
               "--seed", "5"])
    msg = capsys.readouterr().err
    assert rc == 0, msg
    assert "K per segment air=1, table+x=2" in msg
    assert {p.name for p in out.iterdir()} == {"model.json", "gmm.npz", "fit_report.json",
                                               "bic.png", "config.json"}
    assert (out / "bic.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    m = load(out)
    assert m.scene_name == "tbl" and m.provenance["seed"] == 5
    rep = json.loads((out / "fit_report.json").read_text())
    assert rep["k_per_segment"] == {"air": 1, "table+x": 2}
    assert rep["log_likelihood_final"] >= rep["log_likelihood_init"]
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["seed"] == 5 and cfg["k_values"] == [1, 2, 3]
    # Bad input: one line, exit 2, nothing written.
    df.drop(columns="by").to_parquet(tmp_path / "bad.parquet")
    rc = main(["fit", str(tmp_path / "bad.parquet"), "--out", str(tmp_path / "m2")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "column 'by'" in err
    assert not (tmp_path / "m2").exists()
    (tmp_path / "junk.parquet").write_bytes(b"not parquet")
    assert main(["fit", str(tmp_path / "junk.parquet"), "--out", str(tmp_path / "m3")]) == 2


def test_values_too_large_to_fit_are_refused_naming_row_and_column():
    t = synthetic_triples(200, np.random.default_rng(0))
    t.loc[17, "by"] = 1e308  # finite, but its square overflows the EM
    with pytest.raises(BadInput, match=r"row 17, column 'by': 1e\+308 is beyond"):
        training_matrix(t)
    t.loc[17, "by"] = np.nan  # a missing value is a dropped row, as before
    X, keep, _ = training_matrix(t)
    assert not keep[17] and np.isfinite(X).all()
