"""Model files: round trip, no pickle, and every defect reported with file and field."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from blindsearch.errors import BadInput
from blindsearch.models import (
    DirectionConsistentGMR,
    GaussianMixture,
    PolicyModel,
    load,
    save,
)


def a_model(k: int = 4, seed: int = 0) -> PolicyModel:
    rng = np.random.default_rng(seed)
    w = rng.dirichlet(np.ones(k))
    mu = rng.normal(size=(k, 7))
    a = rng.normal(size=(k, 7, 7)) * 0.3
    cov = a @ a.transpose(0, 2, 1) + 0.01 * np.eye(7)
    return PolicyModel(GaussianMixture(w, mu, cov), u_feature="sigma_max",
                       u_bounds=(0.002, 0.25), scene_name="chambrier2013",
                       provenance={"seed": 7, "data_sha256": "ab" * 32}, u_floor=0.21)


@pytest.mark.parametrize("form", ["dir", "npz"])
def test_round_trip(tmp_path, form):
    m = a_model()
    target = tmp_path / "m" if form == "dir" else tmp_path / "policy.npz"
    header = save(m, target)
    assert header.suffix == ".json"
    for where in ([target, header] + ([header.with_suffix(".npz")] if form == "npz" else [])):
        r = load(where)
        np.testing.assert_array_equal(r.gmm.weights, m.gmm.weights)
        np.testing.assert_array_equal(r.gmm.means, m.gmm.means)
        np.testing.assert_array_equal(r.gmm.covariances, m.gmm.covariances)
        assert (r.u_feature, r.u_bounds, r.scene_name, r.dims, r.u_floor) == (
            m.u_feature, m.u_bounds, m.scene_name, m.dims, m.u_floor)
        assert r.provenance == m.provenance
    # The same policy with the same seed gives the same directions from the reloaded model.
    p1 = DirectionConsistentGMR(m, rng=np.random.default_rng(1))
    p2 = DirectionConsistentGMR(load(target), rng=np.random.default_rng(1))
    for x in np.random.default_rng(2).normal(scale=0.2, size=(20, 3)):
        np.testing.assert_array_equal(p1.direction(x, 0.05), p2.direction(x, 0.05))


def test_header_contents_and_no_pickle(tmp_path):
    save(a_model(), tmp_path / "m")
    h = json.loads((tmp_path / "m" / "model.json").read_text())
    assert h["format"] == "blindsearch-policy-model" and h["format_version"] == 1
    assert h["dims"] == ["dx", "dy", "dz", "bx", "by", "bz", "U"]
    assert h["u_bounds"] == [0.002, 0.25] and h["u_feature"] == "sigma_max"
    assert h["n_components"] == 4 and len(h["arrays"]["sha256"]) == 64
    assert {"blindsearch", "numpy", "scikit-learn"} <= set(h["software"])
    with np.load(tmp_path / "m" / "gmm.npz", allow_pickle=False) as z:
        assert sorted(z.files) == ["covariances", "means", "weights"]
        assert all(z[k].dtype == np.float64 for k in z.files)


def rewrite_arrays(path, **arrays):
    """Replace arrays in a saved model and fix up the header's hash (a 'valid' file)."""
    import hashlib

    npz = path / "gmm.npz"
    with np.load(npz, allow_pickle=False) as z:
        cur = {k: z[k] for k in z.files}
    cur.update(arrays)
    cur = {k: v for k, v in cur.items() if v is not None}
    buf = io.BytesIO()
    np.savez(buf, **cur)
    npz.write_bytes(buf.getvalue())
    h = json.loads((path / "model.json").read_text())
    h["arrays"]["sha256"] = hashlib.sha256(buf.getvalue()).hexdigest()
    (path / "model.json").write_text(json.dumps(h))


def corrupted(tmp_path, **arrays):
    save(a_model(), tmp_path / "m")
    rewrite_arrays(tmp_path / "m", **arrays)
    return tmp_path / "m"


def test_not_positive_definite_names_the_component(tmp_path):
    m = a_model()
    cov = m.gmm.covariances.copy()
    cov[2] = np.diag([1.0, 1, 1, 1, 1, 1, -1e-3])
    with pytest.raises(BadInput, match=r"gmm\.npz, field 'covariances': covariance of "
                                       r"component 2 is not positive definite"):
        load(corrupted(tmp_path, covariances=cov))


def test_asymmetric_covariance(tmp_path):
    cov = a_model().gmm.covariances.copy()
    cov[1, 0, 3] += 0.1
    with pytest.raises(BadInput, match="field 'covariances': component 1 is not symmetric"):
        load(corrupted(tmp_path, covariances=cov))


