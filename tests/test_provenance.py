"""Reproducibility facts: every config.json names the software that changes results (and the
commit), and the library's entry points agree with the CLI on their defaults."""

from __future__ import annotations

import inspect
import json
import re
import subprocess
from importlib import metadata
from pathlib import Path

import pytest

from blindsearch.cli import build_parser, main
from blindsearch.control import run_episode
from blindsearch.control.arm import default_arm
from blindsearch.control.rollout import run_rollouts
from blindsearch.env import TableSearchEnv
from blindsearch.provenance import PACKAGES, git_commit, software_versions, stamp

ROOT = Path(__file__).resolve().parents[1]


def test_versions_are_the_installed_ones():
    v = software_versions()
    for name in PACKAGES:
        assert v[name] == metadata.version(name)
    assert {"blindsearch", "python", "mujoco", "numpy", "scipy", "scikit-learn"} <= set(v)


def test_git_commit_matches_git_when_in_a_checkout():
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()
    c = git_commit()
    assert c is not None and re.fullmatch(r"[0-9a-f]{40}(-dirty)?", c) and c.startswith(head)


def test_every_config_is_stamped(tmp_path):
    """Written by the stages' own code paths: ingest (extra_files), export (its own), rollout
    (write_config)."""
    import pandas as pd

    track = tmp_path / "t.csv"
    pd.DataFrame({"t": [0.0, 0.01, 0.02], "x": [0.1] * 3, "y": [0.0] * 3,
                  "z": [0.2] * 3}).to_csv(track, index=False)
    assert main(["ingest", str(track), "--out", str(tmp_path / "ds"), "-q"]) == 0
    assert main(["export", str(tmp_path / "ds"), "--format", "mcap",
                 "--out", str(tmp_path / "ex")]) == 0
    assert main(["rollout", "--controller", "greedy", "--arm", "point", "--runs", "1",
                 "--time-budget", "0.2", "--out", str(tmp_path / "ro")]) == 0
    for cfg in (tmp_path / "ds" / "config.json", tmp_path / "ex" / "config.json",
                tmp_path / "ro" / "config.json"):
        data = json.loads(cfg.read_text())
        assert data["software"] == software_versions(), cfg
        assert data["git_commit"] == git_commit(), cfg
        assert data["blindsearch_version"] == software_versions()["blindsearch"]
    assert list(stamp({"a": 1}))[-1] == "a"


def test_library_and_cli_agree_on_the_arm():
    cli_default = build_parser().parse_args(["rollout", "--out", "x"]).arm or default_arm()
    assert default_arm() == "wam"  # MuJoCo is a dependency
    assert inspect.signature(run_episode).parameters["arm"].default == cli_default
    assert inspect.signature(TableSearchEnv).parameters["arm"].default == cli_default
    assert inspect.signature(run_rollouts).parameters["arm"].default in (None, cli_default)
