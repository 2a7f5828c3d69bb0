"""Motive CSV reader and writer, against fixtures written the way Motive writes them.

The fixtures' trajectory is known in closed form (see tests/fixtures/make_motive_fixtures.py):
frame i at 120 Hz, Y-up metres X = 0.1 + 0.01 i, Y = 0.2 + 0.002 i, Z = -0.05 - 0.003 i,
rotated 2 i degrees about the up axis; occluded frames 5-6, 20-33 and 39.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from blindsearch.errors import BadInput
from blindsearch.ingest.motive import read_motive_csv, write_motive_csv
from blindsearch.ingest.track import regularise

FIX = Path(__file__).parent / "fixtures"
N = 40
OCCLUDED = {5, 6, *range(20, 34), 39}
VALID = np.array([i not in OCCLUDED for i in range(N)])
I = np.arange(N)


def expected_yup() -> np.ndarray:
    return np.column_stack([0.1 + 0.01 * I, 0.2 + 0.002 * I, -0.05 - 0.003 * I])


def expected_zup() -> np.ndarray:
    # Y-up -> Z-up, right-handed: (X, Y, Z) -> (X, -Z, Y)
    y = expected_yup()
    return np.column_stack([y[:, 0], -y[:, 2], y[:, 1]])


def expected_quat_zup() -> np.ndarray:
    # The remap is the rotation R_x(+90 deg) applied to the capture frame; the body's own
    # axes are kept, so its orientation becomes R_x(90) * R_y(2 i deg).
    return (Rotation.from_euler("x", 90, degrees=True)
            * Rotation.from_euler("y", 2.0 * I[:, None], degrees=True)).as_quat()


def same_rotation(q1: np.ndarray, q2: np.ndarray, tol: float = 1e-6) -> bool:
    return bool(np.all(np.abs(np.abs(np.sum(q1 * q2, axis=1)) - 1.0) < tol))


VARIANTS = [
    ("motive_v123_quat_m.csv", {}, True),
    ("motive_v125_parent_mm.csv", {"body": "hand"}, True),
    ("motive_v121_notype_euler.csv", {}, True),
    ("motive_markers_zup.csv", {"body": "tip", "up": "z"}, False),
]


@pytest.mark.parametrize("name,kwargs,rigid", VARIANTS)
def test_fixture_variants_read_to_closed_form(name, kwargs, rigid):
    raw = (FIX / name).read_bytes()
    assert b"\r\n" in raw and b"\r\n\r\n" in raw  # CRLF, blank line 2, like Motive
    tr = read_motive_csv(FIX / name, **kwargs)
    f = tr.frames
    assert tr.fps == 120.0
    assert len(f) == N
    np.testing.assert_array_equal(f["valid"].to_numpy(), VALID)
    np.testing.assert_allclose(f["t"].to_numpy(), I / 120.0, atol=1e-6)
    pos = f[["x", "y", "z"]].to_numpy()
    np.testing.assert_allclose(pos[VALID], expected_zup()[VALID], atol=1e-9)
    assert np.all(np.isnan(pos[~VALID]))
    if rigid:
        q = f[["qx", "qy", "qz", "qw"]].to_numpy()
        assert same_rotation(q[VALID], expected_quat_zup()[VALID], tol=1e-5)
    else:
        assert "qx" not in f


def test_y_up_remap_against_the_raw_coordinates():
    raw = read_motive_csv(FIX / "motive_v123_quat_m.csv", up="z").frames
    np.testing.assert_allclose(raw[["x", "y", "z"]].to_numpy()[VALID], expected_yup()[VALID],
                               atol=1e-9)
    zup = read_motive_csv(FIX / "motive_v123_quat_m.csv").frames
    # the up coordinate is Motive's Y; the new y is minus Motive's Z
    np.testing.assert_allclose(zup["z"][VALID], raw["y"][VALID], atol=1e-12)
    np.testing.assert_allclose(zup["y"][VALID], -raw["z"][VALID], atol=1e-12)


def test_millimetres_and_metres_agree():
    m = read_motive_csv(FIX / "motive_v123_quat_m.csv").frames
    mm = read_motive_csv(FIX / "motive_v125_parent_mm.csv", body="hand").frames
    np.testing.assert_allclose(mm[["x", "y", "z"]].to_numpy()[VALID],
                               m[["x", "y", "z"]].to_numpy()[VALID], atol=1e-9)


def test_body_choice():
    # default: the only rigid body, although rigid-body markers and a loose marker exist
    assert read_motive_csv(FIX / "motive_v123_quat_m.csv").info["body"] == "hand"
    with pytest.raises(BadInput, match=r"hand, wrist.*--body"):
        read_motive_csv(FIX / "motive_v125_parent_mm.csv")
    wrist = read_motive_csv(FIX / "motive_v125_parent_mm.csv", body="wrist").frames
    # Y-up mm (-100, 150, -20) -> Z-up m (-0.1, 0.02, 0.15)
    np.testing.assert_allclose(wrist[["x", "y", "z"]].to_numpy(),
                               np.tile([-0.1, 0.02, 0.15], (N, 1)), atol=1e-12)
    m2 = read_motive_csv(FIX / "motive_v123_quat_m.csv", body="Marker2")  # short name
    assert m2.info["body"] == "hand:Marker2" and "qx" not in m2.frames
    np.testing.assert_allclose(m2.frames["x"][VALID], expected_zup()[VALID, 0] + 0.01,
                               atol=1e-9)
    knuckle = read_motive_csv(FIX / "motive_markers_zup.csv", body="knuckle", up="z").frames
    assert knuckle["valid"].all()  # that marker was never occluded
    with pytest.raises(BadInput, match="choose one with --body"):
        read_motive_csv(FIX / "motive_markers_zup.csv")  # two markers, no rigid body
    with pytest.raises(BadInput, match="no body named 'elbow'"):
        read_motive_csv(FIX / "motive_v123_quat_m.csv", body="elbow")


def test_euler_and_quaternion_exports_agree():
    q = read_motive_csv(FIX / "motive_v123_quat_m.csv").frames
    e = read_motive_csv(FIX / "motive_v121_notype_euler.csv").frames
    assert same_rotation(q[["qx", "qy", "qz", "qw"]].to_numpy()[VALID],
                         e[["qx", "qy", "qz", "qw"]].to_numpy()[VALID], tol=1e-5)


def test_lf_line_ends_read_the_same(tmp_path):
    lf = tmp_path / "lf.csv"
    lf.write_bytes((FIX / "motive_v123_quat_m.csv").read_bytes().replace(b"\r\n", b"\n"))
    a = read_motive_csv(FIX / "motive_v123_quat_m.csv").frames
    b = read_motive_csv(lf).frames
    pd.testing.assert_frame_equal(a, b)


@pytest.mark.parametrize("max_gap,filled", [(0.1, {5, 6}), (0.0, set()),
                                            (0.2, {5, 6, *range(20, 34)})])
def test_gap_handling(max_gap, filled):
    tr = read_motive_csv(FIX / "motive_v123_quat_m.csv")
    out = regularise(tr, 120.0, max_gap=max_gap)
    valid = VALID.copy()
    valid[sorted(filled)] = True
    np.testing.assert_array_equal(out["valid"].to_numpy(), valid)
    np.testing.assert_array_equal(out["interpolated"].to_numpy(),
                                  np.isin(I, sorted(filled)))
    # the trajectory is linear in time, so linear gap filling must give it back exactly
    np.testing.assert_allclose(out[["x", "y", "z"]].to_numpy()[valid], expected_zup()[valid],
                               atol=1e-6)
    assert not out["valid"].iloc[39]  # the end of the take is never extrapolated
    qn = np.linalg.norm(out[["qx", "qy", "qz", "qw"]].to_numpy()[valid], axis=1)
    np.testing.assert_allclose(qn, 1.0, atol=1e-6)


def _frames(n=30, quat=True, seed=0):
    rng = np.random.default_rng(seed)
    f = pd.DataFrame({"t": np.arange(n) / 100.0})
    for c in "xyz":
        f[c] = rng.uniform(-0.4, 0.4, n)
    if quat:
        q = Rotation.random(n, random_state=seed).as_quat()
        for j, c in enumerate(("qx", "qy", "qz", "qw")):
            f[c] = q[:, j]
    valid = np.ones(n, bool)
    valid[[0, 4, 5, n - 1]] = False
    f["valid"] = valid
    return f


@pytest.mark.parametrize("kw", [{}, {"format_version": "1.25"}, {"format_version": "1.1"},
                                {"units": "mm"}, {"rotation": "ZYX"}, {"up": "z"}])
def test_writer_reader_round_trip(tmp_path, kw):
    f = _frames()
    path = write_motive_csv(tmp_path / "x.csv", f, 100.0, **kw)
    raw = path.read_bytes()
    assert raw.count(b"\r\n") == raw.count(b"\n")
    tr = read_motive_csv(path, up=kw.get("up", "y"))
    g = tr.frames
    np.testing.assert_array_equal(g["valid"], f["valid"])
    v = f["valid"].to_numpy()
    np.testing.assert_allclose(g[["x", "y", "z"]].to_numpy()[v], f[["x", "y", "z"]].to_numpy()[v],
                               atol=1e-6)
    np.testing.assert_allclose(g["t"], f["t"], atol=1e-9)
    assert same_rotation(g[["qx", "qy", "qz", "qw"]].to_numpy()[v],
                         f[["qx", "qy", "qz", "qw"]].to_numpy()[v], tol=1e-9)


def test_marker_writer_round_trip(tmp_path):
    f = _frames(quat=False)
    tr = read_motive_csv(write_motive_csv(tmp_path / "m.csv", f, 100.0, body="tip"))
    assert tr.info["body_type"] == "Marker" and "qx" not in tr.frames
    v = f["valid"].to_numpy()
    np.testing.assert_allclose(tr.frames[["x", "y", "z"]].to_numpy()[v],
                               f[["x", "y", "z"]].to_numpy()[v], atol=1e-9)


def _lines(name: str) -> list[str]:
    return (FIX / name).read_text().splitlines()


def test_malformed_inputs_name_the_place(tmp_path):
    p = tmp_path / "bad.csv"
    lines = _lines("motive_v123_quat_m.csv")
    # non-numeric cell: line 12 is frame 4; column 9 is the hand's Position Y
    cells = lines[11].split(",")
    cells[7] = "abc"
    p.write_text("\r\n".join(lines[:11] + [",".join(cells)] + lines[12:]) + "\r\n")
    with pytest.raises(BadInput) as e:
        read_motive_csv(p)
    assert "line 12" in str(e.value) and "hand Position Y" in str(e.value)
    # truncated in the middle of a row
    p.write_bytes((FIX / "motive_v123_quat_m.csv").read_bytes()[:-40])
    with pytest.raises(BadInput, match=r"line 47.*truncated"):
        read_motive_csv(p)
    # truncated at a line boundary: fewer rows than 'Total Exported Frames'
    p.write_text("\r\n".join(lines[:30]) + "\r\n")
    with pytest.raises(BadInput, match="truncated: header says 40 frames"):
        read_motive_csv(p)
    # missing columns: the rigid body's position group gone
    drop = {6, 7, 8}
    cut = [lines[0], lines[1]] + [",".join(c for j, c in enumerate(ln.split(","))
                                           if j not in drop) for ln in lines[2:]]
    p.write_text("\r\n".join(cut) + "\r\n")
    with pytest.raises(BadInput, match="rigid body 'hand' has no Position X column"):
        read_motive_csv(p)
    p.write_text("")
    with pytest.raises(BadInput, match="empty file"):
        read_motive_csv(p)
    p.write_text("just,some,text\r\n1,2,3\r\n")
    with pytest.raises(BadInput, match="not a Motive CSV"):
        read_motive_csv(p)


def test_quoted_data_cells_read_the_same_and_an_unbalanced_quote_is_named(tmp_path):
    # A spreadsheet that saves the export again may quote every cell; the header rows are
    # read with the csv module, which honours quotes, and so are the data rows.
    src = (FIX / "motive_v123_quat_m.csv").read_text()
    lines = src.splitlines(keepends=True)
    header = next(i for i, ln in enumerate(lines) if ln.startswith("Frame,"))
    quoted = lines[:header + 1] + [
        ",".join(f'"{c}"' for c in ln.rstrip("\r\n").split(",")) + "\r\n"
        for ln in lines[header + 1:]]
    (tmp_path / "q.csv").write_text("".join(quoted))
    a = read_motive_csv(FIX / "motive_v123_quat_m.csv").frames
    b = read_motive_csv(tmp_path / "q.csv").frames
    pd.testing.assert_frame_equal(a, b)
    broken = lines[:header + 2] + ['"' + lines[header + 2]] + lines[header + 3:]
    (tmp_path / "b.csv").write_text("".join(broken))
    with pytest.raises(BadInput, match=r"b\.csv, line \d+: .*(quote|malformed)"):
        read_motive_csv(tmp_path / "b.csv")
