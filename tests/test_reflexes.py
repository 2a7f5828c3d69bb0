"""The safety reflexes: their detectors, timers and hysteresis, the arbiter around any
controller (greedy, hybrid, the learned policy), their configuration and statistics."""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field

import numpy as np
import pytest

from blindsearch.control import Percept, make_controller, make_reflexes, run_episode
from blindsearch.control.commands import add_reflex_arguments, reflexes_from_args
from blindsearch.control.reflexes import (
    DEFAULT_REFLEXES,
    REFLEXES,
    ReflexArbiter,
    against_wall,
    pressed_sideways,
)
from blindsearch.errors import BadInput
from blindsearch.scene import Scene

SCENE = Scene.default()
TOP = SCENE.table_top
DT = 0.01
SURFACE = np.array([0.0, 0.0, 1.0, 0.0])
AIR = np.array([0.0, 0.0, 0.0, 1.0])


@dataclass(frozen=True)
class FakeSummary:
    """Only the BeliefSummary fields the controllers read."""

    x_hat: np.ndarray
    sigma_max: float = 0.05
    weights: np.ndarray = field(default_factory=lambda: np.ones(1))


def _one_component_policy(direction):
    from blindsearch.models import GaussianMixture, PolicyModel

    mean = np.concatenate([direction, [0.0, 0.0, 0.03, 0.5]])
    cov = np.diag([1e-3, 1e-3, 1e-3, 0.1, 0.1, 0.1, 0.2])
    return PolicyModel(GaussianMixture(np.ones(1), mean[None], cov[None]),
                       u_feature="sigma_max", u_bounds=(0.0, 0.1))


def _percept(c, v, *, moving, force=0.0, force_vec=(0.0, 0.0, 0.0), sensation=SURFACE):
    """One period as the loop would hand it over: commanded ``v``, stopped or moving."""
    odo = np.asarray(v) * DT if moving else np.zeros(3)
    return Percept(t=c.t, dt=DT, command=np.asarray(v), speed=float(np.linalg.norm(v)),
                   odometry=odo, measured_speed=float(np.linalg.norm(odo)) / DT,
                   contact_force=float(force), contact_force_vector=np.asarray(force_vec),
                   sensation=sensation, summary=None)


def _drive(c, summary, steps, world):
    """The loop's order at 100 Hz: time passes, the controller decides, the arm moves and
    the controller observes (``world(k, v, mode)`` gives the percept). Returns the
    (mode, unit direction) of every period."""
    out = []
    for k in range(steps):
        c.advance(DT)
        v = c.velocity(summary, np.zeros(3))
        out.append((c.mode, v / np.linalg.norm(v)))
        c.observe(world(k, v, c.mode))
    return out


# ------------------------------------------------------------------------ detectors
def test_pressed_sideways_predicate():
    v = np.array([0.05, 0.0, 0.0])
    assert pressed_sideways(v, 0.001, 5.0)  # pushing +x into a side face, not moving
    assert not pressed_sideways(v, 0.04, 5.0)  # sliding: moving
    assert not pressed_sideways(v, 0.001, 0.0)  # no contact: the reach (blocked)
    assert not pressed_sideways(np.array([0.01, 0.0, -0.05]), 0.001, 5.0)  # pressing down
    assert not pressed_sideways(np.zeros(3), 0.0, 5.0)  # not commanded


def test_against_wall_predicate():
    np.testing.assert_allclose(against_wall([-4.0, 0.0, 1.0]), [-1.0, 0.0, 0.0])  # near face
    np.testing.assert_allclose(against_wall([3.0, 4.0, 0.0]), [0.6, 0.8, 0.0])
    assert against_wall([0.3, 0.0, 1.0]) is None  # the top: normal + friction 0.3
    assert against_wall([1.0, 0.0, 0.6]) is None  # 31 degrees above horizontal: not a wall
    assert against_wall([0.2, 0.0, 0.0]) is None  # below min_force: a graze
    assert against_wall(np.zeros(3)) is None


