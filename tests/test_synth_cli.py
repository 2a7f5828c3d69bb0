"""``blindsearch synth``: the dataset it writes, its exports and their round trips through
the real ingest paths, determinism, and the bad-input contract."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from blindsearch.cli import main
from blindsearch.ingest import read_dataset
from blindsearch.synth.demonstrator import STRATEGIES

SMALL = ["--subjects", "2", "--trials", "2", "--time-limit", "25", "--seed", "4",
         "--workers", "1"]


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "D"
    rc = main(["synth", "--out", str(out), *SMALL, "--format", "motive-csv,mcap", "--quiet"])
    assert rc == 0
    return out


def test_writes_a_dataset_with_ground_truth_columns(dataset):
    ds = read_dataset(dataset)
    assert len(ds) == 4
    meta = ds.episodes
    for col in ("subject", "trial", "start_region", "style", "risk", "turn", "reached",
                "path_length"):
        assert col in meta.columns
    assert list(meta["subject"]) == ["S01", "S01", "S02", "S02"]
    # Regions rotate: subject s, trial j starts in region (s + j) mod 4.
    assert list(meta["start_region"]) == ["front", "left", "left", "right"]
    for i in range(len(ds)):
        f = ds.episode(i)
        for col in ("x", "y", "z", "belief_x", "belief_y", "belief_z", "strategy"):
            assert col in f.columns and f[col].notna().all()
        assert set(f["strategy"]) <= set(STRATEGIES)
        style = json.loads(meta["style"].iloc[i])
        assert style["risk"] == meta["risk"].iloc[i]
        # The path length is that of the true positions at the simulation rate (here
        # every step is recorded).
        p = f[["x", "y", "z"]].to_numpy()
        assert meta["path_length"].iloc[i] == pytest.approx(
            np.linalg.norm(np.diff(p, axis=0), axis=1).sum(), rel=1e-9)
        assert meta["duration"].iloc[i] <= 25.0 + 1e-9
    summary = json.loads((dataset / "synth_summary.json").read_text())
    assert summary["episodes"] == 4
    assert summary["success_rate"] == pytest.approx(meta["reached"].astype(bool).mean())
    assert summary["frames"] == sum(len(ds.episode(i)) for i in range(4))
    config = json.loads((dataset / "config.json").read_text())
    assert config["command"] == "synth" and config["seed"] == 4


def test_trajectory_plot_is_a_png(dataset):
    import matplotlib.image as mpimg

    png = dataset / "trajectories.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpimg.imread(png)
    assert img.shape[0] > 300 and img.shape[1] > 300
    assert img[..., :3].std() > 0.05  # something is drawn


def test_info_describes_it(dataset, capsys):
    rc, out, err = run(["info", dataset], capsys)
    assert rc == 0, err
    assert "4" in out


@pytest.mark.parametrize("fmt,ext", [("motive-csv", "csv"), ("mcap", "mcap")])
def test_exports_round_trip_through_ingest(dataset, tmp_path, capsys, fmt, ext):
    files = sorted((dataset / "export" / fmt).glob(f"*.{ext}"))
    assert len(files) == 4
    rc, out, err = run(["ingest", *files, "--out", tmp_path / "back", "--max-gap", "0"],
                       capsys)
    assert rc == 0, err
    a, b = read_dataset(dataset), read_dataset(tmp_path / "back")
    assert len(b) == len(a) and b.fps == a.fps
    for i in range(len(a)):
        ea, eb = a.episode(i), b.episode(i)
        assert len(ea) == len(eb)
        assert eb["valid"].all()
        err_m = np.abs(ea[["x", "y", "z"]].to_numpy() - eb[["x", "y", "z"]].to_numpy())
        assert err_m.max() <= 1e-6
        assert np.abs(ea["t"].to_numpy() - eb["t"].to_numpy()).max() <= 1e-6
        ma, mb = a.meta(i), b.meta(i)
        assert (ma["subject"], ma["trial"], ma["start_region"], ma["reached"]) == (
            mb["subject"], mb["trial"], mb["start_region"], mb["reached"])


def test_same_seed_same_dataset(dataset, tmp_path):
    again = tmp_path / "again"
    assert main(["synth", "--out", str(again), *SMALL, "--no-plot", "--quiet"]) == 0
    a, b = read_dataset(dataset), read_dataset(again)
    cols = [c for c in a.episodes.columns if c not in ("source_file", "data_file")]
    assert a.episodes[cols].equals(b.episodes[cols])
    for i in range(len(a)):
        assert a.episode(i).equals(b.episode(i))


@pytest.mark.parametrize("extra,expect", [
    (["--subjects", "0"], "--subjects"),
    (["--format", "avi"], "--format"),
    (["--fps", "3"], "--fps"),
    (["--regions", "front,kitchen"], "kitchen"),
    (["--time-limit", "-1"], "--time-limit"),
    (["--scene", "NOPE"], "NOPE"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, extra, expect):
    extra = [str(tmp_path / "missing.toml") if e == "NOPE" else e for e in extra]
    expect = "missing.toml" if expect == "NOPE" else expect
    out = tmp_path / "D"
    rc, _, err = run(["synth", "--out", out, "--subjects", "1", "--trials", "1", *extra],
                     capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert expect in lines[0]
    assert not out.exists()


def test_refuses_to_replace_a_foreign_directory(tmp_path, capsys):
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "chapter1.tex").write_text("precious")
    rc, _, err = run(["synth", "--out", out, "--subjects", "1", "--trials", "1"], capsys)
    assert rc == 2 and "refusing to replace" in err and len(err.strip().splitlines()) == 1
    assert (out / "chapter1.tex").read_text() == "precious"


def test_subprocess_exit_code(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "blindsearch", "synth", "--out",
                           str(tmp_path / "D"), "--fps", "3"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--fps" in proc.stderr
    assert not (tmp_path / "D").exists()
