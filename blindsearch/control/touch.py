"""The robot's sense of touch: debounced contact, the touched feature, odometry.

What the fingertip feels is turned into the same multinomial over (corner, edge, surface,
air) as :meth:`blindsearch.scene.Scene.sensation`, so the particle filter compares the
robot's real sensation with its particles' virtual ones like for like.

* **In contact or not** comes from the physics, debounced. Raw MuJoCo contact of a fingertip
  sliding with friction chatters (the tip hops ~20 um, contacts flicker at ~100 Hz, see
  wam7.md), so the sensor is *in contact* when the fingertip sphere's surface is within
  ``touch_distance`` (2 mm) of a solid **or** a raw fingertip contact occurred within the last
  ``hold_time`` (30 ms, three control periods at 100 Hz). It lets go only when both have
  lapsed: a hop of a few micrometres never reads as air.
* **Which feature** is touched comes from the tip's proximity to the touched box, with the
  scene's own feature logistic: inward distances ``s_a = h_a - |p_a - c_a|`` of the tip
  centre, ``b_a = sigmoid((feature_radius - s_a) / feature_width)``, sorted; (corner, edge,
  surface) = (b3, b2 - b3, 1 - b2). Every face of a box counts, so the table's vertical
  sides (and the rim below the top) are felt after sliding off an edge.
* In contact the multinomial has no air mass; out of contact it is pure air. The box touched
  is the one nearest to the fingertip, as in the scene's model. "Goal touched" is contact
  with the goal block.

Only the fingertip is a sensor: the probe's shaft collides with things but feels nothing,
like a fingertip force sensor.
"""

from __future__ import annotations

import numpy as np

from blindsearch.scene import AIR, CORNER, EDGE, SURFACE, Scene


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(x, -60.0, 60.0)))


class TouchSensor:
    """Debounced touch of a spherical fingertip against the scene's boxes.

    Parameters
    ----------
    scene : Scene
        Its boxes (table first, then the goal block) are the MuJoCo geoms.
    tip_radius : float
        Radius (m) of the fingertip sphere; the tip position is its centre.
    touch_distance : float
        Gap (m) between sphere surface and a box within which the tip counts as touching.
    hold_time : float
        How long (s) a raw contact keeps the sensor in contact after it disappears.
    """

    def __init__(self, scene: Scene, tip_radius: float = 0.005, touch_distance: float = 0.002,
                 hold_time: float = 0.03):
        self.scene = scene
        self.boxes = scene.boxes
        self.tip_radius = float(tip_radius)
        self.touch_distance = float(touch_distance)
        self.hold_time = float(hold_time)
        self._centers = np.array([b.center for b in self.boxes], dtype=float)
        self._halves = np.array([b.half for b in self.boxes], dtype=float)
        self.reset()

    def reset(self) -> None:
        """Forget past contacts (after a reset or a teleport)."""
        self._last_contact = np.full(len(self.boxes), -np.inf)
        self.in_contact = False
        self.touched_box = -1

    def gaps(self, tip: np.ndarray) -> np.ndarray:
        """(n_boxes,) distance (m) from the fingertip sphere's surface to each box."""
        s = self._halves - np.abs(np.asarray(tip, dtype=float) - self._centers)
        out = np.sqrt(np.sum(np.minimum(s, 0.0) ** 2, axis=1))
        inside = np.all(s > 0.0, axis=1)
        out = np.where(inside, -np.min(s, axis=1), out)
        return out - self.tip_radius

    def features(self, tip: np.ndarray, box: int) -> np.ndarray:
        """(3,) (corner, edge, surface) of the tip against ``box``, summing to one."""
        sc = self.scene
        s = self._halves[box] - np.abs(np.asarray(tip, dtype=float) - self._centers[box])
        b = np.sort(_sigmoid((sc.feature_radius - s) / sc.feature_width))[::-1]
        return np.array([b[2], b[1] - b[2], 1.0 - b[1]])

    def update(self, tip: np.ndarray, raw_contact: np.ndarray, t: float
               ) -> tuple[np.ndarray, bool]:
        """Sensation after one control period.

        Parameters
        ----------
        tip : (3,) array
            Fingertip centre at the end of the period (table frame).
        raw_contact : (n_boxes,) bool array
            Whether MuJoCo reported a fingertip contact with each box during the period.
        t : float
            Simulation time (s) at the end of the period.

        Returns
        -------
        sensation : (4,) array
            (corner, edge, surface, air).
        goal_touched : bool
        """
        raw = np.asarray(raw_contact, dtype=bool)
        self._last_contact[raw] = t
        gaps = self.gaps(tip)
        near = gaps <= self.touch_distance
        held = (t - self._last_contact) <= self.hold_time + 1e-9
        touching = near | held
        out = np.zeros(4)
        if not np.any(touching):
            self.in_contact = False
            self.touched_box = -1
            out[AIR] = 1.0
            return out, False
        # The felt box: the nearest of those being touched (as in Scene.sensation).
        box = int(np.argmin(np.where(touching, gaps, np.inf)))
        self.in_contact = True
        self.touched_box = box
        out[[CORNER, EDGE, SURFACE]] = self.features(tip, box)
        goal_touched = bool(touching[1]) if len(self.boxes) > 1 else False
        return out, goal_touched


class Odometer:
    """Tip displacement measured as the integral of J(q) qdot over a control period."""

    def __init__(self) -> None:
        self.total = np.zeros(3)

    def add(self, velocity: np.ndarray, dt: float) -> None:
        """Accumulate one simulation step's tip velocity (m/s) over ``dt`` (s)."""
        self.total += velocity * dt

    def take(self) -> np.ndarray:
        """The displacement since the last call (m), and restart."""
        out = self.total.copy()
        self.total[:] = 0.0
        return out
