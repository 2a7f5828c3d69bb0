"""A simulated 7-DOF Barrett WAM with a probe, over the table of a scene.

Provenance
----------
Kinematics (standard Denavit-Hartenberg), masses, centres of mass, inertia tensors, joint
ranges and torque limits are Barrett Technology's published numbers ("WAM kinematics and
inertial specifications", Sept 2008; limits as in the common URDF), transcribed in
``shared/reference/wam7.md``. The MJCF is written here from those numbers: no third-party
model file and no mesh. Links are drawn as simple capsules (visual only, they do not
collide); the probe and its fingertip sphere collide with the table and the goal block.

Frames
------
The MuJoCo world frame **is the scene's table frame** (x away from the robot, z up, origin at
the table centre), so every position this module takes or returns is in the table frame and
no conversion is needed by callers. The robot's base mount stands on the -x side of the
table, facing its long side (wam7.md's recommended placement): the joint-1 axis is
``near_edge_distance`` (0.26 m) from the near (-x) edge, level with the table's centre in y,
and the base mount is ``top_height`` (0.03 m) below the table top.

Each body of link i has pos/quat equal to the fixed part of the previous DH transform,
``pos = (a, 0, d)`` and ``quat = Rot_x(alpha)``, and its hinge about the body z axis, so
``T_0i = T_base Tz(0.346) prod_j Rz(q_j) Tz(d_j) Tx(a_j) Rx(alpha_j)`` is reproduced exactly
(:func:`dh_frames`; tested to 1e-9 m). Link i's inertial parameters are given in DH frame i,
which sits at ``p = (a_i, 0, d_i)``, ``R = Rot_x(alpha_i)`` in body i: they are mapped as
``c = p + R com`` and ``I = R I R^T`` (``fullinertia``).

Modelling choices (not in Barrett's table; documented in docs/wam.md)
--------------------------------------------------------------------
* Probe: an aluminium rod along the tool z axis (tool plate alpha = +pi/2 after joint 7, so
  tool z is the joint-7 axis), ``probe_length`` long from the tool plate to the centre of a
  ``tip_radius`` sphere, 60 g in all. The **tip position** is the sphere's centre.
* Reflected motor inertia (``armature``) and a little viscous joint friction: the WAM's
  motors drive through cable reductions, so each joint carries rotor inertia that the link
  table omits. Without it the 5-80 g wrist links are so light that the Cartesian damping,
  mapped through J^T D J, makes a 1 kHz explicit control loop unstable.
* Contact: fingertip/probe against table/goal with friction ``friction`` (0.3, aluminium on
  wood or laminate), elliptic friction cones and a soft, over-damped contact (solref
  0.05 s, damping ratio 2). Sliding with friction makes the fingertip hop (the contact
  flickers at ~100 Hz, wam7.md): a property of MuJoCo's soft frictional contact (a free
  point mass pressed the same way hops too), independent of the controller's gains and of
  the simulation rate. With MuJoCo's default contact the tip was out of contact in 47 % of
  the steps at 5 cm/s; with this one 12 %, and the 10 ms mean force stays within 1.3x its
  mean (docs/wam.md). The touch sensor debounces what remains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from blindsearch.control.arm import StepInfo, wall_contact
from blindsearch.scene import Scene

# --------------------------------------------------------------------------- Barrett's numbers
SHOULDER_HEIGHT = 0.346
"""Height (m) of DH frame 0 (the shoulder) above the base mount."""

DH_ALPHA = np.array([-np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2,
                     -np.pi / 2])
DH_A = np.array([0.0, 0.0, 0.045, -0.045, 0.0, 0.0, 0.0])
DH_D = np.array([0.0, 0.0, 0.55, 0.0, 0.30, 0.0, 0.0609])
TOOL_ALPHA = np.pi / 2
"""Tool plate: a further Rot_x(+pi/2) after joint 7 (tool z = joint-7 axis, pointing out)."""

LINK_MASSES = np.array([10.7677, 3.8749, 1.8023, 2.1727, 0.3566, 0.4092, 0.0755])
LINK_COMS = np.array([
    [-0.00443, 0.12189, -0.00066],
    [-0.00237, 0.03106, 0.01542],
    [-0.03826, 0.20751, 0.00003],
    [0.00553, 0.0000682, 0.11928],
    [0.0000548, 0.02886, 0.00148],
    [-0.0000592, -0.01686, 0.02419],
    [0.000148, 0.0000725, -0.00335],
])
# Ixx, Iyy, Izz, Ixy, Ixz, Iyz (kg m^2) about the centre of mass, in DH frame i.
LINK_INERTIAS = np.array([
    [0.13488, 0.11328, 0.09046, -0.00213, -0.000125, 0.000686],
    [0.02141, 0.01378, 0.01559, 0.000272, 0.0000246, -0.00182],
    [0.05911, 0.003246, 0.05927, -0.002496, 0.0000074, -0.0000177],
    [0.010675, 0.010587, 0.00282, 0.000045, -0.001356, -0.00011],
    [0.000371, 0.000194, 0.000382, -0.00000008, -0.00000003, -0.0000161],
    [0.000549, 0.000238, 0.000451, 0.00000019, -0.0000001, -0.0000443],
    [0.0000391, 0.0000388, 0.0000761, 0.00000019, 0.0, 0.0],
])
JOINT_RANGES = np.array([
    [-2.6, 2.6], [-1.985, 1.985], [-2.8, 2.8], [-0.9, np.pi], [-4.8, 1.3],
    [-1.5707, 1.5707], [-2.95, 2.95],
])
TORQUE_LIMITS = np.array([60.0, 60.0, 45.0, 20.0, 5.0, 5.0, 5.0])
"""Actuator clip (N m): the URDF efforts. Barrett's own joint controllers use 25, 20, 15, 15, 5,
5, 5; the URDF values are the motors' peak torques, which the impedance controller may use."""

