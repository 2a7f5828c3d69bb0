"""The closed loop: the point probe's physics, run_episode's contract, greedy with a perfect
belief, the time budget, teleport bookkeeping, the episode metrics, and one short loop on
the MuJoCo WAM. (The learned policy's closed-loop behaviour, teleport included, is pinned
bit for bit in test_loop_characterisation.py.)"""

from __future__ import annotations

import numpy as np
import pytest

from blindsearch.control import PointProbe, Teleport, make_controller, run_episode
from blindsearch.control.metrics import classify_place
from blindsearch.control.recorder import TRAJECTORY_COLUMNS
from blindsearch.scene import AIR, SURFACE, Scene

SCENE = Scene.default()
TOP = SCENE.table_top


# --------------------------------------------------------------------------- point probe
def test_probe_lands_on_the_top_and_presses_with_a_bounded_force():
    p = PointProbe(SCENE, tip_radius=0.004, leash=0.005, stiffness=2000.0)
    p.reset([0.0, 0.0, 0.1])
    odo = np.zeros(3)
    for _ in range(300):  # 3 s at 5 cm/s down: 15 cm of command, 7.1 cm of room
        info = p.command([0.0, 0.0, -0.05])
        odo += info.odometry
    tip = p.tip_position()
    np.testing.assert_allclose(tip, [0.0, 0.0, TOP + 0.004], atol=1e-12)
    np.testing.assert_allclose(odo, tip - [0.0, 0.0, 0.1], atol=1e-12)  # exact odometry
    assert info.contact_force == pytest.approx(2000.0 * 0.005)  # the leash bounds it
    assert np.argmax(info.sensation) == SURFACE
    # lift: the leash unwinds first (5 mm at 5 cm/s = 0.1 s), then the tip rises
    for _ in range(10):
        p.command([0.0, 0.0, 0.05])
    assert p.tip_position()[2] == pytest.approx(TOP + 0.004, abs=1e-9)
    for _ in range(10):
        info = p.command([0.0, 0.0, 0.05])
    assert p.tip_position()[2] == pytest.approx(TOP + 0.004 + 0.005, abs=1e-9)
    assert info.contact_force == 0.0


def test_probe_slides_off_the_edge_and_feels_the_side():
    p = PointProbe(SCENE, tip_radius=0.004)
    p.reset([0.23, 0.0, TOP + 0.004])
    z = []
    while p.tip_position()[0] <= SCENE.table.hi[0] + 0.004:  # along +x, pressing down
        p.command([0.02, 0.0, -0.05])
    felt_side = []
    for _ in range(100):  # then press back against the side while going down
        info = p.command([-0.02, 0.0, -0.05])
        x = p.tip_position()
        z.append(x[2])
        if x[2] > SCENE.table.lo[2] + 0.002:
            np.testing.assert_allclose(x[0], SCENE.table.hi[0] + 0.004)  # on the side face
            felt_side.append(info.sensation[AIR] < 0.5)
    assert min(z) < TOP - 0.04  # it slid down past the top, along the side
    assert felt_side and all(felt_side)  # ... and felt the side all the way down
    assert classify_place(SCENE, p.tip_position()) == "off-table"


def test_probe_cannot_enter_the_goal_block_and_touches_it():
    p = PointProbe(SCENE, tip_radius=0.004)
    g = SCENE.goal
    p.reset([0.165, g.lo[1] - 0.05, TOP + 0.01])
    for _ in range(200):
        info = p.command([0.0, 0.05, 0.0])
    assert p.tip_position()[1] == pytest.approx(g.lo[1] - 0.004)
    assert info.goal_touched


def test_probe_teleport_is_invisible_to_odometry():
    p = PointProbe(SCENE)
    p.reset([0.0, 0.0, 0.1])
    p.teleport([0.1, 0.1, 0.1])
    info = p.command(np.zeros(3))
    np.testing.assert_allclose(info.odometry, 0.0)
    np.testing.assert_allclose(info.tip, [0.1, 0.1, 0.1])