# ------------------------------------------------------------------------ each reflex
def test_blocked_heads_for_the_goal_when_the_arm_is_held_back():
    """A policy that always says -x drives the point probe into the workspace wall (a limit
    no sensation reports). After ``after`` seconds held there the blocked reflex heads for
    the goal's footprint on the top for ``hold`` seconds, then hands back to the policy."""
    model = _one_component_policy(np.array([-1.0, 0.0, 0.0]))
    blocked = {"name": "blocked", "after": 0.5, "hold": 1.0}
    c = make_controller("gmr", model=model, scene=SCENE,
                        reflexes=["lift", blocked, "descend", "return"])
    wall = SCENE.workspace.lo[0]
    start = [wall + 0.02, 0.0, 0.15]
    r = run_episode(c, SCENE, start, np.random.default_rng(0), arm="point", init="perfect",
                    n_particles=50, time_budget=3.0, belief_every=1)
    tr = r.trajectory
    mode = tr["mode"].to_numpy()
    first = int(np.flatnonzero(mode == "blocked")[0])
    # 2 cm at 5 cm/s is 0.4 s of travel, then 0.5 s held at the wall
    t_wall = float(tr["t"].iloc[int(np.flatnonzero(tr["x"].to_numpy() <= wall + 1e-9)[0])])
    assert tr["t"].iloc[first] == pytest.approx(t_wall + 0.5, abs=0.03)
    held = tr.iloc[first:first + 95]  # the 1 s hold (minus the loop's one-period lag)
    assert (held["mode"] == "blocked").all()
    target = np.r_[SCENE.goal_center[:2], SCENE.table_top]  # on_top, the default
    np.testing.assert_allclose(c.reflexes[1].target, target)
    to_goal = target - held[["bx", "by", "bz"]].to_numpy()
    v = held[["vx", "vy", "vz"]].to_numpy()
    cos = np.sum(v * to_goal, axis=1) / np.linalg.norm(v, axis=1) / np.linalg.norm(
        to_goal, axis=1)
    assert np.all(cos > 0.999)
    # handed back: the policy's -x again, into the wall again
    assert (tr["mode"].iloc[first + 110:first + 130] == "gmr").all()
    stats = r.summary["reflexes"]["blocked"]
    assert stats["activations"] >= 1 and stats["seconds"] >= 0.99
    # at the centre instead
    c1 = make_controller("gmr", model=model, scene=SCENE,
                         reflexes=[{"name": "blocked", "on_top": False}])
    np.testing.assert_allclose(c1.reflexes[0].target, SCENE.goal_center)
    assert c1.config()["reflexes"] == [{"name": "blocked", "after": 1.0, "hold": 10.0,
                                        "on_top": False}]
    # without it: never blocked
    c0 = make_controller("gmr", model=model, scene=SCENE, reflexes=["lift", "descend", "return"])
    r0 = run_episode(c0, SCENE, start, np.random.default_rng(0), arm="point", init="perfect",
                     n_particles=50, time_budget=2.0, belief_every=1)
    assert (r0.trajectory["mode"] == "gmr").all() and "blocked" not in r0.summary["reflexes"]


def test_lift_straight_up_when_pushed_sideways_against_a_solid_then_hand_back():
    """The policy says +x; the tip is hooked under the table's top edge, pressed (the force
    from below the rim, not horizontal: no wall trigger). After ``pressed_after`` seconds
    the reflex lifts straight up for ``hold`` seconds, then the policy acts again."""
    d = np.array([1.0, 0.0, 0.0])
    c = make_controller("gmr", model=_one_component_policy(d), scene=SCENE,
                        reflexes=[{"name": "lift", "pressed_after": 0.5, "hold": 1.0}])
    c.reset(np.random.default_rng(0))
    s = FakeSummary(x_hat=np.array([-0.255, 0.34, 0.022]))

    def world(k, v, mode):  # pressed while not lifting; lifting moves it
        lifting = mode == "lift"
        return _percept(c, v, moving=lifting, force=0.0 if lifting else 5.0,
                        force_vec=(0.0, 0.0, 0.0 if lifting else 5.0))

    dirs = _drive(c, s, 300, world)
    modes = np.array([m for m, _ in dirs])
    first = int(np.flatnonzero(modes == "lift")[0])
    assert first == pytest.approx(50, abs=2)  # 0.5 s
    lifted = [u for m, u in dirs[first:first + 100] if m == "lift"]
    assert len(lifted) >= 99 and all(np.allclose(u, [0, 0, 1]) for u in lifted)
    after = first + len(lifted)
    assert modes[after] == "gmr" and np.allclose(dirs[after][1], d, atol=1e-9)
    st = c.reflex_stats()["lift"]
    assert st["activations"] == int(np.sum(np.diff(np.r_[0, modes == "lift"]) == 1))
    assert st["wall"] == 0 and st["seconds"] == pytest.approx(0.01 * len(np.flatnonzero(
        modes == "lift")), abs=1e-9)
    # only the wall trigger: the same pressing does not lift
    c0 = make_controller("gmr", model=_one_component_policy(d), scene=SCENE,
                         reflexes=[{"name": "lift", "pressed_after": 0.0}])
    c0.reset(np.random.default_rng(0))
    assert all(m == "gmr" for m, _ in _drive(c0, s, 200, world))