HOME_Q = np.array([0.0, 0.828, 0.0, 2.215, 0.0, 0.099, 0.0])
"""Probe down, tip 0.15 m above the table centre for the recommended placement (wam7.md);
every joint >= 0.9 rad from its limits. The controller's nullspace posture."""

# --------------------------------------------------------------------------- modelling choices
ARMATURE = np.array([0.10, 0.10, 0.05, 0.05, 0.005, 0.005, 0.002])
"""Reflected rotor inertia (kg m^2) per joint: an assumption (see the module docstring)."""
JOINT_DAMPING = np.array([0.5, 0.5, 0.3, 0.3, 0.05, 0.05, 0.02])
"""Viscous joint friction (N m s/rad): an assumption, small against the controller's damping."""
PROBE_MASS = 0.05
TIP_MASS = 0.01
PROBE_RADIUS = 0.004


@dataclass(frozen=True)
class Placement:
    """Where the base mount stands relative to the table (wam7.md, recommended default).

    Attributes
    ----------
    near_edge_distance : float
        Horizontal distance (m) from the joint-1 axis to the table's near (-x) edge.
    top_height : float
        Height (m) of the table top above the base mount.
    """

    near_edge_distance: float = 0.26
    top_height: float = 0.03

    def base_position(self, scene: Scene) -> np.ndarray:
        """(3,) base-mount position in the table frame."""
        t = scene.table
        return np.array([t.lo[0] - self.near_edge_distance, t.center[1],
                         scene.table_top - self.top_height])


# --------------------------------------------------------------------------- DH kinematics
def _rot_x(alpha: float) -> np.ndarray:
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def dh_transform(theta: float, alpha: float, a: float, d: float) -> np.ndarray:
    """4x4 standard DH transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array([
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0.0, sa, ca, d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def dh_frames(q: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """(9, 4, 4) DH frames 0..7 and the tool plate, in the frame of ``base`` (4x4; default: the
    base mount). Frame 0 is the shoulder, 0.346 m above the mount."""
    q = np.asarray(q, dtype=float)
    T = np.eye(4) if base is None else np.asarray(base, dtype=float).copy()
    T = T @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, SHOULDER_HEIGHT], [0, 0, 0, 1.0]])
    out = [T]
    for i in range(7):
        T = T @ dh_transform(q[i], DH_ALPHA[i], DH_A[i], DH_D[i])
        out.append(T)
    T = T @ dh_transform(0.0, TOOL_ALPHA, 0.0, 0.0)
    out.append(T)
    return np.array(out)


def dh_tip(q: np.ndarray, probe_length: float = 0.15, base: np.ndarray | None = None
           ) -> np.ndarray:
    """(3,) fingertip-centre position from the DH chain: ``probe_length`` along tool z."""
    T = dh_frames(q, base)[-1]
    return T[:3, 3] + probe_length * T[:3, 2]


def arm_points(q: np.ndarray, scene: Scene, probe_length: float = 0.15,
               placement: Placement | None = None) -> np.ndarray:
    """Points to draw the arm as a polyline (a viewer needs no MuJoCo), table frame.

    Returns
    -------
    (10, 3) array
        The base mount, the origins of DH frames 0 (shoulder) to 7 (tool plate; the tool
        frame only rotates it) and the fingertip centre.
    """
    base = np.eye(4)
    base[:3, 3] = (placement or Placement()).base_position(scene)
    F = dh_frames(q, base)
    tip = F[-1][:3, 3] + probe_length * F[-1][:3, 2]
    return np.vstack([base[:3, 3], F[:8, :3, 3], tip])


# --------------------------------------------------------------------------- MJCF
def _quat_x(alpha: float) -> tuple[float, float, float, float]:
    return (float(np.cos(alpha / 2)), float(np.sin(alpha / 2)), 0.0, 0.0)


def _f(v) -> str:
    """Numbers in full precision so that MuJoCo's FK matches the DH chain to ~1e-15."""
    return " ".join(repr(float(x)) for x in np.atleast_1d(v))


