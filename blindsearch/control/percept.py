"""What one control period gives the controller: the typed percept of the closed loop."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from blindsearch.belief import BeliefSummary


class Percept(NamedTuple):
    """One control period as the controller stack sees it, handed over after the arm moved.

    (A named tuple, not a frozen dataclass: one is built every control period, and a
    frozen dataclass's constructor costs 2.5x as much.)

    Attributes
    ----------
    t : float
        Time at the end of the period (s since the start of the episode).
    dt : float
        The period (s).
    command : (3,) array
        The velocity commanded for the period (m/s).
    speed : float
        ``|command|`` (m/s).
    odometry : (3,) array
        The tip's displacement measured over the period (m).
    measured_speed : float
        ``|odometry| / dt`` (m/s).
    contact_force : float
        Contact force magnitude (N).
    contact_force_vector : (3,) array
        Net contact force on the probe (N, table frame).
    sensation : (4,) array
        Touch over (corner, edge, surface, air) at the end of the period.
    summary : BeliefSummary
        The belief the period's command was decided on.
    """

    t: float
    dt: float
    command: np.ndarray
    speed: float
    odometry: np.ndarray
    measured_speed: float
    contact_force: float
    contact_force_vector: np.ndarray
    sensation: np.ndarray
    summary: BeliefSummary