# --------------------------------------------------------------------------- the loop
def test_greedy_with_a_perfect_belief_reaches_the_goal_from_a_known_start():
    start = np.array([-0.15, -0.25, 0.08])
    c = make_controller("greedy", scene=SCENE)
    r = run_episode(c, SCENE, start, np.random.default_rng(0), arm="point", init="perfect",
                    n_particles=200, time_budget=30.0)
    assert r.reached
    # straight-ish: the path is at most 10 % longer than the straight line to the block
    # it cannot get there in less than the distance to the block's contact shell
    straight = float(SCENE.goal.signed_distance(start[None])[0]) - SCENE.contact_distance
    assert r.path_length < 1.1 * np.linalg.norm(SCENE.goal_center - start)
    assert r.path_length > straight
    assert r.trajectory["err"].max() < 0.01  # the belief stayed on the truth all the way
    assert r.summary["end_place"] == "goal"


def test_episode_contract_columns_path_and_error():
    c = make_controller("greedy", scene=SCENE)
    r = run_episode(c, SCENE, "above", np.random.default_rng(1), arm="point", n_particles=100,
                    time_budget=2.0)
    tr = r.trajectory
    assert list(tr.columns) == list(TRAJECTORY_COLUMNS)
    assert len(tr) == 200 and not r.reached  # the 2 s budget at 100 Hz
    assert r.duration == pytest.approx(2.0)
    pos = tr[["x", "y", "z"]].to_numpy()
    start = np.asarray(r.summary["start"])
    ref = np.linalg.norm(np.diff(np.vstack([start, pos]), axis=0), axis=1).sum()
    assert r.path_length == pytest.approx(ref)
    err = np.linalg.norm(tr[["bx", "by", "bz"]].to_numpy() - pos, axis=1)
    np.testing.assert_allclose(tr["err"], err)
    # the start region was used: the start lies in it, the summary says so
    assert SCENE.start_region("above").contains(start)[0]
    assert r.summary["start_region"] == "above"
    # the commanded speed obeys the speed law around the believed position
    sp = tr["speed"].to_numpy()
    assert sp[0] == 0.0  # period 0 stands still and feels
    dist = np.linalg.norm(SCENE.goal_center - tr[["bx", "by", "bz"]].to_numpy(), axis=1)
    np.testing.assert_allclose(sp[1:], np.clip(0.5 * dist[1:], 0.01, 0.05), rtol=1e-12)
    for key in ("reached", "time", "path_length", "final_error", "n_switches", "end_place"):
        assert key in r.summary


def test_same_seed_same_episode_different_seed_different_start():
    c = make_controller("greedy", scene=SCENE)
    a = run_episode(c, SCENE, "front", np.random.default_rng(7), arm="point", n_particles=100,
                    time_budget=1.0)
    b = run_episode(c, SCENE, "front", np.random.default_rng(7), arm="point", n_particles=100,
                    time_budget=1.0)
    d = run_episode(c, SCENE, "front", np.random.default_rng(8), arm="point", n_particles=100,
                    time_budget=1.0)
    cols = ["x", "y", "z", "bx", "by", "bz", "U"]
    np.testing.assert_array_equal(a.trajectory[cols].to_numpy(), b.trajectory[cols].to_numpy())
    assert a.summary["start"] != d.summary["start"]


def test_teleport_fires_once_when_localised_and_path_skips_the_jump():
    c = make_controller("greedy", scene=SCENE)
    target = (0.0, -0.2, 0.1)
    r = run_episode(c, SCENE, [-0.2, 0.2, 0.1], np.random.default_rng(2), arm="point",
                    init="perfect", n_particles=100, time_budget=3.0,
                    teleport=Teleport(target, below=0.01, min_time=1.0))
    tr = r.trajectory
    assert int(tr["teleported"].sum()) == 1
    k = int(np.flatnonzero(tr["teleported"])[0])
    assert r.summary["teleported_at"] == pytest.approx(tr["t"].iloc[k])
    assert tr["t"].iloc[k] >= 1.0 - 1e-9
    np.testing.assert_allclose(tr[["x", "y", "z"]].iloc[k + 1], target, atol=6e-4)
    assert r.summary["error_before_teleport"] < 0.01
    assert tr["err"].iloc[k + 1] > 0.3  # the belief did not follow the jump
    pos = np.vstack([r.summary["start"], tr[["x", "y", "z"]].to_numpy()])
    seg = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    assert r.path_length == pytest.approx(seg.sum() - seg[k + 1])


