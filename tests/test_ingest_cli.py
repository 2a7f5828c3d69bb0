"""The ``ingest``, ``export`` and ``info`` commands: round trips, summaries, and the bad-input
contract (exit 2, one line on stderr naming the file and the place, nothing written)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from blindsearch.cli import main
from blindsearch.ingest import EpisodeRecord, read_dataset, write_dataset
from blindsearch.ingest.info import summarize
from blindsearch.scene import Scene

FIX = Path(__file__).parent / "fixtures"
MOTIVE = FIX / "motive_v123_quat_m.csv"


def synthetic(path: Path) -> Path:
    """A dataset like the synth stage writes: extra columns and episode fields."""
    rng = np.random.default_rng(7)
    eps = []
    for e in range(4):
        n = 60 + 5 * e
        f = pd.DataFrame({"t": np.arange(n) / 100.0})
        for c in "xyz":
            f[c] = np.cumsum(rng.normal(0, 0.002, n))
        q = rng.normal(size=(n, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        for j, c in enumerate(("qx", "qy", "qz", "qw")):
            f[c] = q[:, j]
        valid = np.ones(n, bool)
        valid[[0, 10, 11, 12, n - 2, n - 1]] = False
        if e == 2:
            valid[:] = True
        f["valid"] = valid
        f.loc[~valid, ["x", "y", "z"]] = np.nan
        f["belief_x"] = f["x"] + 0.01
        f["strategy"] = np.where(np.arange(n) < 20, "descend", "follow_edge")
        eps.append(EpisodeRecord(f, {"subject": ["ann", "bob"][e % 2], "trial": e,
                                     "start_region": ["front", "left", "front", "above"][e],
                                     "reached": e != 3, "style": "{}"}))
    return write_dataset(path, eps, fps=100.0, scene=Scene.default())


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_help_explains_each_command(capsys):
    for argv in (["--help"], ["ingest", "--help"], ["export", "--help"], ["info", "--help"]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 0
        out = capsys.readouterr().out
        assert "usage" in out
    proc = subprocess.run([sys.executable, "-m", "blindsearch", "ingest", "--help"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "--max-gap" in proc.stdout and "--transform" in proc.stdout


def test_dataset_motive_round_trip_via_cli(tmp_path, capsys):
    src = synthetic(tmp_path / "ds")
    rc, out, err = run(["export", src, "--format", "motive-csv", "--out", tmp_path / "csv"],
                       capsys)
    assert rc == 0, err
    files = sorted((tmp_path / "csv").glob("*.csv"))
    assert len(files) == 4 and (tmp_path / "csv" / "config.json").is_file()
    assert files[0].read_bytes().count(b"\r\n") == files[0].read_bytes().count(b"\n")
    rc, out, err = run(["ingest", *files, "--out", tmp_path / "back", "--max-gap", "0"],
                       capsys)
    assert rc == 0, err
    a, b = read_dataset(src), read_dataset(tmp_path / "back")
    assert len(a) == len(b) and a.fps == b.fps
    for i in range(len(a)):
        ea, eb = a.episode(i), b.episode(i)
        assert len(ea) == len(eb)
        np.testing.assert_array_equal(ea["valid"].to_numpy(), eb["valid"].to_numpy())
        v = ea["valid"].to_numpy()
        assert np.max(np.abs(ea[["x", "y", "z"]].to_numpy()[v]
                             - eb[["x", "y", "z"]].to_numpy()[v])) <= 1e-6
        assert np.max(np.abs(ea["t"].to_numpy() - eb["t"].to_numpy())) <= 1e-6
        # orientation survives too (up to the quaternion's sign)
        dots = np.abs(np.sum(ea[["qx", "qy", "qz", "qw"]].to_numpy()[v]
                             * eb[["qx", "qy", "qz", "qw"]].to_numpy()[v], axis=1))
        np.testing.assert_allclose(dots, 1.0, atol=1e-8)
        ma, mb = a.meta(i), b.meta(i)
        assert (ma["subject"], ma["trial"], ma["start_region"], ma["reached"]) == (
            mb["subject"], mb["trial"], mb["start_region"], mb["reached"])
    config = json.loads((tmp_path / "back" / "config.json").read_text())
    assert config["command"] == "ingest" and config["max_gap"] == 0.0


def test_info_summary_against_direct_counts(tmp_path, capsys):
    src = synthetic(tmp_path / "ds")
    s = summarize(src)
    frames = read_dataset(src).frames()
    assert s["episodes"] == 4 and s["frames"] == len(frames)
    assert s["invalid_frames"] == int((~frames["valid"]).sum())
    # runs of invalid frames: episodes 0, 1, 3 each have {0}, {10..12}, {n-2, n-1}
    assert s["gaps"]["count"] == 9 and s["gaps"]["episodes_with_gaps"] == 3
    assert s["gaps"]["longest_s"] == pytest.approx(0.03)
    assert s["subjects"] == {"ann": 2, "bob": 2}
    assert s["start_regions"] == {"front": 2, "left": 1, "above": 1}
    assert s["reached"] == {"count": 3, "rate": 0.75}
    assert s["strategies"] == frames["strategy"].value_counts().to_dict()
    rc, out, err = run(["info", src], capsys)
    assert rc == 0 and "episodes       4" in out and "ann: 2" in out and "reached" in out
    assert "follow_edge" in out
    rc, out, err = run(["info", src, "--json"], capsys)
    assert json.loads(out)["frames"] == len(frames)


def test_ingest_fixture_with_options(tmp_path, capsys):
    tf = tmp_path / "t.toml"
    tf.write_text("translation = [0.0, 0.0, -0.1]\nquaternion = [0, 0, 0, 1]\n")
    rc, out, err = run(["ingest", MOTIVE, "--out", tmp_path / "ds", "--transform", tf,
                        "--subject", "s7", "--trial", "3", "--start-region", "left"], capsys)
    assert rc == 0, err
    ds = read_dataset(tmp_path / "ds")
    m = ds.meta(0)
    assert (m["subject"], m["trial"], m["start_region"]) == ("s7", 3, "left")
    ep = ds.episode(0)
    assert ep["z"].iloc[0] == pytest.approx(0.2 - 0.1, abs=1e-9)  # Motive Y 0.2, minus 0.1
    assert int(ep["interpolated"].sum()) == 2  # frames 5 and 6
    assert "s7: 1" in out


def _truncated(tmp: Path) -> Path:
    p = tmp / "take.csv"
    p.write_bytes(MOTIVE.read_bytes()[:-40])
    return p


def _missing_columns(tmp: Path) -> Path:
    p = tmp / "take.csv"
    lines = MOTIVE.read_text().splitlines()
    keep = [lines[0], lines[1]] + [",".join(c for j, c in enumerate(ln.split(","))
                                            if j not in (6, 7, 8)) for ln in lines[2:]]
    p.write_text("\r\n".join(keep) + "\r\n")
    return p


def _non_numeric(tmp: Path) -> Path:
    p = tmp / "take.csv"
    lines = MOTIVE.read_text().splitlines()
    cells = lines[15].split(",")
    cells[8] = "1.2.3"
    lines[15] = ",".join(cells)
    p.write_text("\r\n".join(lines) + "\r\n")
    return p


def _empty(tmp: Path) -> Path:
    p = tmp / "take.csv"
    p.write_text("")
    return p


def _table_non_numeric(tmp: Path) -> Path:
    p = tmp / "plain.csv"
    p.write_text("t,x,y,z\n0,0,0,0\n0.01,0,oops,0\n")
    return p


def _mcap(tmp: Path) -> Path:
    src = synthetic(tmp / "src")
    main(["export", str(src), "--format", "mcap", "--out", str(tmp / "m")])
    return tmp / "m" / "episode_000000.mcap"


def _truncated_mcap(tmp: Path) -> Path:
    p = _mcap(tmp)
    data = p.read_bytes()
    q = tmp / "cut.mcap"
    q.write_bytes(data[: len(data) - 100])
    return q


CASES = [
    ("truncated", _truncated, [], "take.csv, line 47"),
    ("missing columns", _missing_columns, [], "has no Position X column"),
    ("non-numeric", _non_numeric, [], "take.csv, line 16, field 'hand Position Z'"),
    ("empty", _empty, [], "take.csv, line 1: empty file"),
    ("table non-numeric", _table_non_numeric, [], "plain.csv, line 3, field 'y'"),
    ("unknown topic", _mcap, ["--topic", "/nope"], "topic '/nope'"),
    ("truncated mcap", _truncated_mcap, [], "cut.mcap"),
    ("bad transform", lambda tmp: MOTIVE, ["--transform", "BAD"], "bad.toml, field 'matrix'"),
    ("unknown body", lambda tmp: MOTIVE, ["--body", "elbow"], "no body named 'elbow'"),
]


@pytest.mark.parametrize("name,make,extra,expect", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("existing", [False, True])
def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, name, make, extra, expect,
                                              existing):
    path = make(tmp_path)
    capsys.readouterr()
    extra = list(extra)
    if "BAD" in extra:
        bad = tmp_path / "bad.toml"
        bad.write_text("matrix = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [1, 0, 0, 1]]\n")
        extra[extra.index("BAD")] = str(bad)
    out = tmp_path / "out"
    if existing:  # a previous dataset at --out must be left exactly as it was
        synthetic(out)
        before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    rc, stdout, err = run(["ingest", path, "--out", out, *extra], capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert expect in lines[0]
    if existing:
        after = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
        assert after == before
    else:
        assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]  # no temp left


def test_refuses_to_replace_a_foreign_directory(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    rc, _, err = run(["ingest", MOTIVE, "--out", out], capsys)
    assert rc == 2 and "refusing to replace" in err and (out / "thesis.tex").exists()


def test_cli_subprocess_bad_input(tmp_path):
    p = _empty(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "blindsearch", "ingest", str(p), "--out",
                           str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and str(p) in proc.stderr
    assert not (tmp_path / "o").exists()


def test_sample_take_in_data(tmp_path, capsys):
    """data/sample_take.csv: a scripted search recorded off the table's origin; with its
    calibration it starts in the 'above' region, touches the top, and ends on the goal."""
    data = Path(__file__).parent.parent / "data"
    rc, out, err = run(["ingest", data / "sample_take.csv", "--transform",
                        data / "sample_transform.toml", "--out", tmp_path / "ds"], capsys)
    assert rc == 0, err
    ds = read_dataset(tmp_path / "ds")
    ep = ds.episode(0)
    assert ds.meta(0)["start_region"] == "above" and ds.meta(0)["subject"] == "demo"
    v = ep[ep["valid"]]
    xyz = v[["x", "y", "z"]].to_numpy()
    scene = ds.scene
    assert scene.start_region("above").contains(xyz[0])[0]
    assert scene.goal_touched(xyz[-1:])[0] and not scene.goal_touched(xyz[:1])[0]
    touching = scene.sensation(xyz)[:, 3] < 0.5
    assert 0.5 < touching.mean() < 0.95  # most of the search is in contact
    assert scene.feasible(xyz).mean() > 0.99
    assert int((~ep["valid"]).sum()) == 36  # the 0.3 s occlusion; the short ones are filled


def test_export_and_info_bad_input(tmp_path, capsys):
    rc, _, err = run(["info", tmp_path / "nope"], capsys)
    assert rc == 2 and "nope" in err and err.count("\n") == 1
    rc, _, err = run(["export", tmp_path / "nope", "--format", "mcap", "--out", tmp_path / "o"],
                     capsys)
    assert rc == 2 and not (tmp_path / "o").exists()
    src = synthetic(tmp_path / "ds")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "keep.txt").write_text("x")
    rc, _, err = run(["export", src, "--format", "mcap", "--out", foreign], capsys)
    assert rc == 2 and "refusing to replace" in err
    assert [p.name for p in foreign.iterdir()] == ["keep.txt"]
    # a previous export is replaced
    assert run(["export", src, "--format", "mcap", "--out", tmp_path / "e"], capsys)[0] == 0
    assert run(["export", src, "--format", "motive-csv", "--out", tmp_path / "e"], capsys)[0] == 0
    assert sorted(p.suffix for p in (tmp_path / "e").iterdir()) == [".csv"] * 4 + [".json"] * 5
