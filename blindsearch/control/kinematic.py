"""A massless point probe that slides on the table: the arm's stand-in for fast tests.

:class:`PointProbe` is an :class:`blindsearch.control.arm.Arm`, like the MuJoCo WAM
(``reset``, ``command -> StepInfo``, ``teleport``, and ``tip_position``, ``tip_velocity``,
``time``, ``q``), but without dynamics: each control period it moves the fingertip towards a
reference integrated from the commanded velocity, and the solids of the scene (table,
goal block) stop it. Motion into a solid is cut where it enters and the remainder slides
along the face it hit, so pushing down-and-sideways on the table slides along the top,
and sliding off an edge lets the probe drop past the side (which it can feel).

Modelling choices (named parameters):

* The fingertip is a sphere of radius ``tip_radius``; its centre is the tip position and
  keeps that distance from every solid along each axis (the solids are inflated by the
  radius as boxes, so at an edge the clearance is measured per axis, not as a rounded
  Minkowski sum). With the default 4 mm and the scene's 1 cm contact distance, a probe
  resting on the table reads "contact".
* The reference follows the commanded velocity and is held on a leash of ``leash``
  metres around the tip, like the impedance controller's: when the probe is blocked the
  reference stays at most ``leash`` inside the solid and the reported contact force is a
  spring ``stiffness * |x_ref - x|`` (bounded by ``stiffness * leash``).
* The workspace box of the scene is a hard wall without a touch: the probe is clipped to
  it, and reports when it is held there (``StepInfo.at_bound``).
* Odometry is the true displacement plus optional Gaussian noise
  (``odometry_noise`` metres per period, drawn from the ``rng`` given).
"""

from __future__ import annotations

import numpy as np

from blindsearch.control.arm import StepInfo, wall_contact
from blindsearch.scene import Scene
from blindsearch.solids import sweep


def _push_out(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Move ``p`` out of every box (lo, hi) it lies strictly inside, by the shallowest axis."""
    p = p.copy()
    for _ in range(len(lo) + 1):  # pushing out of one box may land inside another
        inside = np.all((p > lo) & (p < hi), axis=1)
        if not inside.any():
            break
        b = int(np.flatnonzero(inside)[0])
        below = p - lo[b]
        above = hi[b] - p
        depth = np.minimum(below, above)
        a = int(np.argmin(depth))
        p[a] = lo[b, a] if below[a] < above[a] else hi[b, a]
    return p


class PointProbe:
    """A massless fingertip that slides on the scene's solids (see the module docstring).

    Parameters
    ----------
    scene : Scene
        The map (its solids stop the probe; its sensation model gives the touch).
    control_rate : float
        Control periods per second (Hz).
    tip_radius : float
        Fingertip radius (m): the clearance kept from every solid.
    leash : float
        Largest distance (m) between the integrated reference and the tip.
    stiffness : float
        Spring constant (N/m) for the reported contact force.
    odometry_noise : float
        Standard deviation (m) of the Gaussian noise added to each period's odometry.
    rng : numpy.random.Generator, optional
        Needed only when ``odometry_noise > 0``.
    """

    def __init__(self, scene: Scene, control_rate: float = 100.0, tip_radius: float = 0.004,
                 leash: float = 0.005, stiffness: float = 2000.0, odometry_noise: float = 0.0,
                 rng: np.random.Generator | None = None, **_ignored: object) -> None:
        if control_rate <= 0:
            raise ValueError("control_rate must be positive")
        if odometry_noise > 0 and rng is None:
            raise ValueError("odometry_noise > 0 needs an rng")
        self.scene = scene
        self.control_rate = float(control_rate)
        self.dt = 1.0 / self.control_rate
        self.tip_radius = float(tip_radius)
        self.leash = float(leash)
        self.stiffness = float(stiffness)
        self.odometry_noise = float(odometry_noise)
        self.rng = rng
        r = self.tip_radius
        self._lo = np.array([b.lo - r for b in scene.boxes])
        self._hi = np.array([b.hi + r for b in scene.boxes])
        self._ws_lo = scene.workspace.lo
        self._ws_hi = scene.workspace.hi
        self.q = np.full(7, np.nan)
        self.time = 0.0
        self._x = np.zeros(3)
        self._ref = np.zeros(3)
        self._v = np.zeros(3)

    # -------------------------------------------------------------------- state
    def _place(self, tip_position: np.ndarray) -> np.ndarray:
        p = np.clip(np.asarray(tip_position, dtype=float).reshape(3), self._ws_lo, self._ws_hi)
        return _push_out(p, self._lo, self._hi)

    def reset(self, tip_position: np.ndarray, q: np.ndarray | None = None) -> None:
        """Put the tip at ``tip_position`` (pushed out of solids), at rest, time 0."""
        self._x = self._place(tip_position)
        self._ref = self._x.copy()
        self._v = np.zeros(3)
        self.time = 0.0

    def teleport(self, tip_position: np.ndarray) -> None:
        """Move the true tip instantly (fault injection); the odometry does not see it."""
        self._x = self._place(tip_position)
        self._ref = self._x.copy()
        self._v = np.zeros(3)

    def tip_position(self) -> np.ndarray:
        return self._x.copy()

    def tip_velocity(self) -> np.ndarray:
        return self._v.copy()

    # -------------------------------------------------------------------- stepping
    def command(self, v_cmd: np.ndarray) -> StepInfo:
        """Run one control period with commanded velocity ``v_cmd`` (m/s)."""
        v_cmd = np.asarray(v_cmd, dtype=float).reshape(3)
        if not np.all(np.isfinite(v_cmd)):
            raise ValueError("commanded velocity must be finite")
        x0 = self._x
        ref = self._ref + v_cmd * self.dt
        x1, n_hits = sweep(x0, ref - x0, self._lo, self._hi)
        x1 = np.clip(x1, self._ws_lo, self._ws_hi)
        # The leash: the reference never runs more than `leash` ahead of the tip, so the
        # force on a blocking solid stays bounded.
        e = ref - x1
        n = float(np.linalg.norm(e))
        if n > self.leash:
            e *= self.leash / n
            n = self.leash
        self._ref = x1 + e
        disp = x1 - x0
        self._x = x1
        self._v = disp / self.dt
        self.time += self.dt
        in_contact = n_hits > 0 or float(self.scene.signed_distance(x1[None])[0]) <= (
            self.tip_radius + 1e-6)
        force = self.stiffness * n if in_contact else 0.0
        # The solid holds the reference back: it pushes the tip against the leash.
        force_vec = -self.stiffness * e if in_contact else np.zeros(3)
        odo = disp.copy()
        if self.odometry_noise > 0:
            odo += self.rng.normal(0.0, self.odometry_noise, 3)
        return StepInfo(
            sensation=self.scene.sensation(x1[None])[0],
            goal_touched=bool(self.scene.goal_touched(x1[None])[0]),
            contact_force=float(force),
            odometry=odo,
            q=self.q.copy(),
            tip=x1.copy(),
            contact_force_vector=force_vec,
            contact_force_max=float(force),
            at_bound=wall_contact(x1, v_cmd, self._ws_lo, self._ws_hi),
        )
