"""``blindsearch demo`` end to end, at a tiny size (the full demo is minutes, not a test)."""

from __future__ import annotations

import json
import os

import numpy as np
import pandas as pd
import pytest

from blindsearch.demo import (
    DEMO_CONTROLLERS,
    DemoSettings,
    format_outputs,
    run_demo,
)
from blindsearch.evaluate.report import summary_text
from blindsearch.scene import Scene
from blindsearch.viz.recording import read_summary

try:
    from viz_helpers import assert_verified, rerun_cli  # noqa: F401
except ImportError:  # tests/ as a package
    from tests.viz_helpers import assert_verified, rerun_cli  # noqa: F401

REF = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "reference-models",
                   "chambrier2013", "model_full")


def test_demo_pipeline_tiny(tmp_path, rerun_cli, capfd):
    tiny = DemoSettings(subjects=2, trials=2, particles=60, k_max=3, runs=2,
                        time_budget=1.5, belief_every=4, record_particles=40)
    ref = REF if os.path.isdir(REF) else None
    lines: list[str] = []
    out = tmp_path / "demo"
    report = run_demo(out, settings=tiny, workers=1, arm="point", reference_model=ref,
                      seed=3, log=lines.append)
    # Not a terminal (pytest captures stderr): no progress bar, and the progress lines went
    # to the given log, so nothing reached stderr at all.
    err = capfd.readouterr().err
    assert "\r" not in err and "it/s" not in err, err[-500:]
    dirs = list(DEMO_CONTROLLERS) + (["gmr-reference"] if ref else [])
    # the evaluation: every controller from the same starts uniform over the table
    assert list(report["comparison"]) == dirs
    assert all(c["runs"] == 2 for c in report["comparison"].values())
    above = Scene.default().start_region("above")
    assert above.contains(np.asarray(report["starts"])).all()
    assert report["config"]["region_runs"] == report["config"]["teleport_runs"] == 0
    for sub in ("dataset/meta/info.json", "triples.parquet", "model/model.json",
                "evaluation/report.json", "evaluation/report.md", "config.json"):
        assert (out / sub).exists(), sub
    assert json.loads((out / "evaluation" / "report.json").read_text())["starts"] == \
        report["starts"]
    for c in dirs:  # one full rollout each, from the evaluation's first start
        s = pd.read_parquet(out / "rollouts" / c / "summary.parquet")
        assert len(s) == 1
        np.testing.assert_allclose(s[["start_x", "start_y", "start_z"]].to_numpy()[0],
                                   report["starts"][0])
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["settings"]["subjects"] == 2 and cfg["seed"] == 3
    assert cfg["policy_components"] >= 1
    text = summary_text(report)
    assert text.startswith("Every controller from the same 2 starts")
    assert all(f"| {c} |" in text for c in dirs)
    assert "underpowered" in text  # 2 runs tell nothing apart, and it says so
    assert [line[:5] for line in lines if line.startswith("[")] == \
        ["[1/5]", "[2/5]", "[3/5]", "[4/5]", "[5/5]"]
    # nothing half-written beside the output
    assert [p.name for p in tmp_path.iterdir()] == ["demo"]

    # The recordings: one per view, listed in config.json and the report.
    expected_rrd = (["viz/dataset.rrd", "viz/model.rrd"]
                    + [f"viz/rollout_{d}.rrd" for d in dirs] + ["viz/evaluation.rrd"])
    assert cfg["recordings"] == expected_rrd == report["demo"]["recordings"]
    listing = format_outputs(out, cfg["recordings"], 1.0)
    for r in expected_rrd:
        assert f"rerun {out / r}" in listing
        assert (out / r).is_file(), r
    for r in expected_rrd[:-1]:
        assert (out / r).with_suffix(".png").is_file(), r
    s = read_summary(out / "viz" / "evaluation.rrd")
    assert sum(e.startswith("/world/comparison/") and e.endswith("/start")
               for e in s.entities) == 2 * len(dirs)

    # Read back: the dataset view of episode 0 with its belief re-run ...
    length = int(pd.read_parquet(out / "dataset" / "meta" / "episodes.parquet")
                 .set_index("episode_index").loc[0, "length"])
    s = read_summary(out / "viz" / "dataset.rrd")
    for ent in ("/world/hand", "/world/belief/x_hat", "/world/belief/particles",
                "/world/belief/gmm", "/plots/belief/entropy/U"):
        assert s.rows[ent] == length, ent
    assert {"/world/scene/table", "/world/scene/goal"} <= s.entities
    # ... the model view ...
    s = read_summary(out / "viz" / "model.rrd")
    assert {"/world/model/components", "/world/model/modes"} <= s.entities
    # ... and run 0 of each controller, with the particles the rollout kept and the modes of
    # the model that run used (none for the controllers without a policy).
    for d in dirs:
        tr = pd.read_parquet(out / "rollouts" / d / "run_000" / "trajectory.parquet")
        s = read_summary(out / "viz" / f"rollout_{d}.rrd")
        assert s.rows["/world/tip"] == s.rows["/plots/belief/entropy/U"] == len(tr), d
        clouds = s.rows["/world/belief/particles"]
        assert clouds >= 1
        assert s.instances[("/world/belief/particles", "Points3D:positions")] == 40 * clouds
        no_policy = d in ("greedy", "infogain", "coastal")
        assert ("/world/policy/modes" in s.entities) == (not no_policy), d
    for r in expected_rrd:
        assert_verified(rerun_cli, out / r)
    # A view made later, from the renamed output, still finds the model the rollout used
    # (its config.json names the path inside the temporary build directory).
    from blindsearch.viz import record_rollout

    record_rollout(out / "rollouts" / "gmr", tmp_path / "later.rrd", run=0)
    assert "/world/policy/modes" in read_summary(tmp_path / "later.rrd").entities


def test_demo_no_recordings_flag(monkeypatch, tmp_path, capsys):
    """``--no-recordings`` reaches run_demo; the listing then says there are none."""
    import blindsearch.demo as demo
    from blindsearch.cli import main

    seen = {}

    def fake(out, **kw):
        seen.update(kw)
        return {"config": {"runs": 1, "arm": "point"}, "comparison": {},
                "thesis_uniform": {}, "pairs": [], "findings": [],
                "demo": {"recordings": []}}

    monkeypatch.setattr(demo, "run_demo", fake)
    assert main(["demo", "--out", str(tmp_path / "d"), "--no-recordings"]) == 0
    assert seen["recordings"] is False
    printed = capsys.readouterr().out
    assert "--no-recordings" in printed and "rerun " not in printed
    assert main(["demo", "--out", str(tmp_path / "d")]) == 0
    assert seen["recordings"] is True


def test_demo_rejects_a_bad_reference_folder(tmp_path):
    from blindsearch.cli import main

    assert main(["demo", "--out", str(tmp_path / "d"), "--reference-model",
                 str(tmp_path)]) == 2
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("argv", [["demo", "--help"]])
def test_demo_is_a_subcommand(argv, capsys):
    from blindsearch.cli import main

    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 0
    assert "--reference-model" in capsys.readouterr().out
