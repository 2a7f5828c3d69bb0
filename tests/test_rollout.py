"""Rollout directories: layout, determinism independent of workers, the CLI's errors."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pandas as pd
import pytest

from blindsearch.cli import main
from blindsearch.control.rollout import aggregate, run_rollouts, run_starts
from blindsearch.scene import Scene

SCENE = Scene.default()
FAST = {"n_particles": 60, "time_budget": 1.5}


def test_rollout_directory_layout_and_contents(tmp_path):
    out = tmp_path / "ro"
    table = run_rollouts(None, "greedy", 3, out, seed=5, arm="point", episode=FAST)
    assert len(table) == 3
    for i in range(3):
        d = out / f"run_{i:03d}"
        traj = pd.read_parquet(d / "trajectory.parquet")
        summ = json.loads((d / "summary.json").read_text())
        assert summ["run"] == i
        assert len(traj) == summ["steps"] == 150
        assert summ["path_length"] == pytest.approx(table["path_length"].iloc[i])
    # the scene's regions in turn
    assert list(table["start_region"]) == [r.name for r in SCENE.start_regions[:3]]
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["controller"] == "greedy" and cfg["seed"] == 5 and cfg["runs"] == 3
    assert cfg["episode"]["n_particles"] == 60
    assert (out / "trajectories.png").stat().st_size > 1000
    pd.testing.assert_frame_equal(pd.read_parquet(out / "summary.parquet"), table)
    # nothing left behind beside the output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ro"]


def test_the_rollout_config_says_which_filter_ran(tmp_path):
    # The settled regeneration is the default (3) and is written even then, so a rollout's
    # record names its filter whatever the default of the code that reads it.
    for argv, want in (([], 3), (["--settle-steps", "0"], 0)):
        out = tmp_path / f"s{want}"
        assert main(["rollout", "--controller", "greedy", "--arm", "point", "--runs", "1",
                     "--time-budget", "0.2", "--particles", "60", "--out", str(out),
                     *argv]) == 0
        cfg = json.loads((out / "config.json").read_text())
        assert cfg["episode"]["tracker_params"]["settle_steps"] == want


def test_the_synthetic_demonstrator_keeps_its_own_filter():
    # The demonstrator's belief is a model of a person's, not the reconstruction's
    # inference: the settled default does not reach it unless asked for.
    from blindsearch.synth.belief import OwnBelief

    region = SCENE.start_regions[0]
    b = OwnBelief(SCENE, region.box, np.random.default_rng(0))
    assert b._pf.settle_steps == 0
    b = OwnBelief(SCENE, region.box, np.random.default_rng(0),
                        filter_params={"settle_steps": 3})
    assert b._pf.settle_steps == 3


def test_runs_do_not_depend_on_the_number_of_workers(tmp_path):
    a = run_rollouts(None, "greedy", 2, tmp_path / "a", seed=9, workers=1, arm="point",
                     episode=FAST)
    b = run_rollouts(None, "greedy", 2, tmp_path / "b", seed=9, workers=2, arm="point",
                     episode=FAST)
    cols = ["start_x", "start_y", "start_z", "path_length", "final_error", "end_x"]
    np.testing.assert_array_equal(a[cols].to_numpy(), b[cols].to_numpy())
    c = run_rollouts(None, "greedy", 2, tmp_path / "c", seed=10, workers=1, arm="point",
                     episode=FAST)
    assert not np.array_equal(a[cols].to_numpy(), c[cols].to_numpy())


def test_starts_and_aggregate():
    assert run_starts(SCENE, 2, start=(0.0, 0.0, 0.1)) == [[0.0, 0.0, 0.1]] * 2
    assert run_starts(SCENE, 2, start_region="left") == ["left", "left"]
    df = pd.DataFrame({"controller": ["g"] * 4, "reached": [True, False, True, True],
                       "path_length": [1.0, 9.0, 3.0, 2.0], "time": [10.0, 99.0, 30.0, 20.0],
                       "n_switches": [0, 1, 2, 3]})
    agg = aggregate(df)
    assert agg["success"].iloc[0] == 0.75
    assert agg["median_path_m"].iloc[0] == 2.0  # median of the successful runs only
    assert agg["median_time_s"].iloc[0] == 20.0


def test_cli_rollout_runs_and_rejects_bad_input(tmp_path, capsys):
    out = tmp_path / "cli"
    rc = main(["rollout", "--controller", "greedy", "--runs", "1", "--out", str(out),
               "--arm", "point", "--particles", "50", "--time-budget", "0.5",
               "--start", "0,0,0.1"])
    assert rc == 0
    assert (out / "run_000" / "summary.json").exists()
    capsys.readouterr()
    # a learned controller without a model
    assert main(["rollout", "--controller", "gmr", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "needs a MODEL" in err and len(err.strip().splitlines()) == 1
    # a start inside the table
    assert main(["rollout", "--controller", "greedy", "--out", str(tmp_path / "y"),
                 "--start", "0,0,0"]) == 2
    # a model path that does not exist
    assert main(["rollout", str(tmp_path / "nope"), "--out", str(tmp_path / "z")]) == 2
    # the jump trigger's factor: 0 (off) or above 1
    capsys.readouterr()
    assert main(["rollout", "--controller", "greedy", "--out", str(tmp_path / "j"),
                 "--jump-bayes-factor", "0.5"]) == 2
    assert "--jump-bayes-factor" in capsys.readouterr().err
    assert main(["rollout", "--controller", "greedy", "--out", str(tmp_path / "s"),
                 "--settle-steps", "-2"]) == 2
    assert "--settle-steps" in capsys.readouterr().err
    # --u-floor: auto, none or a number in [0, 1]; anything else is bad input (exit 2)
    for bad in ("1.5", "max"):
        with pytest.raises(SystemExit) as e:
            main(["rollout", "--controller", "greedy", "--out", str(tmp_path / "w"),
                  "--u-floor", bad])
        assert e.value.code == 2
        assert "--u-floor" in capsys.readouterr().err
    for name in ("x", "y", "z", "w"):
        assert not (tmp_path / name).exists()


def test_unit_or_keyword():
    from blindsearch.argtypes import unit_or_keyword

    assert unit_or_keyword("0.25") == 0.25 and unit_or_keyword("none") is None
    assert unit_or_keyword("Auto", ("auto", "none")) == "auto"
    for bad in ("-0.1", "1.01", "auto", "nan"):
        with pytest.raises(argparse.ArgumentTypeError):
            unit_or_keyword(bad)


def test_failure_breakdown_counts_failed_runs_only():
    from blindsearch.control.rollout import failure_breakdown

    df = pd.DataFrame({"reached": [True, False, False, False],
                       "start_region": ["a", "a", "a", "b"],
                       "failure": [None, "stuck", "stuck", "belief lost"],
                       "end_place": ["goal", "edge", "edge", "off-table"],
                       "lost_place": [None, None, None, "edge"]})
    fb = failure_breakdown(df)
    assert fb["runs"].sum() == 3
    row = fb[(fb["start_region"] == "a") & (fb["failure"] == "stuck")]
    assert int(row["runs"].iloc[0]) == 2 and row["end_place"].iloc[0] == "edge"
