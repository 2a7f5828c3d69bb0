"""Cartesian impedance control of the WAM's fingertip (in the style of kevinzakka/mjctrl).

One call of :meth:`ImpedanceController.compute` per simulation step (1 kHz), between
``mj_step1`` and ``mj_step2`` so the Jacobian, mass matrix and bias forces belong to the state
being integrated::

    x_ref <- x_ref + v_cmd dt, clipped to the workspace and to the leash |x_ref - x|_i <= e_max
    F_pos = K (x_ref - x) + D (xdot_ref - xdot)                    (3,)  N
    F_rot = P [k_r theta u + k_lim (theta - tilt_max)+ u - d_r omega]  (2,)  N m
    tau   = J^T [F_pos; F_rot] + N^T M (k_q (q_0 - q) - d_q qdot) + qfrc_bias, clipped

* Task: tip position (3) and the probe's **direction** (2: rotations perpendicular to the
  probe axis, ``P`` is 2x3). Rotation about the probe axis is left to the posture term, so
  the 7-DOF arm keeps two redundant degrees of freedom.
* Orientation: a weak spring ``k_r`` pulls the probe towards straight down (``u theta`` is the
  rotation vector from the probe axis to -z); tilt is *allowed*, because with the probe held
  exactly vertical no placement reaches the whole table (wam7.md), but beyond the named
  ``max_tilt`` (30 degrees by default, see ImpedanceGains) a stiff spring ``k_lim`` pushes
  back.
* The reference is integrated from the commanded velocity and **leashed**: without the leash
  a velocity command into the table winds the reference down without bound and the normal
  force grows with it (85 N measured in a prototype). The leash is per axis (a box,
  ``|x_ref - x|_i <= e_max``), not a ball: with a ball, pressing down shortens the
  tangential lead, so the tip slid slower than commanded (by mu * |v_z|) and stalled when
  the downward command exceeded ~3x the tangential one; with the box the tangential lead is
  free to reach what friction needs. On the axis-aligned table faces the steady normal force
  is then at most ``K e_max`` with ``e_max = leash_fraction * contact_force_limit / K``; the
  rest of the named ``contact_force_limit`` is headroom for transients. The damping term
  uses the leashed reference's own velocity, so a command into the table adds no extra push
  through D either.
* Posture: a joint-space spring-damper towards ``q_0`` expressed as an acceleration (times M,
  so one gain suits the 10 kg shoulder and the 80 g wrist), projected into the task's
  dynamically consistent nullspace ``N^T = I - J^T Lambda J M^-1``.
* Bias (gravity + Coriolis) is compensated exactly with MuJoCo's ``qfrc_bias``; torques are
  clipped to the actuators' ``ctrlrange`` (Barrett's limits).

Arrays are preallocated; linear systems use MuJoCo's factorised mass matrix (``mj_solveM``)
and ``numpy.linalg.solve`` on the 5x5 task matrix, never an inverse.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class ImpedanceGains:
    """Gains and limits of the Cartesian impedance controller.

    Attributes
    ----------
    stiffness : float
        Translational stiffness K (N/m); Barrett's own tool-position kp is 2000.
    damping : float
        Translational damping D (N s/m); ~0.7 of critical for the ~1.5 kg effective tip mass.
    rot_stiffness, rot_damping : float
        Spring (N m/rad) and damper (N m s/rad) of the probe direction towards straight down.
    max_tilt_deg : float
        Tilt of the probe from vertical (degrees) beyond which ``tilt_limit_stiffness`` acts.
        The table top and 3 cm beyond its edges need at most ~11 degrees (20 is the tested
        guarantee); 30 admits the default scene's "front" start region, which begins up to
        12 cm in front of the near edge and needs up to 27 degrees.
    tilt_limit_stiffness : float
        Extra rotational stiffness (N m/rad) on the tilt beyond ``max_tilt_deg``.
    posture_stiffness, posture_damping : float
        Nullspace posture gains (1/s^2 and 1/s: an acceleration, scaled by M).
    contact_force_limit : float
        The named bound (N) on the contact force the leash guarantees.
    leash_fraction : float
        e_max = leash_fraction * contact_force_limit / stiffness: the steady pressing force
        is ``leash_fraction * contact_force_limit`` (5 N); the rest is headroom for the force
        peaks of a fingertip hopping while it slides (10 ms means up to 1.7x the steady
        force at 10 cm/s, measured).
    """

    stiffness: float = 2000.0
    damping: float = 60.0
    rot_stiffness: float = 4.0
    rot_damping: float = 0.4
    max_tilt_deg: float = 30.0
    tilt_limit_stiffness: float = 60.0
    posture_stiffness: float = 25.0
    posture_damping: float = 10.0
    contact_force_limit: float = 10.0
    leash_fraction: float = 0.5

    @property
    def leash(self) -> float:
        """e_max (m): the largest allowed |x_ref - x|."""
        return self.leash_fraction * self.contact_force_limit / self.stiffness


class ImpedanceController:
    """Cartesian impedance controller of a site (the fingertip) on a MuJoCo arm.

    Parameters
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        The arm. Only ``model.nv`` = number of actuated hinge joints is supported.
    site_id : int
        The controlled site; its z axis is the probe axis.
    q_posture : (nv,) array
        Nullspace posture.
    gains : ImpedanceGains
    workspace : (lo, hi) arrays, optional
        The reference is clipped into this box (table frame = world frame), so a command
        towards the outside cannot drag the tip out of the scene's workspace.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, site_id: int,
                 q_posture: np.ndarray, gains: ImpedanceGains | None = None,
                 workspace: tuple[np.ndarray, np.ndarray] | None = None):
        self.model, self.data, self.site_id = model, data, int(site_id)
        self.gains = gains or ImpedanceGains()
        self.q_posture = np.array(q_posture, dtype=float)
        nv = model.nv
        self.dt = float(model.opt.timestep)
        self.ws_lo = None if workspace is None else np.asarray(workspace[0], dtype=float)
        self.ws_hi = None if workspace is None else np.asarray(workspace[1], dtype=float)
        self.lo, self.hi = model.actuator_ctrlrange[:, 0].copy(), model.actuator_ctrlrange[:, 1]
        self.cos_tilt_max = float(np.cos(np.radians(self.gains.max_tilt_deg)))
        # Preallocated work arrays.
        self.x_ref = np.zeros(3)
        self.v_ref = np.zeros(3)
        self.jacp = np.zeros((3, nv))
        self.jacr = np.zeros((3, nv))
        self.J = np.zeros((5, nv))
        self.F = np.zeros(5)
        self.P = np.zeros((2, 3))
        self.MinvJT = np.zeros((5, nv))  # rows: M^-1 J^T, transposed (mj_solveM works on rows)
        self.tau0 = np.zeros((1, nv))
        self.Minv_tau0 = np.zeros((1, nv))
        self.tau = np.zeros(nv)
        self.xdot = np.zeros(3)
        self.omega = np.zeros(3)
        self.tilt = 0.0

    def reset(self, x_ref: np.ndarray) -> None:
        """Start the reference at ``x_ref`` (normally the current tip), at rest."""
        self.x_ref[:] = x_ref
        self.v_ref[:] = 0.0

    def compute(self, v_cmd: np.ndarray) -> np.ndarray:
        """Torques for one simulation step (also written to ``data.ctrl``); returns them."""
        m, d, g = self.model, self.data, self.gains
        x = d.site_xpos[self.site_id]
        axis = d.site_xmat[self.site_id].reshape(3, 3)[:, 2]  # probe axis, base to tip
        mujoco.mj_jacSite(m, d, self.jacp, self.jacr, self.site_id)
        np.dot(self.jacp, d.qvel, out=self.xdot)
        np.dot(self.jacr, d.qvel, out=self.omega)

        # 1. Reference: integrate the command, keep it in the workspace and on the leash.
        prev = self.x_ref.copy()
        self.x_ref += v_cmd * self.dt
        if self.ws_lo is not None:
            np.clip(self.x_ref, self.ws_lo, self.ws_hi, out=self.x_ref)
        e = self.x_ref - x
        np.clip(e, -g.leash, g.leash, out=e)
        self.x_ref[:] = x + e
        self.v_ref[:] = (self.x_ref - prev) / self.dt

        # 2. Probe direction: rotation vector u*theta from the axis to straight down.
        down = np.array([0.0, 0.0, -1.0])
        c = float(np.clip(-axis[2], -1.0, 1.0))
        self.tilt = float(np.arccos(c))
        u = np.cross(axis, down)
        s = float(np.sqrt(u @ u))
        # P: two unit vectors perpendicular to the probe axis (rows).
        ref = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        p1 = np.cross(axis, ref)
        p1 /= np.sqrt(p1 @ p1)
        self.P[0] = p1
        self.P[1] = np.cross(axis, p1)
        torque = -g.rot_damping * self.omega
        if s > 1e-12:
            k = g.rot_stiffness * self.tilt
            if c < self.cos_tilt_max:
                k += g.tilt_limit_stiffness * (self.tilt - np.radians(g.max_tilt_deg))
            torque += (k / s) * u

        # 3. Task wrench and Jacobian (3 translations + 2 tilts).
        self.F[:3] = g.stiffness * e + g.damping * (self.v_ref - self.xdot)
        self.F[3:] = self.P @ torque
        self.J[:3] = self.jacp
        np.dot(self.P, self.jacr, out=self.J[3:])
        np.dot(self.J.T, self.F, out=self.tau)

        # 4. Posture in the dynamically consistent nullspace: tau0 - J^T Lambda J M^-1 tau0.
        mujoco.mj_solveM(m, d, self.MinvJT, self.J)          # rows of (M^-1 J^T)^T = J M^-1
        lam_inv = self.J @ self.MinvJT.T                        # J M^-1 J^T (5x5)
        self.tau0[0] = g.posture_stiffness * (self.q_posture - d.qpos) \
            - g.posture_damping * d.qvel
        mujoco.mj_mulM(m, d, self.tau0[0], self.tau0[0].copy())  # acceleration -> torque
        mujoco.mj_solveM(m, d, self.Minv_tau0, self.tau0)
        y = np.linalg.solve(lam_inv + 1e-9 * np.eye(5), self.J @ self.Minv_tau0[0])
        self.tau += self.tau0[0] - self.J.T @ y

        # 5. Bias compensation and actuator limits.
        self.tau += d.qfrc_bias
        np.clip(self.tau, self.lo, self.hi, out=self.tau)
        d.ctrl[:] = self.tau
        return self.tau
