"""The WAM's MJCF against the DH chain it was written from, and the reach of the placement."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from blindsearch.control.wam import (
    HOME_Q,
    JOINT_RANGES,
    LINK_COMS,
    LINK_INERTIAS,
    LINK_MASSES,
    TORQUE_LIMITS,
    Placement,
    build_mjcf,
    dh_frames,
    dh_tip,
)
from blindsearch.scene import Scene


@pytest.fixture(scope="module")
def scene() -> Scene:
    return Scene.default()


@pytest.fixture(scope="module")
def model(scene):
    return mujoco.MjModel.from_xml_string(build_mjcf(scene))


def _base(scene: Scene) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = Placement().base_position(scene)
    return T


def test_forward_kinematics_matches_dh_chain(scene, model):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    base = _base(scene)
    tip = model.site("tip").id
    worst_pos = worst_rot = worst_com = worst_inertia = 0.0
    for _ in range(200):
        q = rng.uniform(JOINT_RANGES[:, 0], JOINT_RANGES[:, 1])
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        frames = dh_frames(q, base)
        for i in range(7):
            # Body i+1's frame is DH frame i rotated by q_(i+1) about its z (the joint axis):
            # same origin, same z axis.
            b = model.body(f"link{i + 1}").id
            worst_pos = max(worst_pos, np.abs(data.xpos[b] - frames[i][:3, 3]).max())
            R = data.xmat[b].reshape(3, 3)
            worst_rot = max(worst_rot, np.abs(R[:, 2] - frames[i][:3, 2]).max())
            # Link i+1's centre of mass and inertia are given in DH frame i+1.
            F = frames[i + 1]
            worst_com = max(worst_com, np.abs(data.xipos[b] - (F[:3, :3] @ LINK_COMS[i]
                                                              + F[:3, 3])).max())
            Ixx, Iyy, Izz, Ixy, Ixz, Iyz = LINK_INERTIAS[i]
            I_dh = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
            Ri = data.ximat[b].reshape(3, 3)
            I_world = Ri @ np.diag(model.body_inertia[b]) @ Ri.T
            worst_inertia = max(worst_inertia,
                                np.abs(I_world - F[:3, :3] @ I_dh @ F[:3, :3].T).max())
        # The tool frame = DH frame 7 followed by the tool plate's Rot_x(+pi/2).
        R_tool = data.site_xmat[model.site("tool").id].reshape(3, 3)
        worst_rot = max(worst_rot, np.abs(R_tool - frames[-1][:3, :3]).max())
        worst_pos = max(worst_pos, np.abs(data.site_xpos[tip] - dh_tip(q, 0.15, base)).max())
    assert worst_pos < 1e-9
    assert worst_rot < 1e-9
    assert worst_com < 1e-9
    assert worst_inertia < 1e-9


def test_model_carries_barretts_parameters(model):
    # Body masses are Barrett's link masses (the probe is a separate body).
    for i, mass in enumerate(LINK_MASSES):
        assert model.body_mass[model.body(f"link{i + 1}").id] == pytest.approx(mass)
    np.testing.assert_allclose(model.actuator_ctrlrange[:, 1], TORQUE_LIMITS)
    np.testing.assert_allclose(model.jnt_range, JOINT_RANGES)
    # Inertia tensors: the principal moments are invariant under the frame change.
    for i in range(7):
        Ixx, Iyy, Izz, Ixy, Ixz, Iyz = LINK_INERTIAS[i]
        expected = np.sort(np.linalg.eigvalsh(np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz],
                                                        [Ixz, Iyz, Izz]])))
        got = np.sort(model.body_inertia[model.body(f"link{i + 1}").id])
        np.testing.assert_allclose(got, expected, rtol=1e-6)


def test_home_posture_is_probe_down_over_table_centre(scene, model):
    data = mujoco.MjData(model)
    data.qpos[:] = HOME_Q
    mujoco.mj_kinematics(model, data)
    tip = data.site_xpos[model.site("tip").id]
    axis = data.site_xmat[model.site("tip").id].reshape(3, 3)[:, 2]
    # wam7.md: tool down, tip 0.15 m above the table centre (to the quoted 3 decimals).
    np.testing.assert_allclose(tip, [0.0, 0.0, scene.table_top + 0.15], atol=2e-3)
    assert np.degrees(np.arccos(-axis[2])) < 0.5


def test_whole_table_and_margin_reachable_with_probe_within_20_degrees(scene, model):
    """Every point of a grid over the table top and 3 cm beyond its edges, from resting on
    the top up to 0.2 m above it, is reached by numerical IK with the probe tilted at most
    20 degrees, inside the joint ranges and with no link frame low over the table. The tip
    is checked with the DH chain, independently of the MuJoCo model the IK used."""
    from blindsearch.control.wam import solve_ik

    data = mujoco.MjData(model)
    site = model.site("tip").id
    base = _base(scene)
    t, top, r = scene.table, scene.table_top, 0.005
    xs = np.linspace(t.lo[0] - 0.03, t.hi[0] + 0.03, 7)
    ys = np.linspace(t.lo[1] - 0.03, t.hi[1] + 0.03, 9)
    zs = top + r + np.array([0.0, 0.1, 0.2])
    tilts = []
    for z in zs:
        for x in xs:
            for y in ys:
                target = np.array([x, y, z])
                res = solve_ik(model, data, site, target)
                assert np.linalg.norm(dh_tip(res.q, 0.15, base) - target) < 1e-4, target
                assert res.tilt_deg <= 20.0, (target, res.tilt_deg)
                assert np.all(res.q >= JOINT_RANGES[:, 0]) and np.all(res.q <= JOINT_RANGES[:, 1])
                frames = dh_frames(res.q, base)
                assert frames[2:8, 2, 3].min() > top + 0.09, target  # elbow to wrist
                tilts.append(res.tilt_deg)
    # The grid does include points where a vertical probe is out of reach.
    assert max(tilts) > 1.0


def test_any_scene_builds_its_own_table_block_and_placement(scene):
    """A scene with another table and block: the MJCF carries exactly its boxes, the base
    stands 0.26 m before its near edge and 0.03 m below its top, and the arm lands on it."""
    from blindsearch.control.wam import WamArm, arm_points
    from blindsearch.scene import SURFACE, Box

    other = scene.with_params(table=Box((0.05, -0.04, 0.01), (0.4, 0.6, 0.04)),
                              goal=Box((0.1, 0.1, 0.045), (0.04, 0.05, 0.03)))
    arm = WamArm(other)
    m = arm.model
    for name, box in (("table", other.table), ("goal", other.goal)):
        g = m.geom(name)
        np.testing.assert_allclose(g.pos, box.center, atol=1e-15)
        np.testing.assert_allclose(g.size, box.half, atol=1e-15)
    base = m.body("base").pos
    np.testing.assert_allclose(base, [other.table.lo[0] - 0.26, other.table.center[1],
                                      other.table_top - 0.03], atol=1e-15)
    arm.reset([0.05, -0.04, other.table_top + 0.03])
    for _ in range(120):
        info = arm.command([0.0, 0.0, -0.05])
    assert info.sensation[SURFACE] == pytest.approx(1.0)
    assert info.tip[2] == pytest.approx(other.table_top + arm.tip_radius, abs=1e-3)
    # The drawing polyline (DH, no MuJoCo) ends at MuJoCo's fingertip.
    pts = arm_points(info.q, other)
    np.testing.assert_allclose(pts[-1], info.tip, atol=1e-9)
    np.testing.assert_allclose(pts[0], base, atol=1e-15)