def build_mjcf(scene: Scene, *, probe_length: float = 0.15, tip_radius: float = 0.005,
               sim_rate: float = 1000.0, placement: Placement | None = None,
               friction: float = 0.3) -> str:
    """The MJCF (XML string) of the WAM with its probe over ``scene``'s table and goal block.

    The world frame is the table frame. Geom names: ``table``, ``goal``, ``probe``, ``tip``;
    site ``tip`` at the fingertip centre; joints ``j1``..``j7``; motors ``m1``..``m7``.
    """
    placement = placement or Placement()
    base = placement.base_position(scene)
    link_rgba = "0.75 0.75 0.78 1"
    parts: list[str] = []
    # Body i+1 is placed by the fixed part of DH transform i (pos (a,0,d), quat Rx(alpha)).
    for i in range(7):
        if i == 0:
            pos, quat = (0.0, 0.0, SHOULDER_HEIGHT), (1.0, 0.0, 0.0, 0.0)
        else:
            pos, quat = (DH_A[i - 1], 0.0, DH_D[i - 1]), _quat_x(DH_ALPHA[i - 1])
        R = _rot_x(DH_ALPHA[i])
        p = np.array([DH_A[i], 0.0, DH_D[i]])
        com = p + R @ LINK_COMS[i]
        Ixx, Iyy, Izz, Ixy, Ixz, Iyz = LINK_INERTIAS[i]
        I_dh = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
        I_b = R @ I_dh @ R.T
        full = (I_b[0, 0], I_b[1, 1], I_b[2, 2], I_b[0, 1], I_b[0, 2], I_b[1, 2])
        lo, hi = JOINT_RANGES[i]
        # Visual capsule from the joint to the next DH frame's origin (a ball if they meet).
        rad = (0.06, 0.06, 0.045, 0.04, 0.035, 0.03, 0.025)[i]
        if np.linalg.norm(p) > 1e-9:
            vis = (f'<geom type="capsule" fromto="0 0 0 {_f(p)}" size="{rad}" '
                   f'contype="0" conaffinity="0" group="1" rgba="{link_rgba}"/>')
        else:
            vis = (f'<geom type="sphere" size="{rad}" contype="0" conaffinity="0" group="1" '
                   f'rgba="{link_rgba}"/>')
        parts.append(
            f'<body name="link{i + 1}" pos="{_f(pos)}" quat="{_f(quat)}">'
            f'<joint name="j{i + 1}" type="hinge" axis="0 0 1" range="{_f((lo, hi))}" '
            f'limited="true" armature="{float(ARMATURE[i])!r}" '
            f'damping="{float(JOINT_DAMPING[i])!r}"/>'
            f'<inertial pos="{_f(com)}" mass="{float(LINK_MASSES[i])!r}" fullinertia="{_f(full)}"/>'
            f'{vis}'
        )
    # Tool plate frame = DH frame 7 then Rx(+pi/2): both rotate about x, so the net quat is
    # Rot_x(alpha7 + pi/2) = identity; pos (a7, 0, d7).
    tool_pos = np.array([DH_A[6], 0.0, DH_D[6]])
    tool_quat = _quat_x(DH_ALPHA[6] + TOOL_ALPHA)
    L = float(probe_length)
    r = float(tip_radius)
    probe = (
        f'<body name="probe" pos="{_f(tool_pos)}" quat="{_f(tool_quat)}">'
        f'<site name="tool" pos="0 0 0" size="0.005"/>'
        f'<geom name="probe" type="capsule" fromto="0 0 0.01 0 0 {L - r!r}" '
        f'size="{PROBE_RADIUS!r}" mass="{PROBE_MASS!r}" rgba="0.3 0.3 0.35 1" '
        f'contype="1" conaffinity="0" friction="{friction!r} 0.005 0.0001"/>'
        f'<geom name="tip" type="sphere" pos="0 0 {L!r}" size="{r!r}" mass="{TIP_MASS!r}" '
        f'rgba="0.9 0.2 0.1 1" contype="1" conaffinity="0" '
        f'friction="{friction!r} 0.005 0.0001"/>'
        f'<site name="tip" pos="0 0 {L!r}" size="0.002"/>'
        '</body>'
    )
    chain = "".join(parts) + probe + "</body>" * 7
    t, g = scene.table, scene.goal
    xml = f"""<mujoco model="wam7_probe">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{1.0 / sim_rate!r}" integrator="implicitfast" cone="elliptic"
          gravity="0 0 -9.81"/>
  <visual><global offwidth="1280" offheight="960"/></visual>
  <default><geom solref="0.05 2" solimp="0.95 0.99 0.001"/></default>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1" directional="true"/>
    <geom name="table" type="box" pos="{_f(t.center)}" size="{_f(t.half)}"
          rgba="0.55 0.42 0.3 1" contype="0" conaffinity="1" friction="{friction!r} 0.005 0.0001"/>
    <geom name="goal" type="box" pos="{_f(g.center)}" size="{_f(g.half)}"
          rgba="0.2 0.6 0.25 1" contype="0" conaffinity="1" friction="{friction!r} 0.005 0.0001"/>
    <body name="base" pos="{_f(base)}">
      <geom type="cylinder" size="0.08 0.05" pos="0 0 0.05" contype="0" conaffinity="0"
            group="1" rgba="0.75 0.75 0.78 1"/>
      {chain}
    </body>
  </worldbody>
  <actuator>
    {"".join(f'<motor name="m{i + 1}" joint="j{i + 1}" ctrlrange="{_f((-lim, lim))}"/>'
             for i, lim in enumerate(TORQUE_LIMITS))}
  </actuator>
</mujoco>
"""
    return xml


