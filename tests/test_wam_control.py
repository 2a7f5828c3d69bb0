"""The Cartesian impedance controller on the simulated WAM: tracking, bounded contact force,
placing the arm (reset / teleport)."""

from __future__ import annotations

import numpy as np
import pytest

from blindsearch.control.impedance import ImpedanceGains
from blindsearch.control.wam import WamArm
from blindsearch.scene import SURFACE, Scene


@pytest.fixture(scope="module")
def scene() -> Scene:
    return Scene.default()


@pytest.fixture(scope="module")
def arm(scene) -> WamArm:
    return WamArm(scene)


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (-0.6, 0.6, 0.53)])
def test_tracks_a_5cm_per_s_line_in_free_space(arm, direction):
    arm.reset([0.0, 0.05, 0.12])
    x0 = arm.tip_position()
    v = 0.05 * np.asarray(direction) / np.linalg.norm(direction)
    worst = 0.0
    for k in range(1, 201):  # 2 s, 10 cm
        info = arm.command(v)
        line = x0 + v * k / arm.control_rate  # where the commanded line says the tip is
        worst = max(worst, float(np.linalg.norm(info.tip - line)))
        assert info.sensation[3] == 1.0  # free space: air
        assert info.contact_force == 0.0
    assert worst < 2e-3
    # It is really moving: 10 cm travelled.
    assert np.linalg.norm(arm.tip_position() - x0) == pytest.approx(0.10, abs=2e-3)


def test_pressing_into_the_table_gives_the_leash_force_not_more(arm, scene):
    """A downward command for 2 s would wind an unleashed reference 10 cm into the table
    (200 N at K = 2000 N/m); the leash holds the steady force at K e_max."""
    g = arm.gains
    arm.reset([0.0, 0.0, scene.table_top + 0.02])
    for _ in range(200):
        info = arm.command([0.0, 0.0, -0.05])
    assert info.sensation[SURFACE] == pytest.approx(1.0)
    assert info.contact_force == pytest.approx(g.stiffness * g.leash, rel=0.02)
    assert g.stiffness * g.leash < g.contact_force_limit


def test_contact_force_stays_below_the_limit_while_sliding(arm, scene):
    g = arm.gains
    arm.reset([-0.15, -0.25, scene.table_top + 0.02])
    for _ in range(60):
        arm.command([0.0, 0.0, -0.05])
    forces, peaks, heights = [], [], []
    # An L-shaped slide with a downward push: 5 cm/s along +y, then along +x.
    for v in ([0.0, 0.05, -0.02], [0.05, 0.0, -0.02]):
        x0 = arm.tip_position()
        for _ in range(300):
            info = arm.command(v)
            forces.append(info.contact_force)
            peaks.append(info.contact_force_max)  # the largest 1 ms value of the period
            heights.append(info.tip[2])
            assert info.sensation[SURFACE] > 0.99
        travelled = arm.tip_position() - x0
        # It slides at the commanded speed (the leash does not stall it against friction).
        assert np.dot(travelled, np.asarray(v[:2] + [0])) / 0.05 == pytest.approx(0.15, rel=0.05)
    forces = np.asarray(forces)
    assert max(peaks) < g.contact_force_limit
    assert np.median(forces) > 0.5 * g.stiffness * g.leash  # it does press: in contact
    # Staying on the surface: the fingertip's centre one radius above the top (+-1 mm).
    assert np.all(np.abs(np.asarray(heights) - scene.table_top - arm.tip_radius) < 1e-3)


def test_torques_within_barrett_limits(arm):
    arm.reset([0.2, 0.3, 0.1])
    for _ in range(50):
        arm.command([-0.3, -0.3, 0.2])  # a fast command: the controller saturates
        tau = arm.data.ctrl
        assert np.all(np.abs(tau) <= arm.model.actuator_ctrlrange[:, 1] + 1e-12)


def test_reset_and_teleport_place_the_tip(arm, scene):
    target = np.array([0.1, -0.2, 0.1])
    res = arm.reset(target)
    np.testing.assert_allclose(arm.tip_position(), target, atol=1e-4)
    assert arm.time == 0.0
    assert np.allclose(arm.data.qvel, 0.0)
    assert res.tilt_deg < ImpedanceGains().max_tilt_deg
    for _ in range(10):
        arm.command([0.0, 0.0, 0.0])
    t = arm.time
    arm.teleport([-0.1, 0.25, 0.08])
    np.testing.assert_allclose(arm.tip_position(), [-0.1, 0.25, 0.08], atol=1e-4)
    assert arm.time == pytest.approx(t)  # time goes on
    # Holding still after a teleport (the reference restarts at the new tip).
    for _ in range(20):
        info = arm.command([0.0, 0.0, 0.0])
    np.testing.assert_allclose(info.tip, [-0.1, 0.25, 0.08], atol=5e-4)
    # A target on the table surface is lifted to rest the fingertip on it.
    arm.teleport([0.0, 0.0, scene.table_top])
    assert arm.tip_position()[2] == pytest.approx(scene.table_top + arm.tip_radius, abs=1e-4)
    with pytest.raises(ValueError, match="reach"):
        arm.teleport([1.5, 0.0, 0.1])


def test_bad_rates_are_refused(scene):
    with pytest.raises(ValueError):
        WamArm(scene, control_rate=300.0, sim_rate=1000.0)


def test_every_start_region_of_the_default_scene_can_be_a_start(arm, scene):
    """Corners, face and edge midpoints of each start box (the "front" one begins 12 cm
    before the near edge; the middle of its near face, 14 cm from the joint-1 axis, needs
    ~37.5 degrees of tilt, inside the controller's 40-degree limit; its corners only ~27)."""
    for region in scene.start_regions:
        c, s = np.asarray(region.center), np.asarray(region.spread)
        grid = np.array(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1])).T.reshape(-1, 3)
        for sign in grid:
            target = c + sign * s
            res = arm.reset(target)
            np.testing.assert_allclose(arm.tip_position(), target, atol=1e-4)
            assert res.tilt_deg <= arm.gains.max_tilt_deg


def test_no_windup_when_commanded_beyond_reach(arm):
    """Pushed towards the base, where the elbow folds to its limit, the tip stops; the
    leashed reference stays with it, so reversing moves the tip at once."""
    arm.reset([-0.2, 0.0, 0.1])
    for _ in range(400):
        info = arm.command([-0.05, 0.0, 0.0])
    stuck = info.tip.copy()
    assert stuck[0] > -0.2 - 0.05 * 4 + 0.02  # it did not get where a free point would
    # (The leash holds against the tip of the last controlled step, 1 ms before `stuck`.)
    assert np.all(np.abs(arm.controller.x_ref - stuck) <= arm.gains.leash + 1e-4)
    for _ in range(100):
        info = arm.command([0.05, 0.0, 0.0])
    assert info.tip[0] - stuck[0] == pytest.approx(0.05, abs=0.005)