def test_lift_up_and_over_the_rim_when_against_a_side_face_then_hand_back():
    """Against the near side face (outward normal -x) for ``wall_after`` seconds, the
    reflex lifts for ``hold`` seconds up and towards the face (+x, over the rim), whatever
    the policy says, then the policy acts again; not for a shorter touch."""
    d = np.array([0.0, 1.0, 0.0])  # the policy slides along the face
    model = _one_component_policy(d)
    lift = {"name": "lift", "wall_after": 0.5, "hold": 1.0, "over_rim": 0.5}
    c = make_controller("gmr", model=model, scene=SCENE, reflexes=[lift])
    c.reset(np.random.default_rng(0))
    s = FakeSummary(x_hat=np.array([-0.255, 0.30, 0.022]))

    def world(k, v, mode):
        lifting = mode == "lift"
        return _percept(c, v, moving=lifting, force=0.0 if lifting else 4.1,
                        force_vec=(0.0, 0.0, 0.0) if lifting else (-4.0, 0.0, 1.0))

    dirs = _drive(c, s, 300, world)
    modes = np.array([m for m, _ in dirs])
    first = int(np.flatnonzero(modes == "lift")[0])
    assert first == pytest.approx(50, abs=2)
    want = np.array([0.5, 0.0, 1.0]) / np.sqrt(1.25)
    lifted = [u for m, u in dirs[first:first + 100] if m == "lift"]
    assert len(lifted) >= 99 and all(np.allclose(u, want) for u in lifted)
    assert modes[first + 100] == "gmr" and np.allclose(dirs[first + 100][1], d, atol=1e-9)
    st = c.reflex_stats()["lift"]
    assert st["wall"] >= 1 and st["activations"] == st["wall"]
    # touching the face for 0.3 s only: the policy
    c.reset(np.random.default_rng(0))
    short = _drive(c, s, 30, world)
    c.advance(DT)
    c.velocity(s, np.zeros(3))
    assert all(m == "gmr" for m, _ in short) and c.mode == "gmr"
    with pytest.raises(BadInput):
        make_controller("gmr", model=model, scene=SCENE,
                        reflexes=[{"name": "lift", "wall_after": -1.0}])


def test_descend_after_feeling_nothing_over_the_table():
    """The policy says up; nothing felt for ``after`` seconds with x̂ over the table:
    straight down until something is felt, counted once per descent; not with x̂ beside the
    table, nor below its top, nor without the reflex."""
    d = np.array([0.0, 0.0, 1.0])
    model = _one_component_policy(d)
    c = make_controller("gmr", model=model, scene=SCENE, reflexes=["descend"])
    c.reset(np.random.default_rng(0))
    over = FakeSummary(x_hat=np.array([-0.2, -0.05, 0.05]))

    def world(k, v, mode):  # air for 6 s, a touch at 6 s, air again
        return _percept(c, v, moving=True, sensation=SURFACE if k == 600 else AIR)

    dirs = _drive(c, over, 800, world)
    modes = np.array([m for m, _ in dirs])
    down = np.flatnonzero(modes == "descend")
    assert down[0] == pytest.approx(500, abs=2) and down[-1] == 600
    assert np.all(modes[down[0]:601] == "descend") and np.all(modes[601:] == "gmr")
    assert all(np.allclose(u, [0, 0, -1]) for m, u in dirs if m == "descend")
    assert all(np.allclose(u, d, atol=1e-9) for m, u in dirs if m == "gmr")
    assert c.reflex_stats()["descend"]["activations"] == 1
    beside = FakeSummary(x_hat=np.array([-0.30, 0.0, 0.05]))
    below = FakeSummary(x_hat=np.array([-0.2, 0.0, 0.02]))
    for s, reflexes in ((beside, ["descend"]), (below, ["descend"]), (over, [])):
        c0 = make_controller("gmr", model=model, scene=SCENE, reflexes=reflexes)
        c0.reset(np.random.default_rng(0))
        modes0 = [m for m, _ in _drive(c0, s, 700, lambda k, v, m, c0=c0: _percept(
            c0, v, moving=True, sensation=AIR))]
        assert set(modes0) == {"gmr"}
        assert c0.reflex_stats().get("descend", {"activations": 0})["activations"] == 0