def test_short_loop_on_the_wam():
    """Greedy with a perfect belief, 6 cm from the block: the MuJoCo arm gets there."""
    pytest.importorskip("mujoco")
    from blindsearch.control.wam import WamArm  # noqa: F401  (the arm must exist)

    start = SCENE.goal_center + np.array([-0.06, -0.03, 0.03])
    c = make_controller("greedy", scene=SCENE)
    r = run_episode(c, SCENE, start, np.random.default_rng(3), arm="wam", init="perfect",
                    n_particles=100, time_budget=6.0)
    assert r.reached
    assert np.all(np.isfinite(r.trajectory[[f"q{i}" for i in range(7)]].to_numpy()))
    assert r.trajectory["contact_force"].max() < 50.0


def test_failure_reasons():
    from blindsearch.control.metrics import failure_reason

    base = {"reached": False, "lost": False, "stuck": False}
    assert failure_reason({**base, "reached": True}) is None
    assert failure_reason({**base, "lost": True, "stuck": True}) == "belief lost"
    assert failure_reason({**base, "stuck": True}) == "stuck"
    assert failure_reason(base) == "wandering"
    # a budget-limited run in the air has a reason and a place
    c = make_controller("greedy", scene=SCENE)
    r = run_episode(c, SCENE, [0.0, 0.0, 0.2], np.random.default_rng(4), arm="point",
                    init="perfect", n_particles=60, time_budget=0.5)
    assert r.summary["failure"] == "wandering" and r.summary["end_place"] == "air"


def _traj(points, err, speed=0.05, force=0.0, air=None):
    """A hand-made trajectory table with the columns the failure bookkeeping reads."""
    import pandas as pd

    p = np.asarray(points, dtype=float)
    n = len(p)
    return pd.DataFrame({"t": (np.arange(n) + 1) / 100.0, "x": p[:, 0], "y": p[:, 1],
                         "z": p[:, 2], "err": np.asarray(err, dtype=float),
                         "speed": np.full(n, speed), "contact_force": np.full(n, force),
                         "s_air": np.zeros(n) if air is None else np.asarray(air)})


def test_lost_place_is_the_final_loss_not_an_early_transient():
    from blindsearch.control.metrics import _lost_place

    on_top = [0.0, 0.0, TOP + 0.005]
    beyond = [SCENE.table.hi[0] + 0.05, 0.0, TOP]  # beside the far side
    pts = [on_top] * 6 + [beyond] * 4
    # good, a transient above 3 cm, good again, then lost for good off the table
    err = [0.01, 0.05, 0.01, 0.01, 0.01, 0.01, 0.04, 0.2, 0.5, 0.7]
    place, t = _lost_place(SCENE, _traj(pts, err))
    assert place == "off-table" and t == pytest.approx(0.07)
    # a run that ends with a good belief lost nothing; one never localised has no place
    assert _lost_place(SCENE, _traj(pts, [0.01] * 9 + [0.02])) == (None, None)
    assert _lost_place(SCENE, _traj(pts, [0.5] * 10)) == (None, None)


def test_left_table_and_blocked_time():
    from blindsearch.control.metrics import _blocked_time, _left_table

    hx = SCENE.table.hi[0]
    # along the top to the far edge, then beyond it (off the table), then held in place
    xs = np.r_[np.linspace(0.0, hx - 0.002, 20), hx + 0.02, np.full(9, hx + 0.03)]
    pts = np.c_[xs, np.zeros(30), np.full(30, TOP + 0.005)]
    air = np.r_[np.zeros(20), np.ones(10)]
    tr = _traj(pts, np.zeros(30), air=air)
    lt = _left_table(SCENE, tr)
    assert lt["from"] == "edge" and lt["t"] == pytest.approx(0.21)
    assert lt["x"] == pytest.approx(hx + 0.02)
    # the last 8 steps did not move although commanded at 5 cm/s, free of contact
    assert _blocked_time(tr, 100.0) == pytest.approx(0.08)
    # pressed against a solid (contact force) is not "blocked by reach"
    assert _blocked_time(_traj(pts, np.zeros(30), force=3.0, air=air), 100.0) == 0.0
    # starting in the air beside the table is not leaving it
    assert _left_table(SCENE, _traj(pts[20:], np.zeros(10), air=np.ones(10))) is None