# --------------------------------------------------------------------------- inverse kinematics
@dataclass(frozen=True)
class IKResult:
    """A numerical IK solution: joint angles, residual position error (m), probe tilt (rad)."""

    q: np.ndarray
    error: float
    tilt: float
    iterations: int

    @property
    def tilt_deg(self) -> float:
        return float(np.degrees(self.tilt))


def solve_ik(model, data, site_id: int, target: np.ndarray, q0: np.ndarray | None = None,
             *, q_posture: np.ndarray = HOME_Q, tilt_weight: float = 0.03,
             posture_weight: float = 1e-3, limit_margin: float = 0.02) -> IKResult:
    """Fingertip at ``target`` with the probe as close to straight down as reachable.

    Bounded nonlinear least squares (``scipy.optimize.least_squares``, trust region
    reflective, analytic Jacobian) over the joint angles, within their ranges shrunk by
    ``limit_margin`` (rad), on the residual ``[x_tip - target; w_t (a - a_down);
    w_q (q - q_posture)]`` where ``a`` is the probe axis. The small weights make the
    position the priority: the probe tilts only as far as the position needs, and the
    posture term only picks among the redundant solutions. A second pass with the weights
    divided by 100 polishes the position where vertical is out of reach. ``data`` is used
    as scratch: pass an MjData that is not being simulated.
    """
    import mujoco
    from scipy.optimize import least_squares

    nv = model.nv
    lo = model.jnt_range[:nv, 0] + limit_margin
    hi = model.jnt_range[:nv, 1] - limit_margin
    target = np.asarray(target, dtype=float)
    down = np.array([0.0, 0.0, -1.0])
    jacp = np.zeros((3, nv))
    jacr = np.zeros((3, nv))
    r = np.zeros(6 + nv)
    jac = np.zeros((6 + nv, nv))
    q_post = np.asarray(q_posture, dtype=float)

    def kin(q):
        data.qpos[:nv] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)

    def make(wt, wq):
        def fun(q):
            kin(q)
            axis = data.site_xmat[site_id].reshape(3, 3)[:, 2]
            r[:3] = data.site_xpos[site_id] - target
            r[3:6] = wt * (axis - down)
            r[6:] = wq * (q - q_post)
            return r.copy()

        def dfun(q):
            kin(q)
            axis = data.site_xmat[site_id].reshape(3, 3)[:, 2]
            mujoco.mj_jacSite(model, data, jacp, jacr, site_id)
            jac[:3] = jacp
            # d(axis)/dq = omega x axis per unit joint rate = -[axis]x jacr
            jac[3:6] = wt * np.cross(jacr.T, axis).T
            jac[6:] = wq * np.eye(nv)
            return jac.copy()

        return fun, dfun

    seeds = [np.asarray(HOME_Q if q0 is None else q0, dtype=float)]
    if q0 is not None:
        seeds.append(np.asarray(q_post, dtype=float))
    best = None
    nfev = 0
    for seed in seeds:
        q = np.clip(seed, lo, hi)
        for wt, wq in ((tilt_weight, posture_weight),
                       (tilt_weight / 100, posture_weight / 100)):
            fun, dfun = make(wt, wq)
            sol = least_squares(fun, q, jac=dfun, bounds=(lo, hi), method="trf",
                                xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
            q = sol.x
            nfev += sol.nfev
        kin(q)
        err = float(np.linalg.norm(data.site_xpos[site_id] - target))
        axis = data.site_xmat[site_id].reshape(3, 3)[:, 2]
        tilt = float(np.arccos(np.clip(-axis[2], -1.0, 1.0)))
        if best is None or (err, tilt) < (best.error, best.tilt):
            best = IKResult(q=q.copy(), error=err, tilt=tilt, iterations=nfev)
        if err < 1e-6:
            break
    return best


# --------------------------------------------------------------------------- the arm
class WamArm:
    """The simulated WAM with its probe over ``scene``: velocity in, touch and odometry out.

    Parameters
    ----------
    scene : Scene
        Table and goal block become MuJoCo boxes; the table frame is the world frame.
    control_rate : float
        Rate (Hz) of :meth:`command`; must divide ``sim_rate``.
    sim_rate : float
        MuJoCo's rate (Hz); the impedance controller runs at every step.
    probe_length : float
        From the tool plate to the fingertip centre (m).
    tip_radius : float
        Fingertip sphere radius (m).
    gains : ImpedanceGains, optional
        Controller gains and limits (contact force limit, tilt limit).
    placement : Placement, optional
        Base position relative to the table (wam7.md's recommended default).
    hold_time : float
        How long (s) a raw fingertip contact holds "in contact" (see
        :class:`~blindsearch.control.touch.TouchSensor`).
    friction : float
        Sliding friction coefficient of the fingertip on the table and block.
    """

    def __init__(self, scene: Scene, control_rate: float = 100.0, sim_rate: float = 1000.0,
                 probe_length: float = 0.15, *, tip_radius: float = 0.005,
                 gains=None, placement: Placement | None = None,
                 hold_time: float = 0.03,
                 friction: float = 0.3):
        import mujoco

        from blindsearch.control.impedance import ImpedanceController, ImpedanceGains
        from blindsearch.control.touch import Odometer, TouchSensor

        ratio = sim_rate / control_rate
        if control_rate <= 0 or sim_rate <= 0 or abs(ratio - round(ratio)) > 1e-9 or ratio < 1:
            raise ValueError(f"sim_rate ({sim_rate}) must be a positive multiple of "
                             f"control_rate ({control_rate})")
        self.scene = scene
        self.control_rate = float(control_rate)
        self.sim_rate = float(sim_rate)
        self.n_substeps = int(round(ratio))
        self.probe_length = float(probe_length)
        self.tip_radius = float(tip_radius)
        self.placement = placement or Placement()
        self.xml = build_mjcf(scene, probe_length=probe_length, tip_radius=tip_radius,
                              sim_rate=sim_rate, placement=self.placement, friction=friction)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self._scratch = mujoco.MjData(self.model)
        m = self.model
        self.site_id = m.site("tip").id
        self.tip_geom = m.geom("tip").id
        self.probe_geom = m.geom("probe").id
        self.box_geoms = (m.geom("table").id, m.geom("goal").id)
        ws = scene.workspace
        self.gains = gains or ImpedanceGains()
        self.controller = ImpedanceController(m, self.data, self.site_id, HOME_Q, self.gains,
                                              workspace=(ws.lo, ws.hi))
        self.touch = TouchSensor(scene, tip_radius=tip_radius, hold_time=hold_time)
        self.odometer = Odometer()
        self._f6 = np.zeros(6)
        self._fw = np.zeros(3)
        self._jacp = np.zeros((3, m.nv))
        self._raw = np.zeros(2, dtype=bool)
        self._bad_qacc = 0
        self.reset(None, q=HOME_Q)

    # ----------------------------------------------------------------- state
    @property
    def q(self) -> np.ndarray:
        return self.data.qpos.copy()

    @property
    def time(self) -> float:
        return float(self.data.time)

    def tip_position(self) -> np.ndarray:
        """(3,) fingertip centre, table frame."""
        return self.data.site_xpos[self.site_id].copy()

    def tip_velocity(self) -> np.ndarray:
        """(3,) fingertip velocity J(q) qdot (m/s)."""
        import mujoco

        mujoco.mj_jacSite(self.model, self.data, self._jacp, None, self.site_id)
        return self._jacp @ self.data.qvel

    def tilt(self) -> float:
        """Probe tilt from straight down (rad)."""
        axis = self.data.site_xmat[self.site_id].reshape(3, 3)[:, 2]
        return float(np.arccos(np.clip(-axis[2], -1.0, 1.0)))

    # ----------------------------------------------------------------- placing the arm
    def clear_of_solids(self, tip_position: np.ndarray) -> np.ndarray:
        """``tip_position`` moved out of the solids (along the nearest face's normal) so the
        fingertip sphere does not start inside one; unchanged when already clear."""
        p = np.array(tip_position, dtype=float)
        r = self.tip_radius
        # Two passes: leaving the goal block may land within r of the table it stands on.
        for b in self.scene.boxes + self.scene.boxes:
            s = b.inward(p[None])[0]
            if np.all(s > -r):  # within r of the box (or inside)
                outside = np.minimum(s, 0.0)
                if np.any(outside < 0):
                    d = np.linalg.norm(outside)
                    if d >= r:
                        continue
                # push out along the face with the smallest inward distance (+ r)
                a = int(np.argmin(s))
                sign = 1.0 if p[a] >= b.center[a] else -1.0
                p[a] = b.center[a] + sign * (b.half[a] + r)
        return p

    def solve_ik(self, tip_position: np.ndarray, q0: np.ndarray | None = None) -> IKResult:
        """Joint angles putting the fingertip at ``tip_position`` (probe near vertical)."""
        res = solve_ik(self.model, self._scratch, self.site_id, tip_position,
                       q0=self.data.qpos if q0 is None else q0)
        if res.error > 1e-4 or res.tilt > np.radians(self.gains.max_tilt_deg):
            # Retry from the home posture before giving up (a far seed can end in a fold).
            res2 = solve_ik(self.model, self._scratch, self.site_id, tip_position, q0=HOME_Q)
            if (res2.error, res2.tilt) < (res.error, res.tilt):
                res = res2
        return res

    def _place(self, q: np.ndarray) -> None:
        import mujoco

        d = self.data
        d.qpos[:] = q
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        d.qacc_warmstart[:] = 0.0
        d.ctrl[:] = 0.0
        mujoco.mj_forward(self.model, d)
        self._bad_qacc = int(d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
        self.controller.reset(d.site_xpos[self.site_id])
        # The nullspace posture is the placed posture (the IK's choice among the redundant
        # solutions, itself drawn towards HOME_Q): a posture the arm is not in would start a
        # nullspace motion, whose velocity-product term J' qdot (not compensated by a plain
        # impedance law) pushes the tip by ~1 mm.
        self.controller.q_posture[:] = q
        self.touch.reset()
        self.odometer.take()

    def reset(self, tip_position: np.ndarray | None, q: np.ndarray | None = None) -> IKResult:
        """Put the fingertip at ``tip_position`` (numerical IK), at rest, time 0.

        ``q`` seeds the IK; with ``tip_position=None`` the arm is placed at ``q`` itself.
        Raises :class:`~blindsearch.errors.BadInput` (a ValueError) when the point is out of
        reach within the tilt limit; the arm is then left as it was.
        """
        if tip_position is None:
            qq = np.array(HOME_Q if q is None else q, dtype=float)
            self._place(qq)
            res = IKResult(qq, 0.0, self.tilt(), 0)
        else:
            res = self.teleport(tip_position, q0=q)
        self.data.time = 0.0
        return res

    def teleport(self, tip_position: np.ndarray, q0: np.ndarray | None = None) -> IKResult:
        """Move the true arm instantly so the fingertip is at ``tip_position`` (at rest); the
        fault injection of the closed loop. Time goes on; past contacts are forgotten.
        A target closer than the fingertip radius to a solid is first moved out of it
        (:meth:`clear_of_solids`). Raises BadInput (a ValueError) when out of reach."""
        from blindsearch.errors import BadInput

        target = self.clear_of_solids(tip_position)
        res = self.solve_ik(target, q0)
        if res.error > 1e-4:
            raise BadInput(f"tip position {np.round(target, 4).tolist()} is out of the "
                             f"arm's reach (IK residual {res.error * 1000:.1f} mm)")
        if res.tilt > np.radians(self.gains.max_tilt_deg) + 1e-9:
            raise BadInput(f"tip position {np.round(target, 4).tolist()} needs a probe tilt "
                             f"of {res.tilt_deg:.1f} deg (limit {self.gains.max_tilt_deg})")
        self._place(res.q)
        return res

    # ----------------------------------------------------------------- one control period
    def command(self, v_cmd: np.ndarray) -> StepInfo:
        """Run one control period with commanded tip velocity ``v_cmd`` (m/s, table frame)."""
        import mujoco

        m, d = self.model, self.data
        v = np.asarray(v_cmd, dtype=float)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ValueError(f"v_cmd must be 3 finite numbers, got {v_cmd!r}")
        dt = m.opt.timestep
        tip_g, probe_g = self.tip_geom, self.probe_geom
        tg, gg = self.box_geoms
        self._raw[:] = False
        f_sum = 0.0
        f_max = 0.0
        fv_sum = np.zeros(3)
        for _ in range(self.n_substeps):
            mujoco.mj_step1(m, d)
            self.controller.compute(v)
            self.odometer.add(self.controller.xdot, dt)
            mujoco.mj_step2(m, d)
            f = 0.0
            if d.ncon:
                # Net force of the table/block on the probe (what a force sensor at the
                # tool plate would read), summed over contacts in world coordinates.
                fw = self._fw
                fw[:] = 0.0
                g1s, g2s = d.contact.geom1, d.contact.geom2
                for i in range(d.ncon):
                    g1, g2 = g1s[i], g2s[i]
                    if g1 == tip_g or g2 == tip_g:
                        other = g2 if g1 == tip_g else g1
                        if other == tg:
                            self._raw[0] = True
                        elif other == gg:
                            self._raw[1] = True
                    elif not (g1 == probe_g or g2 == probe_g):
                        continue
                    mujoco.mj_contactForce(m, d, i, self._f6)
                    # Contact frame rows: normal (geom1 -> geom2), two tangents. The force
                    # acts on geom2; flip it when the arm's geom is geom1.
                    sign = 1.0 if (g2 == tip_g or g2 == probe_g) else -1.0
                    fw += sign * (self._f6[:3] @ d.contact.frame[i].reshape(3, 3))
                f = math.sqrt(fw[0] * fw[0] + fw[1] * fw[1] + fw[2] * fw[2])
                fv_sum += fw
            f_sum += f
            f_max = max(f_max, f)
        # MuJoCo resets a diverged simulation silently to the model's qpos0: refuse instead.
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > self._bad_qacc:
            raise RuntimeError("the WAM simulation diverged (bad qacc); lower the gains or "
                               "raise sim_rate")
        # Sensation from the state at the end of the period (needs fresh kinematics).
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        tip = d.site_xpos[self.site_id].copy()
        sensation, goal = self.touch.update(tip, self._raw, float(d.time))
        c = self.controller
        return StepInfo(sensation=sensation, goal_touched=goal,
                        contact_force=f_sum / self.n_substeps, odometry=self.odometer.take(),
                        q=d.qpos.copy(), tip=tip, contact_force_max=f_max, tilt=self.tilt(),
                        contact_force_vector=fv_sum / self.n_substeps,
                        at_bound=wall_contact(c.x_ref, v, c.ws_lo, c.ws_hi))