def test_return_to_the_table_when_believed_beside_it_below_the_top():
    """x̂ beside the table and below its top: the policy (straight down) would take the tip
    to the floor; the reflex heads for the goal's centre instead. Over the table, or beside
    it above the band the default ``above`` adds (5 cm over the top), the policy acts."""
    down = np.array([0.0, 0.0, -1.0])
    model = _one_component_policy(down)
    c = make_controller("gmr", model=model, scene=SCENE)
    c.reset(np.random.default_rng(0))
    beside_low = np.array([0.02, SCENE.table.lo[1] - 0.05, TOP - 0.03])
    v = c.velocity(FakeSummary(x_hat=beside_low), np.zeros(3))
    want = SCENE.goal_center - beside_low  # the block's centre: over the rim
    np.testing.assert_allclose(v / np.linalg.norm(v), want / np.linalg.norm(want), atol=1e-9)
    assert c.mode == "return" and c.reflex_stats()["return"]["activations"] == 1
    for x in (np.array([0.0, 0.0, TOP - 0.03]),  # over the footprint (under the table)
              np.array([0.02, SCENE.table.lo[1] - 0.05, TOP + 0.06])):  # beside, high
        v = c.velocity(FakeSummary(x_hat=x), np.zeros(3))
        np.testing.assert_allclose(v / np.linalg.norm(v), down, atol=1e-9)
        assert c.mode == "gmr"
    off = make_controller("gmr", model=model, scene=SCENE,
                          reflexes=["lift", "blocked", "descend"])
    off.reset(np.random.default_rng(0))
    v = off.velocity(FakeSummary(x_hat=beside_low), np.zeros(3))
    np.testing.assert_allclose(v / np.linalg.norm(v), down, atol=1e-9)


def test_return_margin_and_hysteresis():
    """It starts 1 cm beyond the footprint (a tip touching the side face is not beside the
    table) and holds until x̂ is back over the footprint or above the top, so a belief
    wandering along a threshold does not switch it on and off. (The region below the top
    alone: ``above=0``; the band over it is the next test's.)"""
    c = make_controller("gmr", model=_one_component_policy(np.array([0.0, 0.0, -1.0])),
                        scene=SCENE, reflexes=[{"name": "return", "above": 0.0}])
    c.reset(np.random.default_rng(0))
    lo_y = SCENE.table.lo[1]

    def mode_at(y_out, z):
        c.velocity(FakeSummary(x_hat=np.array([0.02, lo_y - y_out, z])), np.zeros(3))
        return c.mode

    assert mode_at(0.007, TOP - 0.03) == "gmr"  # touching the side face: not beside it
    assert mode_at(0.015, TOP - 0.005) == "gmr"  # beside, but not yet 1 cm below the top
    assert mode_at(0.015, TOP - 0.03) == "return"
    # Back within the trigger's thresholds, still beside and below the top: holds.
    assert mode_at(0.005, TOP - 0.005) == "return"
    assert mode_at(-0.01, TOP - 0.005) == "gmr"  # over the footprint: released
    assert c.reflex_stats()["return"]["activations"] == 1
    assert mode_at(0.015, TOP - 0.03) == "return"
    assert mode_at(0.015, TOP + 0.002) == "gmr"  # above the top: released
    assert c.reflex_stats()["return"]["activations"] == 2
    with pytest.raises(BadInput, match="margin"):
        make_controller("gmr", model=_one_component_policy(np.zeros(3) + [0, 0, -1]),
                        scene=SCENE, reflexes=[{"name": "return", "margin": -0.01}])


