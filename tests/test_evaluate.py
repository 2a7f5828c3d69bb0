"""``blindsearch evaluate``: the report's structure and invariants, the Dask backend against
the local one, resuming after SIGKILL, bad input; and the coastal baseline's phases."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from blindsearch.cli import main
from blindsearch.control import make_controller
from blindsearch.evaluate import EvaluationConfig, RunStore, build_tasks, evaluate, run_task
from blindsearch.evaluate.runner import TIMING_FIELDS
from blindsearch.scene import Scene

MODEL = Path(__file__).resolve().parents[1] / "data" / "policy_model"
SCENE = Scene.default()
# Tiny: 2 controllers x 3 uniform starts, 1 start a region, 2 ablation runs x 5, 1 random
# teleport; 3 simulated seconds on the point probe, 100 particles.
TINY = EvaluationConfig(controllers=("gmr", "greedy"), runs=3, region_runs=1, ablation_runs=2,
                        teleport_runs=0, random_places=1, teleport_at=1.0, arm="point",
                        seed=4, time_budget=3.0, n_particles=100)
TINY_ARGS = ["--controllers", "gmr,greedy", "--runs", "3", "--region-runs", "1",
             "--ablation-runs", "2", "--teleport-runs", "0", "--random-places", "1",
             "--teleport-at", "1", "--arm", "point", "--seed", "4", "--time-budget", "3",
             "--particles", "100"]


def _comparable(report: dict) -> dict:
    """The report without its ``run`` block (wall time, workers, date) and model path."""
    out = {k: v for k, v in report.items() if k not in ("run", "model")}
    out["model"] = {k: v for k, v in report["model"].items() if k != "path"}
    return out


def _record(rec: dict) -> dict:
    return {k: v for k, v in rec.items() if k not in TIMING_FIELDS}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval") / "tiny"
    report = evaluate(MODEL, out, TINY, workers=2, show_progress=False, command="tiny")
    return out, report


def test_the_config_via_the_cli_is_the_tiny_one():
    from blindsearch.cli import build_parser
    from blindsearch.evaluate.commands import run_evaluate  # noqa: F401 - registered

    args = build_parser().parse_args(["evaluate", str(MODEL), "--out", "x", *TINY_ARGS])
    assert args.controllers == "gmr,greedy" and args.runs == 3 and args.arm == "point"


def test_tasks_are_paired_and_unique():
    tasks = build_tasks(TINY)
    ids = [t["id"] for t in tasks]
    assert len(ids) == len(set(ids))
    comp = [t for t in tasks if t["experiment"] == "comparison"]
    by = {c: [t for t in comp if t["config"] == c] for c in TINY.controllers}
    # the same starts and the same random streams, run i of every controller
    assert [t["start"] for t in by["gmr"]] == [t["start"] for t in by["greedy"]]
    assert [t["seed"] for t in by["gmr"]] == [t["seed"] for t in by["greedy"]]
    assert len({tuple(t["start"]) for t in by["gmr"]}) == TINY.runs
    abl = [t for t in tasks if t["experiment"] == "ablations"]
    assert len(abl) == 5 * TINY.ablation_runs  # 4 reflexes off in turn + none
    assert {tuple(t["seed"]) for t in abl} == {tuple(t["seed"]) for t in by["gmr"][:2]}
    # the greedy baseline gets every reflex the learned policy gets (fair, the default)
    assert by["greedy"][0]["reflexes"] == by["gmr"][0]["reflexes"] != []
    paper = build_tasks(replace(TINY, reflexes="default"))
    assert [t for t in paper if t["config"] == "greedy"][0]["reflexes"] == []
    tel = [t for t in tasks if t["experiment"] == "teleport"]
    assert len(tel) == 1 and tel[0]["place"] == "random" and tel[0]["init"] == "perfect"
    # the robot's initial belief is its start region (uniform starts: the above region)
    assert {t["init"] for t in comp} == {"above"}
    assert all(t["init"] == t["start_label"] for t in tasks if t["experiment"] == "regions")
    above = SCENE.start_region("above")
    assert above.contains(np.asarray([t["start"] for t in comp])).all()
    # the authors' model runs as one more configuration of the learned controller
    ref = [t for t in build_tasks(replace(TINY, reference=True))
           if t["config"] == "gmr-reference"]
    assert {t["experiment"] for t in ref} == {"comparison", "regions"}
    assert {(t["controller"], t["model"]) for t in ref} == {("gmr", "reference")}
    # the whole plan is a function of the configuration
    assert build_tasks(TINY) == tasks
    assert build_tasks(replace(TINY, seed=5)) != tasks


def test_report_structure_and_invariants(tiny):
    out, rep = tiny
    on_disk = json.loads((out / "report.json").read_text())
    assert _comparable(on_disk) == _comparable(json.loads(json.dumps(rep)))
    assert (out / "report.md").read_text().startswith("# Evaluation")
    for png in ("distance.png", "uncertainty.png", "trajectories.png", "teleport.png"):
        assert (out / png).stat().st_size > 1000, png
    assert set(rep["comparison"]) == {"gmr", "greedy"}
    assert len(rep["starts"]) == TINY.runs and all(len(s) == 3 for s in rep["starts"])
    recs = RunStore(out).records(build_tasks(TINY))
    for c, s in rep["comparison"].items():
        mine = [r for r in recs if r["experiment"] == "comparison" and r["config"] == c]
        assert [r["start"] for r in mine] == rep["starts"]  # paired
        assert s["runs"] == TINY.runs and 0 <= s["reached"] <= s["runs"]
        assert s["reached"] == sum(r["reached"] for r in mine)
        lo, hi = s["success_ci95"]
        assert 0 <= lo <= s["reached"] / s["runs"] <= hi <= 1
        assert sum(s["failures"].values()) == s["runs"] - s["reached"]
    for reg, d in rep["regions"].items():
        assert reg in {r.name for r in SCENE.start_regions}
        assert all(v["runs"] == TINY.region_runs for v in d.values())
    assert len(rep["ablations"]) == 5
    for s in rep["ablations"].values():
        lo, hi = s["against_gmr"]["difference_ci"]
        assert -1 <= lo <= s["against_gmr"]["difference"] <= hi <= 1
    t = rep["teleport"]["all"]
    assert t["runs"] == 1 and 0 <= t["found"] <= 1 and 0 <= t["recovered"] <= 1
    lo, hi = t["found_ci95"]
    assert 0 <= lo <= hi <= 1
    for f in rep["findings"]:
        assert set(f) == {"claim", "reproduced", "evidence"}
        assert f["reproduced"] in (True, False, None) and f["evidence"]
    assert "mujoco" in rep["versions"] and "numpy" in rep["versions"]
    for u in rep["u_over_time"].values():
        assert len(u["t"]) == len(u["median"]) == len(u["n"])
        assert u["n"][0] == TINY.runs  # every run is running at t = 0
    assert rep["run"]["runs"] == rep["run"]["runs_this_time"] == len(recs)


def test_an_existing_evaluation_is_refused_without_resume_and_completed_with_it(tiny, capsys):
    out, rep = tiny
    assert main(["evaluate", str(MODEL), "--out", str(out), *TINY_ARGS]) == 2
    assert "--resume" in capsys.readouterr().err
    # a different configuration is refused on resume, naming what differs
    bad = [*TINY_ARGS[:-1], "101"]
    assert main(["evaluate", str(MODEL), "--out", str(out), *bad, "--resume"]) == 2
    assert "n_particles" in capsys.readouterr().err


def test_dask_cluster_gives_the_local_runs(tiny, tmp_path):
    distributed = pytest.importorskip("distributed")
    out, _ = tiny
    tasks = build_tasks(TINY)
    local = RunStore(out)
    pick = [t for t in tasks if t["experiment"] in ("comparison", "teleport")][::2]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        cfg = replace(TINY)
        from blindsearch.parallel import iter_tasks

        shared = {"config": cfg.to_dict(), "models": {"model": str(MODEL.resolve()),
                                                      "reference": None}}
        got = dict(iter_tasks(run_task, [(t, shared) for t in pick],
                              cluster=cluster.scheduler_address))
    assert len(got) == len(pick)
    for i, t in enumerate(pick):
        assert _record(got[i]) == _record(local.get(t["id"])), t["id"]


def test_sigkill_midway_then_resume_gives_the_same_report(tiny, tmp_path):
    _, ref = tiny
    out = tmp_path / "killed"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-m", "blindsearch", "evaluate", str(MODEL), "--out", str(out),
           *TINY_ARGS, "--workers", "2"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    n_tasks = len(build_tasks(TINY))
    deadline = time.time() + 300
    done = 0
    while time.time() < deadline and proc.poll() is None:
        done = len(list((out / "runs").glob("*/*/*.json"))) if (out / "runs").exists() else 0
        if done >= 3:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the evaluation ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(list((out / "runs").glob("*/*/*.json")))
    assert 3 <= done < n_tasks and not (out / "report.json").exists()
    rc = main(["evaluate", str(MODEL), "--out", str(out), *TINY_ARGS, "--resume",
               "--workers", "2"])
    assert rc == 0
    resumed = json.loads((out / "report.json").read_text())
    assert resumed["run"]["resumed"] and resumed["run"]["runs_this_time"] < n_tasks
    assert _comparable(resumed) == _comparable(json.loads(json.dumps(ref)))
    assert (out / "evaluation.rrd").stat().st_size > 1000


@pytest.mark.parametrize("argv, text", [
    (["--controllers", "gmr,nope"], "unknown controller"),
    (["--runs", "0"], "--runs"),
    (["--teleport-at", "500"], "--teleport-at"),
    (["--jump-bayes-factor", "0.5"], "--jump-bayes-factor"),
    (["--settle-steps", "-1"], "--settle-steps"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, text):
    rc = main(["evaluate", str(MODEL), "--out", str(tmp_path / "e"), *argv])
    err = capsys.readouterr().err
    assert rc == 2 and text in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "e").exists()


def test_an_unreachable_cluster_is_bad_input_and_writes_nothing(tmp_path, capsys):
    pytest.importorskip("distributed")
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rc = main(["evaluate", str(MODEL), "--out", str(tmp_path / "e"), *TINY_ARGS,
               "--cluster", f"tcp://127.0.0.1:{port}"])
    assert rc == 2 and "cannot reach the Dask scheduler" in capsys.readouterr().err
    assert not (tmp_path / "e").exists()


def test_a_missing_model_is_bad_input(tmp_path, capsys):
    assert main(["evaluate", str(tmp_path / "none"), "--out", str(tmp_path / "e")]) == 2
    assert "no such model" in capsys.readouterr().err
    assert main(["evaluate", str(MODEL), "--out", str(tmp_path / "e"), "--reference-model",
                 str(tmp_path / "none")]) == 2
    assert "--reference-model" in capsys.readouterr().err
    assert not (tmp_path / "e").exists()


# ------------------------------------------------------------------------ coastal
def _dir(ctrl, x):
    d = ctrl.direction(SimpleNamespace(x_hat=np.asarray(x, float)), np.zeros(3))
    return d / np.linalg.norm(d)


def test_coastal_goes_down_then_to_the_nearest_edge_then_round_to_the_goal_corner():
    c = make_controller("coastal", scene=SCENE, reflexes="none")
    c.reset(np.random.default_rng(0))
    top = SCENE.table_top
    assert np.allclose(c.corner, [0.247, 0.347])  # the table corner nearest the goal
    # in the air over the table: straight down
    assert np.allclose(_dir(c, [0.0, 0.0, 0.15]), [0, 0, -1]) and c.phase == "down"
    # on the top, nearer the -x edge than any other: towards it, pressing down
    d = _dir(c, [-0.2, 0.0, top + 0.005])
    assert c.phase == "to edge" and d[0] < -0.9 and d[2] < 0 and abs(d[1]) < 1e-9
    # on the -x edge at y = 0: the shorter way to (+x, +y) is +y along it
    d = _dir(c, [-0.247, 0.0, top + 0.005])
    assert c.phase == "along" and d[1] > 0.9 and abs(d[0]) < 0.1
    # on the -y edge at x = +0.2: +x then +y (0.74 m) is shorter than round by -x (1.6 m)
    d = _dir(c, [0.2, -0.347, top + 0.005])
    assert d[0] > 0.9
    # at the corner: straight to the goal, and it keeps going there
    d = _dir(c, [0.24, 0.34, top + 0.005])
    g = SCENE.goal_center - np.array([0.24, 0.34, top + 0.005])
    assert c.phase == "in" and np.allclose(d, g / np.linalg.norm(g))
    _dir(c, [0.2, 0.25, top + 0.005])
    assert c.phase == "in"
    # beside the table, below its top: back up onto it
    d = _dir(c, [0.35, 0.0, -0.03])
    assert c.phase == "down" and d[0] < 0 and d[2] > 0


def test_coastal_rejects_bad_parameters():
    from blindsearch.errors import BadInput

    with pytest.raises(BadInput, match="inset"):
        make_controller("coastal", scene=SCENE, inset=0.0)


# ------------------------------------------------------------------- findings logic
def _synthetic(config: str, i: int, reached: bool, distance: float, u: float) -> dict:
    return {"id": f"comparison/{config}/{i:04d}", "experiment": "comparison",
            "config": config, "index": i, "controller": config, "reflexes": [],
            "start": [0.0, 0.0, 0.15], "start_label": "uniform", "place": None,
            "reached": reached, "time": 10.0 * distance, "distance": distance,
            "final_error": 0.0, "localised_at": None, "failure": None if reached else "stuck",
            "lost_place": None, "end_place": "goal", "end": [0, 0, 0], "n_switches": 0,
            "reflex_starts": {}, "teleported_at": None, "recovered": None,
            "relocalised_after": None, "u": [u] * 21, "path": [[0, 0, 0]], "wall_time": 1.0}


def _report(n: int, greedy_longer: bool) -> dict:
    from blindsearch.evaluate.report import build_report

    cfg = replace(TINY, controllers=("gmr", "greedy", "hybrid"), runs=n, ablation_runs=0,
                  random_places=0)
    rng = np.random.default_rng(0)
    recs = []
    for i in range(n):
        base = rng.uniform(0.8, 1.2)
        g = base + (0.5 if greedy_longer else -0.5)
        recs += [_synthetic("gmr", i, True, base, -10.0 - rng.uniform()),
                 _synthetic("hybrid", i, True, base - 0.1, -10.5 - rng.uniform()),
                 _synthetic("greedy", i, True, g, -6.0 - rng.uniform())]
    return build_report(cfg, recs, {"path": "m"}, {}), recs


def test_findings_follow_the_paired_tests():
    claims = {f["claim"].split(" (")[0]: f for f in _report(10, True)[0]["findings"]}
    assert claims["Greedy travels the longest from uniform starts"]["reproduced"] is True
    assert claims["The hybrid travels the shortest"]["reproduced"] is True
    assert claims["The learned policy and the hybrid reduce the uncertainty U faster "
                  "than greedy"]["reproduced"] is True
    assert claims["Every teleport recovered"]["reproduced"] is None  # none were run
    claims = {f["claim"].split(" (")[0]: f for f in _report(10, False)[0]["findings"]}
    assert claims["Greedy travels the longest from uniform starts"]["reproduced"] is False
    assert claims["The hybrid travels the shortest"]["reproduced"] is False
    # five pairs: the exact Wilcoxon test cannot reach p < 0.05, so nothing is claimed
    claims = {f["claim"].split(" (")[0]: f for f in _report(5, True)[0]["findings"]}
    assert claims["Greedy travels the longest from uniform starts"]["reproduced"] is None
    assert "too few" in claims["Greedy travels the longest from uniform starts"]["evidence"]


def test_report_numbers_match_a_direct_computation():
    from scipy.stats import wilcoxon

    rep, recs = _report(10, True)
    d = {c: np.array([r["distance"] for r in recs if r["config"] == c])
         for c in ("gmr", "greedy")}
    s = rep["comparison"]["greedy"]
    assert s["distance_mean"] == pytest.approx(d["greedy"].mean())
    assert s["distance_sd"] == pytest.approx(d["greedy"].std(ddof=1))
    assert s["success_ci95"][0] == pytest.approx(0.722, abs=1e-3)  # Wilson, 10 of 10
    p = [q for q in rep["pairs"] if q["a"] == "gmr" and q["b"] == "greedy"][0]
    assert p["distance"]["median_difference"] == pytest.approx(-0.5)
    assert p["distance"]["p_wilcoxon"] == pytest.approx(wilcoxon(d["gmr"], d["greedy"]).pvalue)


def test_the_jump_option_is_recorded_only_when_on():
    from blindsearch.evaluate.plan import EvaluationConfig

    off, on = EvaluationConfig(), EvaluationConfig(jump_bayes_factor=20.0)
    # off: the configuration (and the digest --resume checks) of evaluations made before
    # the option; on: recorded, and a different evaluation
    assert "jump_bayes_factor" not in off.to_dict() and off.digest() != on.digest()
    assert EvaluationConfig.from_dict(on.to_dict()) == on
    assert EvaluationConfig.from_dict(off.to_dict()) == off


def test_the_settle_option_is_on_by_default_and_old_plans_read_back_without_it():
    from blindsearch.belief.filter import DEFAULT_SETTLE_STEPS
    from blindsearch.evaluate.plan import EvaluationConfig
    from blindsearch.evaluate.runner import _tracker_params

    on, off = EvaluationConfig(), EvaluationConfig(settle_steps=0)
    assert on.settle_steps == DEFAULT_SETTLE_STEPS == 3
    assert on.to_dict()["settle_steps"] == 3 and off.digest() != on.digest()
    assert EvaluationConfig.from_dict(on.to_dict()) == on
    assert _tracker_params(on.to_dict())["settle_steps"] == 3
    # Off is left out of the plan, as every plan written before the option was: those
    # read back (and --resume) as they ran, without it, and the tracker is told so.
    assert "settle_steps" not in off.to_dict()
    assert EvaluationConfig.from_dict(off.to_dict()) == off
    assert _tracker_params(off.to_dict())["settle_steps"] == 0
