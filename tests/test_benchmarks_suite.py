"""The benchmark command's bookkeeping (``python -m benchmarks``): every bar has a group
and a row, verdicts follow the bar's direction, the table renders from the results file,
the loop benchmark's trajectory digest tells runs apart. No speed is measured here (speed
lives in benchmarks/, never in tests)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

suite = pytest.importorskip("benchmarks.suite")

REPO = Path(__file__).resolve().parents[1]


def test_every_bar_belongs_to_one_group_or_is_manual():
    owned = [b for g in suite.GROUPS for b in suite.bars_of(g)]
    assert len(owned) == len(set(owned))
    assert set(owned) | suite.MANUAL == set(suite.BARS)
    assert not set(owned) & suite.MANUAL


def test_verdicts_follow_the_bars_direction():
    at_least = suite.Bar("a", "1", "x", ">=", 2.0, "x")
    at_most = suite.Bar("b", "1", "x", "<=", 2.0, "x")
    reported = suite.Bar("c", "1", "x")
    assert at_least.met(2.0) and not at_least.met(1.99)
    assert at_most.met(2.0) and not at_most.met(2.01)
    assert reported.met(5.0) is None and at_least.met(float("nan")) is None
    assert at_least.target == ">= 2x" and reported.target == "reported"


def test_growth_exponent_recovers_a_power_law():
    sizes = [100, 300, 1000, 3000]
    assert suite.growth_exponent(sizes, [3e-6 * n ** 1.5 for n in sizes]) == \
        pytest.approx(1.5, abs=1e-9)


def test_a_quick_run_is_kept_apart_and_not_judged(tmp_path):
    results = {"bars": {}}
    m = suite.Measured(1.0, "1.0 s", "tiny", judged=False)
    suite.record(results, "demo", True, {"demo_3min": m}, 1.0, (0.0, 0.0))
    entry = results["bars"]["demo_3min"]
    assert set(entry) == {"quick"} and entry["quick"]["met"] is None
    suite.record(results, "demo", False, {"demo_3min": suite.Measured(200.0, "200 s", "x")},
                 1.0, (0.0, 0.0))
    assert results["bars"]["demo_3min"]["full"]["met"] is False
    text = suite.render(results)
    row = next(line for line in text.splitlines() if "200 s" in line)
    assert "**not met**" in row and "(quick)" not in row


def test_the_committed_table_renders_one_row_per_bar(tmp_path):
    out = tmp_path / "RESULTS.md"
    p = subprocess.run([sys.executable, "-m", "benchmarks", "--render", "--markdown", str(out),
                        "--results", str(REPO / "benchmarks" / "results.json")], cwd=REPO,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    rows = [line for line in out.read_text().splitlines()
            if line.startswith("| ") and not line.startswith("| bar ")
            and not line.startswith("| group ") and "|---" not in line]
    table = rows[:len(suite.BARS)]
    assert len(table) == len(suite.BARS)
    results = json.loads((REPO / "benchmarks" / "results.json").read_text())
    assert set(results["bars"]) <= set(suite.BARS)


def test_an_unknown_group_is_bad_input():
    p = subprocess.run([sys.executable, "-m", "benchmarks", "--only", "nope"], cwd=REPO,
                       capture_output=True, text=True)
    assert p.returncode == 2 and "unknown group 'nope'" in p.stderr


def test_an_unknown_baseline_is_bad_input():
    p = subprocess.run([sys.executable, "-m", "benchmarks", "--only", "fit", "--baseline",
                        "no-such-commit"], cwd=REPO, capture_output=True, text=True)
    assert p.returncode == 2 and "no commit 'no-such-commit'" in p.stderr


def test_the_baseline_runs_from_its_own_worktree_and_alternates(monkeypatch):
    if not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    with suite.baseline_tree("HEAD") as (tree, sha):
        assert (tree / "blindsearch" / "__init__.py").is_file() and len(sha) == 7
        # the same script on the baseline's package: it imports from the worktree
        code = "import blindsearch; print(blindsearch.__file__)"
        out = subprocess.run([sys.executable, "-c", code], cwd=tree,
                             env={**suite._env(), "PYTHONPATH": str(tree)},
                             capture_output=True, text=True).stdout
        assert Path(out.strip()).resolve().is_relative_to(tree.resolve())
        monkeypatch.setattr(suite, "BASELINE", (tree, sha))
        calls = []
        ours, base = suite._alternate(2, lambda t: calls.append(t) or len(calls))
        assert calls == [None, tree, tree, None]  # alternated, the order swapped each round
        assert ours == [1, 4] and base == [2, 3]
        m = suite._vs_baseline([2.0, 2.0], [3.0, 3.0], "s", "what")
        assert m.value == pytest.approx(1.5) and sha in m.shown
    assert not tree.exists()


def test_the_loop_digest_reproduces_a_run_and_tells_two_apart():
    """loop_vs_baseline's "trajectories identical" compares these digests."""
    b = pytest.importorskip("benchmarks.bench_loop")
    from blindsearch.control import make_controller
    from blindsearch.scene import Scene

    scene = Scene.default()

    def digest(seed: int) -> str:
        c = make_controller("greedy", scene=scene)
        return b.one_run(c, scene, "front", seed, 200, 2, 0.3, "wam")["digest"]

    first = digest(0)
    assert digest(0) == first and digest(1) != first