def test_return_above_widens_the_region_level_with_the_top():
    """By default (``above`` 5 cm) the band beside the table up to ``above`` over its top
    counts too, from ``far`` (4 cm) beyond the footprint (a tip that slid off an edge into
    the air); off (0) it does not, and the original region is the same either way."""
    def controller(**settings):
        c = make_controller("gmr", model=_one_component_policy(np.array([0.0, 0.0, -1.0])),
                            scene=SCENE, reflexes=[{"name": "return", **settings}])
        c.reset(np.random.default_rng(0))
        return c

    hi_x = SCENE.table.hi[0]

    def mode_at(c, x_out, z):
        x_hat = np.array([hi_x + x_out, 0.1, z])
        v = c.velocity(FakeSummary(x_hat=x_hat), np.zeros(3))
        if c.mode == "return":  # towards the goal's centre, at the speed law's speed
            d = SCENE.goal_center - x_hat
            np.testing.assert_allclose(v / np.linalg.norm(v), d / np.linalg.norm(d))
        return c.mode

    off, on = controller(above=0.0), controller()
    assert mode_at(off, 0.10, TOP + 0.01) == "gmr"  # the default: not in its region
    assert mode_at(on, 0.10, TOP + 0.01) == "return"
    assert mode_at(on, 0.02, TOP + 0.04) == "return"  # holds: still beside, under 5 cm
    assert mode_at(on, 0.02, TOP + 0.06) == "gmr"  # above the band: released
    assert mode_at(on, 0.02, TOP + 0.01) == "gmr"  # within 4 cm of the edge: not started
    assert mode_at(on, 0.10, TOP + 0.06) == "gmr"  # above the band
    assert mode_at(on, 0.015, TOP - 0.03) == "return"  # the original region, as before
    assert mode_at(on, -0.01, TOP - 0.03) == "gmr"  # over the footprint: released
    assert on.reflex_stats()["return"]["activations"] == 2
    # A recorded configuration builds the same reflex again.
    (r,) = make_reflexes([on.reflexes[0].config()], SCENE)
    assert r.config() == {"name": "return", "below": 0.01, "margin": 0.01, "above": 0.05,
                          "far": 0.04}
    with pytest.raises(BadInput, match="above"):
        controller(above=-0.01)


# ------------------------------------------------------------------------ the layer
def _beside_the_near_face():
    """A start beside the table's near side face, below its top, with the goal beyond the
    table: heading for the goal pushes the tip horizontally into the face."""
    return [SCENE.table.lo[0] - 0.02, 0.0, 0.0]


def test_greedy_with_and_without_reflexes():
    """Greedy heads for the goal from beside the table, below its top, and pushes into the
    side face. Without reflexes (the paper's greedy) it slides slowly up along the face,
    pressed against it for over 10 s, and does not reach the block in 15 s; with every
    reflex the lift takes it over the rim half a second after it meets the face, and it
    reaches the block."""
    start = _beside_the_near_face()
    runs = {}
    for reflexes in (None, "all"):
        c = make_controller("greedy", scene=SCENE, reflexes=reflexes)
        assert isinstance(c, ReflexArbiter) == (reflexes == "all")
        runs[reflexes] = run_episode(c, SCENE, start, np.random.default_rng(0), arm="point",
                                     init="perfect", n_particles=200, time_budget=15.0)
    bare, wrapped = runs[None], runs["all"]
    tr = bare.trajectory
    pressed = (tr["contact_force"] > 0) & (tr["x"] < SCENE.table.lo[0])
    assert not bare.reached and pressed.sum() * DT > 10.0
    assert set(tr["mode"]) == {"greedy"} and bare.summary["reflexes"] == {}
    assert wrapped.reached
    lift = wrapped.summary["reflexes"]["lift"]
    assert lift["activations"] >= 1 and lift["wall"] >= 1
    assert set(wrapped.summary["reflexes"]) == set(DEFAULT_REFLEXES)
    tw = wrapped.trajectory
    met = float(tw["t"][(tw["contact_force"] > 0) & (tw["x"] < SCENE.table.lo[0])].iloc[0])
    first_lift = float(tw["t"][tw["mode"] == "lift"].iloc[0])
    assert first_lift - met == pytest.approx(0.5, abs=0.05)  # wall_after