@pytest.mark.parametrize(("arrays", "message"), [
    ({"means": np.full((4, 7), np.nan)}, "field 'means': non-finite value at index"),
    ({"means": np.zeros((4, 6))}, r"field 'means': must have shape \(4, 7\)"),
    ({"weights": np.full(4, 0.3)}, "field 'weights': weights sum to 1.2"),
    ({"weights": np.array([1.5, -0.5, 0, 0])}, "field 'weights': negative weight"),
    ({"covariances": np.zeros((4, 7, 6))}, "field 'covariances': must have shape"),
    ({"weights": None}, "field 'weights': missing array"),
    ({"weights": np.array(["a", "b", "c", "d"])}, "field 'weights': must be numeric"),
])
def test_bad_arrays(tmp_path, arrays, message):
    with pytest.raises(BadInput, match=message):
        load(corrupted(tmp_path, **arrays))


def test_object_arrays_are_refused_without_unpickling(tmp_path):
    save(a_model(), tmp_path / "m")
    obj = np.empty(4, dtype=object)
    obj[:] = [{"evil": 1}] * 4
    buf = io.BytesIO()
    with np.load(tmp_path / "m" / "gmm.npz") as z:
        np.savez(buf, weights=obj, means=z["means"], covariances=z["covariances"])
    (tmp_path / "m" / "gmm.npz").write_bytes(buf.getvalue())
    h = json.loads((tmp_path / "m" / "model.json").read_text())
    del h["arrays"]["sha256"]
    (tmp_path / "m" / "model.json").write_text(json.dumps(h))
    with pytest.raises(BadInput, match="field 'weights': object arrays are not allowed"):
        load(tmp_path / "m")


def test_header_defects(tmp_path):
    d = tmp_path / "m"
    save(a_model(), d)
    good = (d / "model.json").read_text()

    def expect(text: str, message: str):
        (d / "model.json").write_text(text)
        with pytest.raises(BadInput, match=message):
            load(d)

    expect(good[:-10], r"model\.json, line \d+: invalid JSON")
    h = json.loads(good)
    expect(json.dumps({**h, "format_version": 99}), "field 'format_version': format version 99")
    expect(json.dumps({**h, "format": "x"}), "field 'format'")
    expect(json.dumps({**h, "dims": ["a"] * 7}), "field 'dims'")
    expect(json.dumps({**h, "u_bounds": [1.0, 0.0]}), "field 'u_bounds'")
    expect(json.dumps({**h, "u_feature": "speed"}), "field 'u_feature'")
    expect(json.dumps({k: v for k, v in h.items() if k != "scene_name"}),
           "field 'scene_name': missing field")
    expect(json.dumps({**h, "n_components": 5}), "field 'n_components'")
    expect(json.dumps({**h, "u_floor": 1.5}), "field 'u_floor'")
    expect(json.dumps({**h, "u_floor": "low"}), "field 'u_floor'")
    expect(json.dumps({**h, "arrays": {"file": "../x.npz"}}), "field 'arrays.file'")
    expect(json.dumps({**h, "arrays": {**h["arrays"], "sha256": "0" * 64}}), "SHA-256")


def test_a_header_without_u_floor_loads_with_none(tmp_path):
    """Models written before the field existed (and imported ones) have no floor."""
    d = tmp_path / "m"
    save(a_model(), d)
    h = json.loads((d / "model.json").read_text())
    assert h["u_floor"] == 0.21
    (d / "model.json").write_text(json.dumps({k: v for k, v in h.items() if k != "u_floor"}))
    assert load(d).u_floor is None
    (d / "model.json").write_text(json.dumps({**h, "u_floor": None}))
    assert load(d).u_floor is None


def test_missing_and_garbage_files(tmp_path):
    with pytest.raises(BadInput, match="no model header"):
        load(tmp_path / "nothing")
    d = tmp_path / "m"
    save(a_model(), d)
    (d / "gmm.npz").write_bytes(b"not a zip")
    h = json.loads((d / "model.json").read_text())
    del h["arrays"]["sha256"]
    (d / "model.json").write_text(json.dumps(h))
    with pytest.raises(BadInput, match=r"gmm\.npz: not a valid \.npz"):
        load(d)
    (d / "gmm.npz").unlink()
    with pytest.raises(BadInput, match="cannot read the arrays"):
        load(d)
    with zipfile.ZipFile(tmp_path / "z.npz", "w") as z:
        z.writestr("weights.npy", b"\x93NUMPY garbage")
    (tmp_path / "z.json").write_text(json.dumps({**h, "arrays": {"file": "z.npz"}}))
    with pytest.raises(BadInput, match="z.npz"):
        load(tmp_path / "z.npz")
