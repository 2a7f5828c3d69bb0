"""Shared helpers of the viz tests: the rerun CLI, run without an analytics prompt.

The CLI asks about analytics on its first run and writes under ``~/.config/rerun``; the
fixture points HOME / XDG_CONFIG_HOME at a temporary directory, disables analytics there
(``rerun analytics disable``) and sets ``RERUN_ANALYTICS=0``, so nothing prompts and
nothing is written outside the test's temporary files.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest


def _find_rerun() -> list[str] | None:
    exe = Path(sys.executable).with_name("rerun")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("rerun")
    return [found] if found else None


@pytest.fixture(scope="session")
def rerun_cli(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[str], dict] | None:
    """(command, environment) of the rerun CLI, or None when the binary is absent."""
    os.environ["RERUN_ANALYTICS"] = "0"
    cmd = _find_rerun()
    if cmd is None:
        return None
    home = tmp_path_factory.mktemp("rerun_home")
    env = {**os.environ, "HOME": str(home), "XDG_CONFIG_HOME": str(home / ".config"),
           "RERUN_ANALYTICS": "0"}
    r = subprocess.run([*cmd, "analytics", "disable"], capture_output=True, text=True,
                       env=env, timeout=60)
    if r.returncode != 0 and "not found" in (r.stderr or "").lower():
        return None
    return cmd, env


def assert_verified(rerun_cli: tuple[list[str], dict] | None, path: Path) -> None:
    """``rerun rrd verify`` accepts ``path`` (skipped only when the rerun binary is absent)."""
    if rerun_cli is None:
        pytest.skip("the rerun binary is not installed")
    cmd, env = rerun_cli
    r = subprocess.run([*cmd, "rrd", "verify", str(path)], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "without error" in r.stdout + r.stderr


def assert_blueprint_shows(blueprint, summary) -> None:
    """Every view of ``blueprint`` has at least one entity of the recording under its origin."""
    from blindsearch.viz.blueprints import view_origins

    origins = view_origins(blueprint)
    assert len(origins) >= 4
    for o in origins:
        o = "/" + o.strip("/")
        assert any(e == o or e.startswith(o + "/") for e in summary.entities), o
