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
  ``max_tilt`` (40 degrees by default, see ImpedanceGains) a stiff spring ``k_lim`` pushes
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
and a Cholesky solve (``mju_cholFactor`` / ``mju_cholSolve``) of the 5x5 task matrix, never
an inverse.
"""

from __future__ import annotations

import math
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
        guarantee); 40 admits the whole of the default scene's "front" start region, which
        begins up to 12 cm in front of the near edge: its corners need up to 27 degrees, but
        the middle of its near face (x = -0.37 m, y = 0, 14 cm from the joint-1 axis) needs
        37.5 (a rollout from there was refused at the former 30).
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
    max_tilt_deg: float = 40.0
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
        self.tilt_max = math.radians(self.gains.max_tilt_deg)
        self.leash = self.gains.leash
        # Preallocated work arrays.
        self.x_ref = np.zeros(3)
        self.v_ref = np.zeros(3)
        self.jacp = np.zeros((3, nv))
        self.jacr = np.zeros((3, nv))
        self.J = np.zeros((5, nv))
        self.F = np.zeros(5)
        self.P = np.zeros((2, 3))
        self.MinvJT = np.zeros((5, nv))  # rows: M^-1 J^T, transposed (mj_solveM works on rows)
        self._lam_inv = np.zeros((5, 5))
        self._Ja0 = np.zeros(5)
        self._y = np.zeros(5)
        self._a0 = np.zeros(nv)
        self._tau0 = np.zeros(nv)
        self._e = np.zeros(3)
        self._prev = np.zeros(3)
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
        sid = self.site_id
        x = d.site_xpos[sid]
        R = d.site_xmat[sid]                  # row-major 3x3; column 2 is the probe axis
        ax, ay, az = float(R[2]), float(R[5]), float(R[8])
        mujoco.mj_jacSite(m, d, self.jacp, self.jacr, sid)
        np.dot(self.jacp, d.qvel, out=self.xdot)
        np.dot(self.jacr, d.qvel, out=self.omega)

        # 1. Reference: integrate the command, keep it in the workspace and on the leash.
        e, prev = self._e, self._prev
        prev[:] = self.x_ref
        self.x_ref += self.dt * v_cmd
        if self.ws_lo is not None:
            np.maximum(self.x_ref, self.ws_lo, out=self.x_ref)
            np.minimum(self.x_ref, self.ws_hi, out=self.x_ref)
        np.subtract(self.x_ref, x, out=e)
        np.minimum(e, self.leash, out=e)
        np.maximum(e, -self.leash, out=e)
        np.add(x, e, out=self.x_ref)
        np.subtract(self.x_ref, prev, out=self.v_ref)
        self.v_ref /= self.dt

        # 2. Probe direction. Rotation from the axis a to straight down: u = a x (0,0,-1)
        #    = (-a_y, a_x, 0), |u| = sin(tilt). P: two unit vectors normal to a (rows).
        c = min(1.0, max(-1.0, -az))
        self.tilt = tilt = math.acos(c)
        s = math.hypot(ax, ay)
        if abs(ax) < 0.9:                     # p1 = a x e_x, else a x e_y
            p = (0.0, az, -ay)
        else:
            p = (-az, 0.0, ax)
        n = math.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
        p1 = (p[0] / n, p[1] / n, p[2] / n)
        p2 = (ay * p1[2] - az * p1[1], az * p1[0] - ax * p1[2], ax * p1[1] - ay * p1[0])
        P = self.P
        P[0] = p1
        P[1] = p2
        w = self.omega
        tq = -g.rot_damping * w
        if s > 1e-12:
            k = g.rot_stiffness * tilt
            if tilt > self.tilt_max:
                k += g.tilt_limit_stiffness * (tilt - self.tilt_max)
            tq[0] -= k * ay / s
            tq[1] += k * ax / s

        # 3. Task wrench and Jacobian (3 translations + 2 tilts).
        F = self.F
        np.subtract(self.v_ref, self.xdot, out=F[:3])
        F[:3] *= g.damping
        F[:3] += g.stiffness * e
        np.dot(P, tq, out=F[3:])
        self.J[:3] = self.jacp
        np.dot(P, self.jacr, out=self.J[3:])
        np.dot(F, self.J, out=self.tau)

        # 4. Posture in the dynamically consistent nullspace. With the posture acceleration
        #    a0 and tau0 = M a0: N^T tau0 = tau0 - J^T Lambda J M^-1 tau0 = tau0 - J^T y,
        #    (J M^-1 J^T) y = J a0.
        a0 = self._a0
        np.subtract(self.q_posture, d.qpos, out=a0)
        a0 *= g.posture_stiffness
        a0 -= g.posture_damping * d.qvel
        mujoco.mj_mulM(m, d, self._tau0, a0)
        mujoco.mj_solveM(m, d, self.MinvJT, self.J)          # rows: (M^-1 J^T)^T = J M^-1
        np.dot(self.J, self.MinvJT.T, out=self._lam_inv)     # J M^-1 J^T (5x5), SPD
        np.dot(self.J, a0, out=self._Ja0)
        mujoco.mju_cholFactor(self._lam_inv, 1e-12)          # Cholesky: solve, no inverse
        mujoco.mju_cholSolve(self._y, self._lam_inv, self._Ja0)
        self.tau += self._tau0
        self.tau -= self._y @ self.J

        # 5. Bias compensation and actuator limits.
        self.tau += d.qfrc_bias
        np.minimum(self.tau, self.hi, out=self.tau)
        np.maximum(self.tau, self.lo, out=self.tau)
        d.ctrl[:] = self.tau
        return self.tau
