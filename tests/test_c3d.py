"""C3D: a dataset -> C3D -> dataset round trip, units, occlusions and the gap policy,
segments of markers, the file's up axis, and damaged files (exit 2, one line)."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pandas as pd
import pytest

from blindsearch.cli import main
from blindsearch.errors import BadInput
from blindsearch.ingest import EpisodeRecord, read_dataset, write_dataset
from blindsearch.ingest.c3d_io import read_c3d, write_c3d
from blindsearch.ingest.export import export_dataset
from blindsearch.ingest.files import ingest_files
from blindsearch.scene import Scene

SCENE = Scene.default()
FPS = 100.0


def _episode(n: int, seed: int, invalid: slice | list | None = None) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    p = np.cumsum(rng.normal(0.0, 0.002, (n, 3)), axis=0) + [0.0, 0.0, 0.1]
    valid = np.ones(n, dtype=bool)
    if invalid is not None:
        valid[invalid] = False
    p[~valid] = np.nan
    return pd.DataFrame({"t": np.arange(n) / FPS, "x": p[:, 0], "y": p[:, 1], "z": p[:, 2],
                         "valid": valid})


def _write_points(path, labels, xyz, residual, units="mm  ", y_screen=None, rate=FPS,
                  scale=-1.0, start_frame=None):
    """A C3D file written directly with the c3d package (as another lab's software would):
    ``xyz`` (frames, points, 3) in ``units``, ``residual`` (frames, points); ``scale`` > 0
    stores scaled integers."""
    import c3d

    w = c3d.Writer(point_rate=rate, point_units=units, point_scale=scale)
    w.set_point_labels(labels)
    empty = np.zeros((0, 0), np.float32)
    frames = []
    for f in range(xyz.shape[0]):
        pts = np.zeros((len(labels), 5), np.float32)
        pts[:, :3] = xyz[f]
        pts[:, 3] = residual[f]
        frames.append((pts, empty))
    w.add_frames(frames)
    if y_screen:
        w.set_screen_axis("+X", y_screen)
    if start_frame is not None:
        w.set_start_frame(start_frame)
    with warnings.catch_warnings(), open(path, "wb") as fh:
        warnings.simplefilter("ignore")
        w.write(fh)
    return path


def test_dataset_round_trip_positions_validity_metadata(tmp_path):
    """Invalid frames at both ends and a long gap inside survive exactly (no gap filling);
    positions come back to 1e-6 m (C3D stores float32 millimetres); metadata by sidecar."""
    eps = [EpisodeRecord(_episode(300, 0, invalid=[0, 1, 2, *range(100, 160), 298, 299]),
                         {"subject": "s1", "trial": 1, "start_region": "above"}),
           EpisodeRecord(_episode(120, 1), {"subject": "s2", "trial": 4,
                                            "start_region": "front"})]
    src = write_dataset(tmp_path / "ds", eps, fps=FPS, scene=SCENE)
    for up in ("z", "y"):
        files = export_dataset(src, "c3d", tmp_path / f"c3d-{up}", up=up)
        assert [f.suffix for f in files] == [".c3d", ".c3d"]
        back = ingest_files(files, tmp_path / f"back-{up}", max_gap=0.0)
        a, b = read_dataset(src), read_dataset(back)
        assert len(b) == 2
        for i in range(2):
            ea, eb = a.episode(i), b.episode(i)
            assert len(ea) == len(eb)
            np.testing.assert_array_equal(ea["valid"].to_numpy(), eb["valid"].to_numpy())
            ok = ea["valid"].to_numpy()
            np.testing.assert_allclose(eb.loc[ok, ["x", "y", "z"]].to_numpy(),
                                       ea.loc[ok, ["x", "y", "z"]].to_numpy(), atol=1e-6, rtol=0)
            np.testing.assert_allclose(eb["t"].to_numpy(), ea["t"].to_numpy(), atol=1e-9)
            for k in ("subject", "trial", "start_region"):
                assert b.meta(i)[k] == a.meta(i)[k]


@pytest.mark.parametrize(("units", "scale"), [("mm  ", 1e3), ("cm  ", 1e2), ("m   ", 1.0)])
def test_units_from_the_file(tmp_path, units, scale):
    xyz = np.array([[[0.1, -0.2, 0.05]], [[0.11, -0.21, 0.06]]])  # metres
    path = _write_points(tmp_path / "u.c3d", ["hand"], xyz * scale, np.zeros((2, 1)), units)
    track = read_c3d(path)
    np.testing.assert_allclose(track.frames[["x", "y", "z"]].to_numpy(), xyz[:, 0], atol=1e-6)
    assert track.fps == FPS and track.info["units"] == units.strip()
    bad = _write_points(tmp_path / "in.c3d", ["hand"], xyz, np.zeros((2, 1)), "in  ")
    with pytest.raises(BadInput, match="POINT:UNITS"):
        read_c3d(bad)


def test_scaled_integers_rates_and_start_times(tmp_path):
    """Integer data (POINT:SCALE 0.1 mm) reads as the float data would; a 59.94 Hz rate (a
    float32 in the file) reads back as 59.94; a first frame past 65535 (two 16-bit words)
    gives the file's frames and no more; an export's start time, even a Unix stamp, comes
    back exactly."""
    xyz = np.array([[[100.0, -50.0, 20.0]], [[101.0, -50.0, 20.0]], [[102.5, -50.0, 20.0]]])
    res = np.zeros((3, 1))
    ints = read_c3d(_write_points(tmp_path / "i.c3d", ["hand"], xyz, res, scale=0.1))
    np.testing.assert_allclose(ints.frames[["x", "y", "z"]].to_numpy(), xyz[:, 0] / 1e3,
                               atol=1e-7)
    ntsc = read_c3d(_write_points(tmp_path / "r.c3d", ["hand"], xyz, res, rate=59.94))
    assert ntsc.fps == 59.94
    late = read_c3d(_write_points(tmp_path / "s.c3d", ["hand"], xyz, res, rate=120.0,
                                  start_frame=70000))
    assert len(late.frames) == 3 and late.frames["valid"].all()
    assert late.start_time > 65535 / 120.0
    for start in (12.34, 1733000000.123456):
        path = write_c3d(tmp_path / "e.c3d", _episode(20, 2), FPS, start_time=start)
        assert read_c3d(path).start_time == start


def test_labels_continue_past_255_points():
    """POINT:LABELS holds 255 labels at most; LABELS2, LABELS3, ... continue it."""
    from types import SimpleNamespace

    from blindsearch.ingest.c3d_io import _labels

    params = {"POINT:LABELS": [f"m{i}" for i in range(255)],
              "POINT:LABELS2": [f"m{i}" for i in range(255, 510)],
              "POINT:LABELS3": ["last  "]}
    reader = SimpleNamespace(get=lambda k: SimpleNamespace(string_array=params[k])
                             if k in params else None)
    labels = _labels(reader)
    assert len(labels) == 511 and labels[255] == "m255" and labels[-1] == "last"


def test_occlusions_are_invalid_and_follow_the_gap_policy(tmp_path):
    """Negative residuals are occlusions: invalid in the track; ingest fills a 0.05 s gap
    (under the default 0.1 s) by interpolation and leaves a 0.3 s gap invalid, as for
    Motive."""
    n = 100
    xyz = np.column_stack([np.linspace(0.0, 99.0, n), np.zeros(n), np.full(n, 100.0)])[:, None]
    res = np.zeros((n, 1))
    res[20:25] = -1.0  # 5 frames: the gap from frame 19 to 25 is 0.06 s
    res[50:80] = -1.0  # 30 frames: 0.31 s
    path = _write_points(tmp_path / "occ.c3d", ["hand"], xyz, res)
    track = read_c3d(path)
    valid = track.frames["valid"].to_numpy()
    np.testing.assert_array_equal(valid, res[:, 0] >= 0)
    assert np.isnan(track.frames["x"].to_numpy()[~valid]).all()
    ds = read_dataset(ingest_files([path], tmp_path / "ds"))
    ep = ds.episode(0)
    assert ep["valid"].to_numpy()[20:25].all() and ep["interpolated"].to_numpy()[20:25].all()
    np.testing.assert_allclose(ep["x"].to_numpy()[20:25], np.arange(20, 25) * 1e-3, atol=1e-9)
    assert not ep["valid"].to_numpy()[50:80].any()


def test_segments_markers_and_choosing_a_body(tmp_path):
    """``--body S1`` is the centroid of the markers S1:..., valid where all of them are; a
    marker is chosen by its label; several points and no body is refused, naming them."""
    n = 4
    a = np.tile([10.0, 0.0, 100.0], (n, 1))
    b = np.tile([30.0, 20.0, 100.0], (n, 1))
    c = np.tile([-50.0, 0.0, 0.0], (n, 1))
    xyz = np.stack([a, b, c], axis=1)
    res = np.zeros((n, 3))
    res[2, 1] = -1.0  # S1:b occluded in frame 2
    path = _write_points(tmp_path / "seg.c3d", ["S1:a", "S1:b", "other"], xyz, res)
    seg = read_c3d(path, body="S1")
    np.testing.assert_array_equal(seg.frames["valid"].to_numpy(), [True, True, False, True])
    np.testing.assert_allclose(seg.frames[["x", "y", "z"]].to_numpy()[0], [0.02, 0.01, 0.1])
    assert seg.info["body_type"] == "segment" and seg.info["markers"] == ["S1:a", "S1:b"]
    one = read_c3d(path, body="S1:b")
    np.testing.assert_allclose(one.frames[["x", "y", "z"]].to_numpy()[0], [0.03, 0.02, 0.1])
    with pytest.raises(BadInput, match="3 points .*S1:a, S1:b, other.*--body"):
        read_c3d(path)
    with pytest.raises(BadInput, match="no point or segment named 'S2'"):
        read_c3d(path, body="S2")


def test_the_files_up_axis(tmp_path):
    """POINT:Y_SCREEN +Y (a Y-up lab frame) is remapped to Z-up as Motive's Y-up is; an
    explicit ``up`` overrides the file."""
    xyz = np.array([[[100.0, 200.0, -300.0]]])  # x, y (up), z in a Y-up frame, mm
    path = _write_points(tmp_path / "y.c3d", ["hand"], xyz, np.zeros((1, 1)), y_screen="+Y")
    p = read_c3d(path).frames[["x", "y", "z"]].to_numpy()[0]
    np.testing.assert_allclose(p, [0.1, 0.3, 0.2], atol=1e-9)  # Y up -> Z up, right-handed
    q = read_c3d(path, up="z").frames[["x", "y", "z"]].to_numpy()[0]
    np.testing.assert_allclose(q, [0.1, 0.2, -0.3], atol=1e-9)
    odd = _write_points(tmp_path / "x.c3d", ["hand"], xyz, np.zeros((1, 1)), y_screen="-Y")
    with pytest.raises(BadInput, match="POINT:Y_SCREEN"):
        read_c3d(odd)
    assert read_c3d(odd, up="z").frames["valid"].all()


def test_damaged_files_fail_cleanly(tmp_path, capsys):
    """Truncated at every part of the file, and the CLI on one of them: one line naming
    the file, exit 2, nothing written."""
    src = write_c3d(tmp_path / "ok.c3d", _episode(50, 3), FPS)
    data = src.read_bytes()
    for cut in (0, 1, 100, 511, 512, 700, 1024, 1536, len(data) // 2, len(data) - 300):
        bad = tmp_path / f"cut{cut}.c3d"
        bad.write_bytes(data[:cut])
        with pytest.raises(BadInput) as e:
            read_c3d(bad)
        assert str(bad) in str(e.value) and "\n" not in str(e.value)
    bad = tmp_path / "cut700.c3d"
    assert main(["ingest", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(bad) in err
    assert not (tmp_path / "o").exists()
    proc = subprocess.run([sys.executable, "-m", "blindsearch", "ingest", str(bad), "--out",
                           str(tmp_path / "o2")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
