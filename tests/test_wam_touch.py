"""Touch on the simulated WAM: the sensor's model against Scene.sensation, its debouncing,
and each sensation class produced at the right place on scripted motions of the real arm."""

from __future__ import annotations

import numpy as np
import pytest

from blindsearch.control.touch import Odometer, TouchSensor
from blindsearch.control.wam import WamArm
from blindsearch.scene import AIR, CORNER, EDGE, SURFACE, Scene


@pytest.fixture(scope="module")
def scene() -> Scene:
    return Scene.default()


@pytest.fixture(scope="module")
def arm(scene) -> WamArm:
    return WamArm(scene)


# --------------------------------------------------------------------------- the sensor alone
def test_features_match_scene_sensation_where_the_fingertip_touches(scene):
    """Resting on a face, the sensor's (corner, edge, surface) is the scene's own model."""
    sensor = TouchSensor(scene, tip_radius=0.005)
    rng = np.random.default_rng(3)
    t = scene.table
    top = scene.table_top
    # Points on the top (tip centre one radius above), near edges/corners included.
    xy = rng.uniform(t.lo[:2] - 0.004, t.hi[:2] + 0.004, size=(400, 2))
    pts = np.column_stack([xy, np.full(len(xy), top + 0.005)])
    # Points on the +y side face below the top.
    side = np.column_stack([rng.uniform(t.lo[0], t.hi[0], 100), np.full(100, t.hi[1] + 0.005),
                            rng.uniform(t.lo[2], top, 100)])
    pts = np.vstack([pts, side])
    pts = pts[scene.goal.signed_distance(pts) > 0.02]  # the table's features only
    ref = scene.sensation(pts)
    for p, r in zip(pts, ref, strict=True):
        sensor.reset()
        got, goal = sensor.update(p, np.zeros(2, dtype=bool), 0.0)
        assert got[AIR] == 0.0
        np.testing.assert_allclose(got[:3], r[:3] / r[:3].sum(), atol=1e-9)
        assert got.sum() == pytest.approx(1.0)
        assert not goal


def test_debounce_holds_through_chatter_and_releases_after_lift_off(scene):
    sensor = TouchSensor(scene, tip_radius=0.005, touch_distance=0.002, hold_time=0.03)
    top = scene.table_top
    on = np.array([0.0, 0.0, top + 0.005])
    none = np.zeros(2, dtype=bool)
    # Sliding chatter: raw contact in every other 10 ms period while the tip hops 20 um;
    # and, between raw contacts, hops 3 mm up (beyond the proximity band): still touching.
    for k in range(40):
        t = 0.01 * (k + 1)
        touching = k % 2 == 0
        s, _ = sensor.update(on + [0, 0, 0.0 if touching else 0.003],
                             np.array([touching, False]), t)
        assert s[SURFACE] == pytest.approx(1.0), k
    last_raw = 0.39  # k = 38
    # Hovering 1.5 mm up with no raw contact for long: still touching (proximity).
    s, _ = sensor.update(on + [0, 0, 0.0015], none, 0.9)
    assert s[AIR] == 0.0
    sensor.reset()
    sensor.update(on, np.array([True, False]), last_raw)
    # Lifted 5 mm: held for hold_time after the last raw contact, air after that.
    for t in last_raw + 0.01 * np.arange(1, 7):
        s, _ = sensor.update(on + [0, 0, 0.005], none, t)
        expect_air = t - last_raw > 0.03 + 1e-9
        assert (s[AIR] == 1.0) == expect_air, t


def test_goal_touched_needs_the_block_within_touch_distance(scene):
    sensor = TouchSensor(scene, tip_radius=0.005, touch_distance=0.002)
    g = scene.goal
    y, z = g.center[1], g.center[2]
    near = np.array([g.lo[0] - 0.005 - 0.0015, y, z])   # 1.5 mm gap
    far = np.array([g.lo[0] - 0.005 - 0.004, y, z])     # 4 mm gap
    assert sensor.update(near, np.zeros(2, bool), 0.0)[1]
    sensor.reset()
    assert not sensor.update(far, np.zeros(2, bool), 0.0)[1]
    sensor.reset()
    assert sensor.update(far, np.array([False, True]), 0.0)[1]  # a raw contact counts


def test_odometer_integrates():
    o = Odometer()
    for _ in range(10):
        o.add(np.array([0.1, 0.0, -0.2]), 0.001)
    np.testing.assert_allclose(o.take(), [0.001, 0.0, -0.002])
    np.testing.assert_allclose(o.take(), 0.0)


# --------------------------------------------------------------------------- scripted motions
def _until(arm, v, cond, n_max):
    for _ in range(n_max):
        info = arm.command(v)
        if cond(info):
            return info
    raise AssertionError(f"condition not met within {n_max} periods (tip {arm.tip_position()})")


