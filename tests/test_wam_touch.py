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
def test_sensation_is_the_scenes_at_the_tip_unless_in_physical_contact(scene):
    """Out of physical contact the sensor's multinomial is Scene.sensation at the tip centre
    (what the filter's particles feel); in contact its contact weight is 1."""
    sensor = TouchSensor(scene, tip_radius=0.005)
    rng = np.random.default_rng(3)
    t = scene.table
    # Anywhere around the table and block, within 2 cm of the table's faces, and on it.
    pts = rng.uniform(t.lo - 0.02, t.hi + 0.02, size=(3000, 3))
    pts = pts[scene.signed_distance(pts) >= 0.0]
    on_top = np.column_stack([rng.uniform(t.lo[0] - 0.004, t.hi[0] + 0.004, 300),
                              rng.uniform(t.lo[1] - 0.004, t.hi[1] + 0.004, 300),
                              np.full(300, scene.table_top + 0.005)])
    on_top = on_top[scene.signed_distance(on_top) >= 0.0]
    pts = np.vstack([pts, on_top])
    ref = scene.sensation(pts)
    for p, r in zip(pts, ref, strict=True):
        sensor.reset()
        got, goal = sensor.update(p, np.zeros(2, dtype=bool), 0.0)
        np.testing.assert_allclose(got, r, atol=1e-12)
        assert goal == bool(scene.goal_touched(p[None])[0])
    # In physical contact (raw contact with the table): no air, same features.
    for p, r in zip(on_top, scene.sensation(on_top), strict=True):
        sensor.reset()
        got, _ = sensor.update(p, np.array([True, False]), 0.0)
        assert got[AIR] == 0.0
        np.testing.assert_allclose(got[:3], r[:3] / r[:3].sum(), atol=1e-9)


def test_debounce_holds_through_chatter_and_releases_after_lift_off(scene):
    sensor = TouchSensor(scene, tip_radius=0.005, hold_time=0.03)
    top = scene.table_top
    on = np.array([0.0, 0.0, top + 0.005])
    none = np.zeros(2, dtype=bool)
    # Sliding chatter: raw contact in every other 10 ms period; in between, the tip hops
    # 8 mm up, where the scene's proximity band alone would say air: still touching.
    assert scene.sensation((on + [0, 0, 0.008])[None])[0, AIR] > 0.9
    for k in range(40):
        t = 0.01 * (k + 1)
        touching = k % 2 == 0
        s, _ = sensor.update(on + [0, 0, 0.0 if touching else 0.008],
                             np.array([touching, False]), t)
        assert s[SURFACE] == pytest.approx(1.0), k
    # Lifted 2 cm: held for hold_time after the last raw contact, then the scene's air.
    last_raw = 0.39  # k = 38
    up = on + [0, 0, 0.02]
    for t in last_raw + 0.01 * np.arange(1, 7):
        s, _ = sensor.update(up, none, t)
        if t - last_raw > 0.03 + 1e-9:
            np.testing.assert_allclose(s, scene.sensation(up[None])[0], atol=1e-12)
            assert s[AIR] > 0.999
        else:
            assert s[AIR] == 0.0, t


def test_goal_touched_within_the_scenes_contact_distance_or_by_contact(scene):
    sensor = TouchSensor(scene, tip_radius=0.005)
    g = scene.goal
    y, z = g.center[1], g.center[2]
    near = np.array([g.lo[0] - scene.contact_distance + 0.001, y, z])
    far = np.array([g.lo[0] - scene.contact_distance - 0.002, y, z])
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


def test_the_contact_force_tells_a_side_face_from_the_top(arm, scene):
    """The force vector the lift reflex's wall trigger reads (reflexes.against_wall): sliding on
    the top it is the normal plus friction (within 17 degrees of vertical); resting against
    a side face below the rim, horizontal and pointing out of the table."""
    from blindsearch.control.reflexes import against_wall

    t = scene.table
    top, y_edge = scene.table_top, t.hi[1]
    _land(arm, scene, (0.0, 0.25))
    on_top = [arm.command([0.0, 0.05, -0.02]) for _ in range(60)]  # 3 cm along the top
    pressed = [i for i in on_top if i.contact_force > 0.5]
    assert len(pressed) > 30
    for i in pressed:
        f = i.contact_force_vector
        assert f[2] > 0.9 * np.linalg.norm(f), f  # pushes the tip up
        assert against_wall(f) is None
        assert np.linalg.norm(f) == pytest.approx(i.contact_force, rel=0.05)
    # Over the rim and down the side face, pressing back towards the table.
    _until(arm, [0.0, 0.05, -0.02], lambda i: i.tip[1] > y_edge + 0.0045, 200)
    log = []
    _until(arm, [0.0, -0.01, -0.05], lambda i: log.append(i) or i.tip[2] < t.lo[2] + 0.006, 200)
    side = [i for i in log if t.lo[2] + 0.006 < i.tip[2] < top - 0.006 and i.contact_force > 0.5]
    assert len(side) > 3
    for i in side:
        n = against_wall(i.contact_force_vector)
        assert n is not None, i.contact_force_vector
        assert n[1] > np.cos(np.radians(10.0)), n  # out of the +y face (friction tilts it)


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
    # On past the corner: off the table, air beyond it.
    for _ in range(60):
        info = arm.command(v)
    assert np.all(info.tip[:2] > corner[:2] + scene.contact_distance)
    assert info.sensation[AIR] > 0.999


def test_touching_the_block_is_goal_touched_there_and_nowhere_else(arm, scene):
    g = scene.goal
    _land(arm, scene, (0.09, g.center[1]))
    log = []
    _until(arm, [0.05, 0.0, -0.02], lambda i: log.append(i) or i.goal_touched, 200)
    cd = scene.contact_distance
    for i in log[:-1]:
        assert not i.goal_touched
        assert g.signed_distance(i.tip[None])[0] > cd
    # Touched on arrival within the scene's contact distance (one period = 0.5 mm of travel).
    assert g.signed_distance(log[-1].tip[None])[0] <= cd
    assert g.signed_distance(log[-1].tip[None])[0] > cd - 0.001


def test_odometry_is_the_tip_displacement(arm, scene):
    arm.reset([0.0, -0.1, 0.12])
    x0 = arm.tip_position()
    odo = np.zeros(3)
    for k in range(100):
        v = np.array([0.05 * np.cos(k / 20), 0.05 * np.sin(k / 20), 0.01])
        odo += arm.command(v).odometry
    np.testing.assert_allclose(odo, arm.tip_position() - x0, atol=2e-4)
