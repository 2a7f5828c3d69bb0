"""Plain (t, x, y, z) tables, the calibration transform, resampling to the dataset rate."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation, Slerp

from blindsearch.errors import BadInput
from blindsearch.ingest import read_dataset
from blindsearch.ingest.files import ingest_files
from blindsearch.ingest.table import read_table
from blindsearch.ingest.track import Track, regularise
from blindsearch.ingest.transform import load_transform


def linear(t: np.ndarray) -> np.ndarray:
    return np.column_stack([0.02 * t - 0.1, 0.3 - 0.05 * t, 0.04 + 0.01 * t])


def test_csv_with_blank_cells_and_extra_columns(tmp_path):
    p = tmp_path / "a.csv"
    t = np.arange(6) / 10.0
    xyz = linear(t)
    rows = ["t,x,y,z,force,label"]
    for i in range(6):
        a, b, c = (float(v) for v in xyz[i])
        x = "" if i == 2 else repr(a)
        rows.append(f"{float(t[i]) + 5.0!r},{x},{b!r},{c!r},{0.5 * i},lab{i}")
    p.write_text("\r\n".join(rows) + "\r\n")
    tr = read_table(p)
    f = tr.frames
    assert tr.start_time == 5.0
    np.testing.assert_allclose(f["t"], t, atol=1e-12)
    np.testing.assert_array_equal(f["valid"], [True, True, False, True, True, True])
    np.testing.assert_allclose(f[["x", "y", "z"]].to_numpy()[f["valid"]],
                               xyz[f["valid"].to_numpy()], atol=0)
    assert f["force"].dtype.kind == "f" and list(f["label"]) == [f"lab{i}" for i in range(6)]
    # the extra columns reach the dataset
    ds = read_dataset(ingest_files([p], tmp_path / "ds", max_gap=0))
    ep = ds.episode(0)
    assert list(ep["label"]) == [f"lab{i}" for i in range(6)]
    assert "force" in ds.extra_columns


def test_parquet_table(tmp_path):
    t = np.arange(10) / 20.0
    xyz = linear(t)
    df = pd.DataFrame({"t": t, "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2],
                       "valid": [True] * 9 + [False]})
    p = tmp_path / "a.parquet"
    df.to_parquet(p)
    f = read_table(p).frames
    np.testing.assert_array_equal(f["valid"], df["valid"])
    np.testing.assert_allclose(f[["x", "y", "z"]], xyz, atol=0)


@pytest.mark.parametrize("text,match", [
    ("t,x,y\n0,1,2\n", "missing column"),
    ("t,x,y,z\n0,1,2,3\n0.1,1,abc,3\n", "line 3, field 'y'"),
    ("t,x,y,z\n0,1,2,3\n0.1,1,2\n", "line 3"),
    ("", "empty file"),
])
def test_malformed_tables(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(BadInput, match=match) as e:
        read_table(p)
    assert str(p) in str(e.value)


def test_transform_forms_agree_and_apply(tmp_path):
    rot = Rotation.from_euler("zyx", [30, -10, 5], degrees=True)
    trans = np.array([0.1, -0.2, -0.75])
    m = np.eye(4)
    m[:3, :3] = rot.as_matrix()
    m[:3, 3] = trans
    a = tmp_path / "m.toml"
    a.write_text("matrix = [" + ", ".join("[" + ", ".join(repr(float(v)) for v in row) + "]"
                                          for row in m) + "]\n")
    b = tmp_path / "tq.toml"
    q = rot.as_quat()
    b.write_text(f"[transform]\ntranslation = {trans.tolist()}\nquaternion = {q.tolist()}\n")
    ta, tb = load_transform(a), load_transform(b)
    np.testing.assert_allclose(ta.matrix, tb.matrix, atol=1e-12)

    t = np.arange(8) / 10.0
    xyz = linear(t)
    csv = tmp_path / "c.csv"
    pd.DataFrame({"t": t, "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2]}).to_csv(csv,
                                                                                 index=False)
    ep = read_dataset(ingest_files([csv], tmp_path / "ds", transform=b)).episode(0)
    np.testing.assert_allclose(ep[["x", "y", "z"]].to_numpy(), rot.apply(xyz) + trans,
                               atol=1e-12)


@pytest.mark.parametrize("text,match", [
    ("matrix = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]\n", "shape"),
    ("matrix = [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n", "not a rotation"),
    ("matrix = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]\n", "not a rotation"),
    ("translation = [0, 0, 0]\nquaternion = [0, 0, 0, 2]\n", "unit norm"),
    ("translation = [0, 0]\nquaternion = [0, 0, 0, 1]\n", "'translation'"),
    ("translation = [0, 0, 0]\n", "missing 'quaternion'"),
    ("scale = 3\n", "no 'matrix'"),
    ("matrix = [[1, 0, 0, 0]\n", "not valid TOML"),
])
def test_bad_transforms(tmp_path, text, match):
    p = tmp_path / "t.toml"
    p.write_text(text)
    with pytest.raises(BadInput, match=match) as e:
        load_transform(p)
    assert str(p) in str(e.value)


def test_resampling_to_the_dataset_rate():
    # 250 Hz with clock jitter (up to 30% of a period): off the grid, so resampled
    rng = np.random.default_rng(0)
    t = np.arange(251) / 250.0 + rng.uniform(-1.2e-3, 1.2e-3, 251)
    t[0] = 0.0
    t = np.sort(t)
    xyz = linear(t)
    rot = Rotation.from_euler("z", 90 * t[:, None], degrees=True)  # 90 deg/s about z
    q = rot.as_quat()
    f = pd.DataFrame({"t": t, "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2], "qx": q[:, 0],
                      "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3], "valid": True})
    valid = np.ones(len(t), bool)
    valid[100:110] = False  # ~40 ms: filled at the default 0.1 s
    valid[150:200] = False  # ~200 ms: stays invalid
    f["valid"] = valid
    out = regularise(Track(f, "x.csv", fps=None), 100.0)
    grid = np.arange(len(out)) / 100.0
    np.testing.assert_allclose(out["t"], grid, atol=1e-12)
    assert abs(grid[-1] - t[-1]) < 0.01
    v = out["valid"].to_numpy()
    gap = (grid > t[149]) & (grid < t[200])
    np.testing.assert_array_equal(v, ~gap)
    # linear motion: linear interpolation is exact
    np.testing.assert_allclose(out[["x", "y", "z"]].to_numpy()[v], linear(grid[v]), atol=1e-12)
    # quaternion nlerp against scipy's slerp on the same samples
    ok = valid
    ref = Slerp(t[ok], rot[ok])(grid[v]).as_quat()
    got = out[["qx", "qy", "qz", "qw"]].to_numpy()[v]
    assert np.max(1 - np.abs(np.sum(ref * got, axis=1))) < 1e-8


def test_rates_must_agree_or_be_chosen(tmp_path):
    paths = []
    for k, rate in enumerate((100.0, 120.0)):
        t = np.arange(30) / rate
        xyz = linear(t)
        p = tmp_path / f"{k}.csv"
        pd.DataFrame({"t": t, "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2]}).to_csv(p,
                                                                                     index=False)
        paths.append(p)
    with pytest.raises(BadInput, match=r"different frame rates.*100 Hz.*120 Hz"):
        ingest_files(paths, tmp_path / "ds")
    assert not (tmp_path / "ds").exists()
    ds = read_dataset(ingest_files(paths, tmp_path / "ds", fps=50.0))
    assert ds.fps == 50.0 and len(ds) == 2
    for i in range(2):
        ep = ds.episode(i)
        np.testing.assert_allclose(ep["t"], np.arange(len(ep)) / 50.0, atol=1e-12)
        np.testing.assert_allclose(ep[["x", "y", "z"]].to_numpy(), linear(ep["t"].to_numpy()),
                                   atol=1e-12)
