"""The robot's sense of touch: debounced contact, the touched feature, odometry.

What the fingertip feels is turned into the same multinomial over (corner, edge, surface,
air) as :meth:`blindsearch.scene.Scene.sensation`, and **is** that multinomial at the
fingertip's centre whenever the fingertip is not in physical contact: the particle filter
compares the robot's sensation with its particles' virtual ones with the same model, so
there is no band where the robot feels air and a particle at the true tip position feels
the table (a first version with its own 2 mm proximity band had one, 5-10 mm above the
top, and a closed-loop run near the block lost its belief there).

* **Contact** combines the physics and proximity. Raw MuJoCo contact of a fingertip sliding
  with friction chatters (the tip hops 0.05-0.5 mm, contacts flicker at ~100 Hz, see
  wam7.md and docs/wam.md), so a raw fingertip contact with a box holds "in contact" (weight
  1) for ``hold_time`` (30 ms, three control periods at 100 Hz). Otherwise the contact
  weight is the scene's proximity logistic of the distance d from the tip centre to the
  nearest box, ``sigmoid((contact_distance - d) / contact_width)`` (~1 within 1 cm): the
  fingertip sphere's 5 mm radius sits well inside that band, so a hop never reads as air.
* **Which feature** comes from the tip's inward distances to the nearest box, with the
  scene's logistic: ``s_a = h_a - |p_a - c_a|``, ``b_a = sigmoid((feature_radius - s_a) /
  feature_width)``, sorted; (corner, edge, surface) = contact (b3, b2 - b3, 1 - b2), air =
  1 - contact. Every face of a box counts, so the table's vertical sides (and the rim below
  the top) are felt after sliding off an edge.
* **Goal touched**: a raw fingertip contact with the block (held as above) or the tip centre
  within ``contact_distance`` of it (``Scene.goal_touched``).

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
        Its boxes (table first, then the goal block) are the MuJoCo geoms; its contact and
        feature parameters are the sensation model.
    tip_radius : float
        Radius (m) of the fingertip sphere; the tip position is its centre.
    hold_time : float
        How long (s) a raw contact keeps the sensor in contact after it disappears.
    """

    def __init__(self, scene: Scene, tip_radius: float = 0.005, hold_time: float = 0.03):
        self.scene = scene
        self.boxes = scene.boxes
        self.tip_radius = float(tip_radius)
        self.hold_time = float(hold_time)
        self._centers = np.array([b.center for b in self.boxes], dtype=float)
        self._halves = np.array([b.half for b in self.boxes], dtype=float)
        self.reset()

    def reset(self) -> None:
        """Forget past contacts (after a reset or a teleport)."""
        self._last_contact = np.full(len(self.boxes), -np.inf)
        self.held = np.zeros(len(self.boxes), dtype=bool)

    def distances(self, tip: np.ndarray) -> np.ndarray:
        """(n_boxes,) distance (m) from the fingertip centre to each box (0 inside)."""
        s = self._halves - np.abs(np.asarray(tip, dtype=float) - self._centers)
        return np.sqrt(np.sum(np.minimum(s, 0.0) ** 2, axis=1))

    def gaps(self, tip: np.ndarray) -> np.ndarray:
        """(n_boxes,) distance (m) from the fingertip sphere's surface to each box."""
        return self.distances(tip) - self.tip_radius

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
        sc = self.scene
        raw = np.asarray(raw_contact, dtype=bool)
        self._last_contact[raw] = t
        self.held = (t - self._last_contact) <= self.hold_time + 1e-9
        d = self.distances(tip)
        box = int(np.argmin(d))  # the nearest box's features, as in Scene.sensation
        if np.any(self.held):
            contact = 1.0
        else:
            contact = float(_sigmoid((sc.contact_distance - d[box]) / sc.contact_width))
        out = np.empty(4)
        out[[CORNER, EDGE, SURFACE]] = contact * self.features(tip, box)
        out[AIR] = 1.0 - contact
        goal_touched = len(self.boxes) > 1 and bool(self.held[1]
                                                     or d[1] <= sc.contact_distance)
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
