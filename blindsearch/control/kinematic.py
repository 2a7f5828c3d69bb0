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
* The workspace box of the scene is a hard (unfelt) wall: the probe is clipped to it.
* Odometry is the true displacement plus optional Gaussian noise
  (``odometry_noise`` metres per period, drawn from the ``rng`` given).
"""

from __future__ import annotations

import numpy as np

from blindsearch.control.arm import StepInfo
from blindsearch.scene import Scene

_EPS = 1e-12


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


def sweep(p: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray,
          max_slides: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Move points from ``p`` by ``d`` through axis-aligned boxes they may not enter.

    Slab method on each segment ``p + t d``; at the first entry the motion stops on the
    face, the normal component of what is left is dropped, and the rest slides on (at
    most ``max_slides`` times). The one slide of the project: the point probe moves its
    tip with it and the information-gain planner its belief hypotheses.

    Parameters
    ----------
    p : ndarray (3,) or (N, 3)
        Start points.
    d : ndarray (3,) or (N, 3)
        Wanted displacements (broadcast against ``p``).
    lo, hi : ndarray (B, 3)
        Lower and upper corners of the (already inflated) boxes.
    max_slides : int
        How many faces a motion may hit in one call.

    Returns
    -------
    end : ndarray, the shape of ``p``
        Where each point ends.
    n_hits : ndarray (N,) of int, or int for a single point
        How many faces each motion hit (0 in free motion).
    """
    single = np.ndim(p) == 1
    p = np.array(p, dtype=float, ndmin=2)
    d = np.array(np.broadcast_to(d, p.shape), dtype=float)
    n_hits = np.zeros(len(p), dtype=int)
    active = np.ones(len(p), dtype=bool)
    for _ in range(max_slides):
        active &= np.any(d != 0.0, axis=1)
        if not active.any():
            break
        ia = np.flatnonzero(active)
        pa, da = p[ia], d[ia]
        t_hit = np.ones(len(ia))
        axis = np.full(len(ia), -1)
        face = np.zeros(len(ia))
        parallel = np.abs(da) < _EPS
        for b in range(lo.shape[0]):
            # Parallel to a slab: touching a face while moving along it is not a
            # collision (open box), so the test is strict.
            miss = np.any(parallel & ((pa <= lo[b]) | (pa >= hi[b])), axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                t1 = (lo[b] - pa) / da
                t2 = (hi[b] - pa) / da
            t_in = np.where(parallel, -np.inf, np.minimum(t1, t2))
            t_out = np.where(parallel, np.inf, np.maximum(t1, t2))
            enter_axis = np.argmax(t_in, axis=1)  # the first of equal entries
            t_enter = t_in[np.arange(len(ia)), enter_axis]
            t_exit = t_out.min(axis=1)
            hit = (~miss & ~np.all(parallel, axis=1) & (t_enter <= t_exit) & (t_exit > 0.0)
                   & (t_enter >= -1e-9) & (t_enter < t_hit))
            t_hit = np.where(hit, np.maximum(t_enter, 0.0), t_hit)
            axis = np.where(hit, enter_axis, axis)
            entered = da[np.arange(len(ia)), enter_axis] > 0
            face = np.where(hit, np.where(entered, lo[b, enter_axis], hi[b, enter_axis]), face)
        free = axis < 0
        p[ia[free]] += da[free]
        active[ia[free]] = False
        h = ~free
        if not h.any():
            break
        ih, ah = ia[h], axis[h]
        th = t_hit[h][:, None]
        p[ih] += da[h] * th
        p[ih, ah] = face[h]  # exactly on the face, so the next pass sees it as touching
        d[ih] *= 1.0 - th
        d[ih, ah] = 0.0
        n_hits[ih] += 1
    if single:
        return p[0], int(n_hits[0])
    return p, n_hits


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
        )
