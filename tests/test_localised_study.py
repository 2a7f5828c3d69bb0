"""benchmarks/localised_study.py: its starts, and one small paired run end to end."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from blindsearch.scene import Scene

study = pytest.importorskip("benchmarks.localised_study")
ROOT = Path(__file__).resolve().parents[1]


def test_starts_are_over_the_table_top_inside_the_inset_and_reproducible():
    scene = Scene.default()
    s = study.table_starts(scene, 500, seed=3, inset=0.02, height=0.01)
    t = scene.table
    assert s.shape == (500, 3)
    assert np.all(np.abs(s[:, 0] - t.center[0]) <= t.half[0] - 0.02)
    assert np.all(np.abs(s[:, 1] - t.center[1]) <= t.half[1] - 0.02)
    np.testing.assert_allclose(s[:, 2], scene.table_top + 0.01)
    # uniform: each half of the top gets about half the starts (binomial, 4.5 sigma)
    assert abs(int(np.sum(s[:, 0] > t.center[0])) - 250) < 4.5 * np.sqrt(125)
    np.testing.assert_array_equal(s, study.table_starts(scene, 500, seed=3))
    assert not np.array_equal(s, study.table_starts(scene, 500, seed=4))
    np.testing.assert_array_equal(s[:20], study.table_starts(scene, 20, seed=3))


def test_a_small_study_runs_every_model_from_the_same_starts(tmp_path):
    model = ROOT / "data" / "policy_model"
    out = tmp_path / "study"
    cmd = [sys.executable, str(ROOT / "benchmarks" / "localised_study.py"), str(model),
           str(model), "--settle-steps", "0,3", "--runs", "2", "--budget", "1",
           "--workers", "1", "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert res.returncode == 0, res.stderr
    d = json.loads((out / "study.json").read_text())
    assert d["config"]["settle_steps"] == [0, 3] and d["config"]["runs"] == 2
    assert [len(r) for r in d["runs"]] == [2, 2]
    for a, b in zip(d["runs"][0], d["runs"][1], strict=True):
        assert a["start"] == b["start"] and a["run"] == b["run"]
    assert [s["runs"] for s in d["summary"]] == [2, 2]
    assert d["summary"][1]["against_first"]["runs"] == 2
    assert all(r["time"] <= 1.0 + 0.011 for rs in d["runs"] for r in rs)
    rows = [line for line in res.stdout.splitlines() if line.startswith(f"| {model} |")]
    assert len(rows) == 2