def _land(arm, scene, xy):
    arm.reset([xy[0], xy[1], scene.table_top + 0.03])
    _until(arm, [0.0, 0.0, -0.05], lambda i: i.sensation[SURFACE] > 0.5, 150)
    for _ in range(20):  # felt 2 mm before the touch; settle on the table
        info = arm.command([0.0, 0.0, -0.02])
    return info


def test_sliding_off_an_edge_feels_edge_then_side_then_air_below(arm, scene):
    t = scene.table
    top, y_edge = scene.table_top, t.hi[1]
    info = _land(arm, scene, (0.0, 0.30))
    assert abs(info.tip[2] - (top + arm.tip_radius)) < 1e-3
    # Slide towards +y: surface, then edge when within the feature radius of the rim; on
    # until the fingertip's centre is 4.5 mm past the rim, where the rim's contact normal is
    # flatter than 45 degrees so a push down and inwards rolls the tip over (not back up).
    log = []
    _until(arm, [0.0, 0.05, -0.02], lambda i: log.append(i) or i.tip[1] > y_edge + 0.0045, 200)
    labels = np.array([np.argmax(i.sensation) for i in log])
    ys = np.array([i.tip[1] for i in log])
    assert np.all(labels[ys < y_edge - 0.008] == SURFACE)
    assert np.all(labels[(ys > y_edge - 0.003) & (ys < y_edge)] == EDGE)
    assert np.any(labels == EDGE)
    # Press back towards the table while going down: the side face is felt below the top.
    log = []
    _until(arm, [0.0, -0.01, -0.05], lambda i: log.append(i) or i.tip[2] < t.lo[2] - 0.03, 200)
    side = [i for i in log if t.lo[2] + 0.006 < i.tip[2] < top - 0.006]
    assert len(side) > 3
    for i in side:
        assert np.argmax(i.sensation) == SURFACE, (i.tip, i.sensation)
        assert abs(i.tip[1] - (y_edge + arm.tip_radius)) < 1.5e-3  # resting on the side face
    # Below the table's bottom: air (the last 10 mm of the descent are well below it).
    below = [i for i in log if i.tip[2] < t.lo[2] - 0.02]
    assert below and all(np.argmax(i.sensation) == AIR for i in below)
    # The workspace floor is real: the reference cannot drag the tip below it.
    for _ in range(100):
        info = arm.command([0.0, 0.0, -0.05])
    assert info.tip[2] >= scene.workspace.lo[2] - 2e-3


def test_reaching_a_corner_feels_corner_there(arm, scene):
    t = scene.table
    corner = np.array([t.hi[0], t.hi[1], scene.table_top])
    _land(arm, scene, (0.20, 0.30))
    log = []
    v = np.array([0.035, 0.035, -0.02])
    _until(arm, v, lambda i: log.append(i) or i.tip[0] > corner[0] + 0.002, 300)
    labels = np.array([np.argmax(i.sensation) for i in log])
    d_xy = np.array([np.max(corner[:2] - i.tip[:2]) for i in log])  # inward distance
    assert np.any(labels == CORNER)
    # Corner exactly where both inward distances are within the feature radius (5 mm).
    for lab, d, i in zip(labels, d_xy, log, strict=True):
        if lab == CORNER:
            assert d < scene.feature_radius + 0.002, i.tip
            assert np.linalg.norm(i.tip[:2] - corner[:2]) < 0.012
        if d > scene.feature_radius + 0.003:
            assert lab == SURFACE, (i.tip, i.sensation)


def test_touching_the_block_is_goal_touched_there_and_nowhere_else(arm, scene):
    g = scene.goal
    _land(arm, scene, (0.09, g.center[1]))
    log = []
    _until(arm, [0.05, 0.0, -0.02], lambda i: log.append(i) or i.goal_touched, 200)
    for i in log[:-1]:
        assert not i.goal_touched
        assert g.lo[0] - i.tip[0] - arm.tip_radius > 0.0015  # more than 1.5 mm away
    gap = g.lo[0] - log[-1].tip[0] - arm.tip_radius
    assert gap < 0.0025
    assert log[-1].sensation[AIR] == 0.0


def test_odometry_is_the_tip_displacement(arm, scene):
    arm.reset([0.0, -0.1, 0.12])
    x0 = arm.tip_position()
    odo = np.zeros(3)
    for k in range(100):
        v = np.array([0.05 * np.cos(k / 20), 0.05 * np.sin(k / 20), 0.01])
        odo += arm.command(v).odometry
    np.testing.assert_allclose(odo, arm.tip_position() - x0, atol=2e-4)