def test_hybrid_counts_and_runs_only_the_lifts_it_makes():
    """The hybrid's greedy half pressed against a side face. Before the reflex layer the
    hybrid returned greedy before any guard ran while the loop still triggered the lift:
    lifts were counted that never happened (none in the trajectory), and a stale lift ran
    on the first step back on the policy. Now the reflex wraps the hybrid: every counted
    lift is one entry into "lift" mode in the trajectory, the first half a second after
    the tip meets the face, and the tip gets over the rim to the block."""
    towards = np.array([1.0, 0.35, 0.0]) / np.linalg.norm([1.0, 0.35, 0.0])
    c = make_controller("hybrid", model=_one_component_policy(towards), scene=SCENE,
                        reflexes=["lift"])  # (the return reflex would act before greedy)
    r = run_episode(c, SCENE, _beside_the_near_face(), np.random.default_rng(0), arm="point",
                    init="perfect", n_particles=200, time_budget=15.0)
    tr = r.trajectory
    modes = tr["mode"].to_numpy()
    entries = int(np.sum(np.diff(np.r_[0, modes == "lift"].astype(int)) == 1))
    assert r.summary["reflexes"]["lift"]["activations"] == entries >= 1
    assert "greedy" in set(modes[:50])  # localised from the start: the greedy half acts
    met = float(tr["t"][(tr["contact_force"] > 0) & (tr["x"] < SCENE.table.lo[0])].iloc[0])
    assert float(tr["t"][tr["mode"] == "lift"].iloc[0]) - met == pytest.approx(0.5, abs=0.05)
    assert r.reached


def test_reflex_configs_rebuild_the_same_set_and_the_cli_maps_onto_them():
    layer = make_reflexes(["return", {"name": "lift", "hold": 2.0}], SCENE)
    assert [r.name for r in layer] == ["return", "lift"]  # the order given is the priority
    again = make_reflexes([r.config() for r in layer], SCENE)
    assert [r.config() for r in again] == [r.config() for r in layer]
    assert json.loads(json.dumps([r.config() for r in layer])) == [r.config() for r in layer]
    with pytest.raises(ValueError, match="twice"):
        make_reflexes(["lift", "lift"], SCENE)
    with pytest.raises(ValueError, match="unknown reflex"):
        make_reflexes(["jump"], SCENE)

    def parse(*argv):
        p = argparse.ArgumentParser()
        add_reflex_arguments(p)
        return p.parse_args(list(argv))

    assert reflexes_from_args(parse(), "gmr") == [{"name": n} for n in REFLEXES]
    assert reflexes_from_args(parse(), "greedy") == []
    assert reflexes_from_args(parse("--reflexes", "all"), "greedy") == [
        {"name": n} for n in REFLEXES]
    assert reflexes_from_args(parse("--reflexes", "none"), "gmr") == []
    # the switches-off of the command line drop their reflex; settings reach theirs
    got = reflexes_from_args(parse("--blocked-after", "0", "--air-after", "2",
                                   "--no-return", "--lift-after", "0", "--wall-after",
                                   "0.7"), "hybrid")
    assert got == [{"name": "lift", "pressed_after": 0.0, "wall_after": 0.7},
                   {"name": "descend", "after": 2.0}]
    assert reflexes_from_args(parse("--lift-after", "0", "--wall-after", "0"), "gmr") == [
        {"name": n} for n in REFLEXES if n != "lift"]
    with pytest.raises(BadInput, match="unknown reflex"):
        reflexes_from_args(parse("--reflexes", "lift,hover"), "gmr")
    # a setting for a reflex the controller does not run is an error, not ignored
    for argv in (("--blocked-after", "2"), ("--fallback-at-centre",), ("--lift-hold", "3")):
        with pytest.raises(BadInput, match="runs without it"):
            reflexes_from_args(parse(*argv), "greedy")
    assert reflexes_from_args(parse("--blocked-after", "0"), "greedy") == []


def test_rollout_records_the_reflexes_in_its_config_and_summaries(tmp_path):
    from blindsearch.control import run_rollouts

    out = tmp_path / "runs"
    table = run_rollouts(None, "greedy", 1, out, scene=SCENE, start=_beside_the_near_face(),
                         arm="point", controller_params={"reflexes": ["lift"]},
                         episode={"n_particles": 100, "time_budget": 8.0, "init": "perfect"},
                         plot=False)
    assert table["reflex_lift_activations"].iloc[0] >= 1
    assert table["reflex_lift_seconds"].iloc[0] > 0
    run = json.loads((out / "run_000" / "summary.json").read_text())
    assert run["reflexes"]["lift"]["activations"] == table["reflex_lift_activations"].iloc[0]
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["controller_config"]["reflexes"] == [
        {"name": "lift", "pressed_after": 1.0, "wall_after": 0.5, "hold": 1.0,
         "over_rim": 0.5}]
