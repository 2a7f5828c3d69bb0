"""What is filtered: the touch likelihood and the motion model (the model, apart from the
algorithm in :mod:`blindsearch.belief.filter`, in the style of ``particles``).

Touch likelihood (method.md section 2, the paper's eq. 4)::

    p(z | x) = max(1 - JSD_2(M_r || M_v(x)), floor)      if x is feasible,
               0                                          otherwise,

with ``JSD_2`` the Jensen-Shannon divergence in bits (so it lies in [0, 1]), ``M_r`` the
real sensation (a multinomial over corner, edge, surface, air) and ``M_v(x)`` the virtual
sensation :meth:`blindsearch.scene.Scene.sensation` at the particle. Infeasible positions
(inside the table or the goal block, outside the workspace) get exactly zero
(log-likelihood ``-inf``); the filter treats "nobody has more than the floor" as total
degeneracy.

Motion model: ``x_t = x_{t-1} + d_t + eps``, ``eps ~ N(0, sigma_t^2 I)``, with ``d_t`` the
tracked displacement (human) or ``J(q) qdot dt`` (robot), and

    sigma_t = sqrt(diffusion^2 dt + (fraction |d_t|)^2).

The diffusion term is a floor that keeps a still hand's belief from collapsing onto
duplicated particles; the proportional term is a Weber-like law: people misjudge the
extent of their own movement by a roughly constant fraction of it (proprioceptive
distance judgements err by ~10 %), and a robot's odometry by much less.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from blindsearch.scene import Scene

LN2 = float(np.log(2.0))


def _xlogx(p: np.ndarray) -> np.ndarray:
    # 0 log 0 = 0; p is clipped below so log never sees 0.
    return p * np.log(np.maximum(p, 1e-300))


def jsd_bits(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Jensen-Shannon divergence in bits between multinomials along the last axis.

    ``p`` and ``q`` broadcast against each other, e.g. ``p`` (4,) and ``q`` (N, 4).
    """
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    m = 0.5 * (p + q)
    # JSD = H(m) - (H(p) + H(q)) / 2, in nats, then to bits.
    out = (-_sum4(_xlogx(m)) + 0.5 * _sum4(_xlogx(p)) + 0.5 * _sum4(_xlogx(q))) / LN2
    return np.clip(out, 0.0, 1.0)


def _sum4(a: np.ndarray) -> np.ndarray:
    """``a.sum(axis=-1)``; for (N, 4) column by column, in the order numpy sums a row
    (left to right, the same result to the bit) but without its slow reduction along a
    short axis (the likelihood's JSD 1.5x faster at N = 1000)."""
    if a.ndim == 2 and a.shape[1] == 4:
        return ((a[:, 0] + a[:, 1]) + a[:, 2]) + a[:, 3]
    return np.sum(a, axis=-1)


def touch_likelihood(real: np.ndarray, virtual: np.ndarray, floor: float) -> np.ndarray:
    """``max(1 - JSD_2(real || virtual), floor)``: the touch likelihood of a real sensation
    where the virtual one would be felt; broadcasts along the leading axes (the last axis
    is the 4 features)."""
    return np.maximum(1.0 - jsd_bits(real, virtual), floor)


@dataclass(frozen=True)
class TouchModel:
    """Touch likelihood ``p(z | x) = max(1 - JSD_2(M_r || M_v(x)), floor)``, 0 where infeasible.

    Parameters
    ----------
    scene : Scene
        The map: gives ``M_v`` and feasibility.
    floor : float
        Likelihood floor (default 1e-3). A particle whose virtual sensation disagrees
        completely with the real one is down-weighted 1000x per step, not killed: one
        spurious sensation must not wipe out a correct belief, while a few consecutive
        disagreeing steps are decisive.
    """

    scene: Scene
    floor: float = 1e-3

    def likelihood(self, points: np.ndarray, sensation: np.ndarray) -> np.ndarray:
        """(N,) likelihoods of the real ``sensation`` (4,) at ``points`` (N, 3)."""
        return np.exp(self.loglik(points, sensation))

    def loglik(self, points: np.ndarray, sensation: np.ndarray) -> np.ndarray:
        """(N,) log-likelihoods; ``-inf`` at infeasible points."""
        pts = np.atleast_2d(points)
        mr = np.asarray(sensation, dtype=float).reshape(4)
        virtual, ok = self.scene.sensation_feasible(pts)
        ll = np.log(touch_likelihood(mr, virtual, self.floor))
        ll[~ok] = -np.inf
        return ll

    def loglik_between(self, real: np.ndarray, virtual: np.ndarray) -> np.ndarray:
        """Log-likelihoods of ``real`` sensations where ``virtual`` ones would be felt
        (both (..., 4), broadcast), without the feasibility test: what a planner needs to
        weigh hypotheses against each other."""
        return np.log(touch_likelihood(real, virtual, self.floor))

    @property
    def log_floor(self) -> float:
        return float(np.log(self.floor))


WALL_TOLERANCE = 0.01
"""How far (m) from a wall the arm is held against a position may be and still explain it
(the contact distance): the filters' default ``bound_tolerance``."""


def walls(scene: Scene, bound: Any) -> list[tuple[int, float]]:
    """The workspace walls an arm reports being held against: ``bound`` (3,) of -1 / 0 /
    +1 per axis (lower / none / upper wall; None: none) as ``[(axis, coordinate)]``."""
    if bound is None:
        return []
    b = np.asarray(bound, dtype=float).reshape(3)
    if not np.all(np.isfinite(b)):
        raise ValueError("bound must be finite")
    ws = scene.workspace
    return [(a, float(ws.lo[a] if b[a] < 0 else ws.hi[a])) for a in range(3) if b[a] != 0]


def wall_loglik(points: np.ndarray, wall_list: list[tuple[int, float]], tolerance: float,
                log_floor: float) -> np.ndarray:
    """(N,) log-likelihood of being held against every wall of ``wall_list``: 0 within
    ``tolerance`` of each, ``log_floor`` for each wall a point is farther from (a wall
    observation weighs like a touch that disagrees)."""
    pts = np.atleast_2d(points)
    out = np.zeros(len(pts))
    for axis, at in wall_list:
        out[np.abs(pts[:, axis] - at) > tolerance] += log_floor
    return out


@dataclass(frozen=True)
class MotionModel:
    """Gaussian random-walk motion noise around the measured displacement.

    ``sigma = sqrt(diffusion^2 dt + (fraction |d|)^2)`` metres per step.

    Parameters
    ----------
    diffusion : float
        m / sqrt(s). Human default 0.003 (0.3 mm per step at 100 Hz).
    fraction : float
        Proportional error of the displacement. Human default 0.1.
    """

    diffusion: float = 0.003
    fraction: float = 0.1

    def noise_std(self, displacement: np.ndarray, dt: float) -> float:
        d = float(np.linalg.norm(np.asarray(displacement, dtype=float)))
        return float(np.sqrt(self.diffusion ** 2 * max(dt, 0.0) + (self.fraction * d) ** 2))


HUMAN_MOTION = MotionModel(diffusion=0.003, fraction=0.1)
"""Default for tracked human hands."""

ROBOT_MOTION = MotionModel(diffusion=0.0005, fraction=0.01)
"""Default for a robot's forward kinematics (``J(q) qdot``): very low noise."""
