"""The true hand of a synthetic demonstrator: a point that moves through the scene.

The world is the only place that knows where the hand really is. Each control period it
takes the demonstrator's commanded velocity, moves the hand (a point that cannot enter
the solid boxes of the scene: it slides along their faces, and falls past the table's rim
if pushed over it), and returns what a blind person has: the touch sensation at the new
position (:meth:`blindsearch.scene.Scene.sensation`), whether the goal block is touched,
and a noisy, drifting *odometry* reading (the person's own sense of how far the hand
moved).

Odometry model (choices of this project, documented here because the paper is silent)::

    odometry_t = G (x_t - x_{t-1}) + b_t dt + n_t,   n_t ~ N(0, white_std^2 I)
    G = (1 + scale) R_z(yaw)                         (per-episode gain and heading error)
    b_t = b_{t-1} + N(0, bias_walk_std^2 dt I)       (slow drift, m/s, random walk)

so a demonstrator that dead-reckons alone drifts by centimetres over an episode, as
people do, while a feature it touches tells it where it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blindsearch.scene import Scene
from blindsearch.solids import slab_entry


@dataclass(frozen=True)
class OdometryNoise:
    """Parameters of the demonstrator's proprioceptive odometry (see the module docstring).

    Parameters
    ----------
    scale : float
        Relative gain error of the sensed displacement (e.g. 0.05: 5 % too long).
    yaw : float
        Heading error of the sensed displacement about z (rad).
    white_std : float
        Per-step white noise of the sensed displacement (m).
    bias_walk_std : float
        Random-walk intensity of the drift velocity (m/s per sqrt(s)).
    """

    scale: float = 0.0
    yaw: float = 0.0
    white_std: float = 0.0
    bias_walk_std: float = 0.0


@dataclass(frozen=True)
class Observation:
    """What the demonstrator senses after one control period.

    ``sensation`` (4,) over (corner, edge, surface, air); ``odometry`` (3,) the sensed
    displacement (m); ``touched`` whether the goal block is felt (the search ends).
    """

    sensation: np.ndarray
    odometry: np.ndarray
    touched: bool


def slide(scene: Scene, start: np.ndarray, target: np.ndarray, passes: int = 3,
          step_height: float = 0.01) -> np.ndarray:
    """Where a point moving from ``start`` towards ``target`` ends up.

    The point cannot enter a solid box of ``scene``: when ``target`` lies inside one, the
    coordinate of the face the segment entered through last (the slab test,
    :func:`blindsearch.solids.slab_entry`) is clamped to that face, so the motion along the
    face is kept (sliding). A push against a side face within ``step_height`` below the
    box's top lifts the point onto the top instead (a hand pressed against the rim from
    just below it rolls over it; a point would hang there forever). It also cannot leave
    the workspace (a real bound: the arm's reach). ``start`` must be feasible.

    The hand's end point is clamped where the robot's probe is swept
    (:func:`blindsearch.solids.sweep`): the two agree for one contact, and the hand rolls
    over a rim that the probe must be lifted over (the ``lift`` reflex).
    """
    p = np.asarray(start, dtype=float)
    q = np.clip(np.asarray(target, dtype=float), scene.workspace.lo, scene.workspace.hi)
    for _ in range(passes):
        moved = False
        for box in scene.boxes:
            lo, hi = box.lo, box.hi
            if not np.all((q > lo) & (q < hi)):
                continue
            # The face the segment entered through last (the slab test), if the start was
            # outside it (within 1e-12: a hand resting on the face).
            d = q - p
            best_axis = int(slab_entry(p[None], d[None], lo, hi)[1][0])
            if p[best_axis] >= hi[best_axis] - 1e-12 and d[best_axis] < 0:
                best_face = hi[best_axis]
            elif p[best_axis] <= lo[best_axis] + 1e-12 and d[best_axis] > 0:
                best_face = lo[best_axis]
            else:
                # Start was (numerically) inside: push out through the nearest face.
                s = box.inward(q[None])[0]
                best_axis = int(np.argmin(s))
                best_face = hi[best_axis] if q[best_axis] > box.center[best_axis] else lo[best_axis]
            q = q.copy()
            if best_axis < 2 and 0.0 <= hi[2] - q[2] <= step_height:
                q[2] = hi[2]
            else:
                q[best_axis] = best_face
            moved = True
        if not moved:
            break
    return q


class World:
    """The true hand in ``scene``: moves under velocity commands, senses by touch.

    Parameters
    ----------
    scene : Scene
        The map (the same one the demonstrator knows).
    start : (3,) array
        True start position (must be feasible).
    rng : numpy.random.Generator
        Drives the odometry noise only.
    dt : float
        Control period (s).
    odometry : OdometryNoise
        The odometry error model.
    """

    def __init__(self, scene: Scene, start: np.ndarray, rng: np.random.Generator, dt: float,
                 odometry: OdometryNoise = OdometryNoise()):
        self.scene = scene
        self.dt = float(dt)
        self.rng = rng
        self.noise = odometry
        self._pos = np.asarray(start, dtype=float).copy()
        c, s = np.cos(odometry.yaw), np.sin(odometry.yaw)
        self._gain = (1.0 + odometry.scale) * np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        self._bias = np.zeros(3)

    @property
    def position(self) -> np.ndarray:
        """The true hand position (m); what motion capture tracks. Never shown to the
        demonstrator."""
        return self._pos.copy()

    def observe(self) -> Observation:
        """The sensation at the current position with zero odometry (the first frame)."""
        p = self._pos[None]
        return Observation(self.scene.sensation(p)[0], np.zeros(3),
                           bool(self.scene.goal_touched(p)[0]))

    def step(self, velocity: np.ndarray) -> Observation:
        """Move for one period under the commanded ``velocity`` (m/s); sense."""
        old = self._pos
        new = slide(self.scene, old, old + np.asarray(velocity, dtype=float) * self.dt)
        self._pos = new
        n = self.noise
        if n.bias_walk_std > 0:
            self._bias = self._bias + self.rng.normal(0.0, n.bias_walk_std * np.sqrt(self.dt), 3)
        odo = self._gain @ (new - old) + self._bias * self.dt
        if n.white_std > 0:
            odo = odo + self.rng.normal(0.0, n.white_std, 3)
        p = new[None]
        return Observation(self.scene.sensation(p)[0], odo, bool(self.scene.goal_touched(p)[0]))
