"""The arm of the closed loop: what an embodiment does each control period, and reports.

Two embodiments implement :class:`Arm`: the simulated WAM
(:class:`blindsearch.control.wam.WamArm`: MuJoCo, Cartesian impedance control) and the
kinematic :class:`blindsearch.control.kinematic.PointProbe` (a massless fingertip that
slides on the solids: fast, for tests). Both take a commanded fingertip velocity per
period and report one :class:`StepInfo`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from blindsearch.scene import Scene

ARMS: tuple[str, ...] = ("wam", "point")


def wall_contact(reference: np.ndarray, command: np.ndarray, lo: np.ndarray | None,
                 hi: np.ndarray | None) -> np.ndarray:
    """(3,) -1 / 0 / +1: ``reference`` (the clamped tip reference) sits on the lower /
    upper workspace wall along an axis while ``command`` pushes outward there."""
    out = np.zeros(3)
    if lo is None or hi is None:
        return out
    out[(reference <= lo + 1e-9) & (command < 0)] = -1.0
    out[(reference >= hi - 1e-9) & (command > 0)] = 1.0
    return out
"""Names accepted by :func:`make_arm`."""


@dataclass(frozen=True)
class StepInfo:
    """What one control period of an arm reports.

    Attributes
    ----------
    sensation : (4,) array
        Touch multinomial over (corner, edge, surface, air) at the end of the period.
    goal_touched : bool
        The fingertip touches the goal block.
    contact_force : float
        Magnitude (N) of the contact force on the fingertip and probe, averaged over the
        period (what a force sensor at the tool plate would read).
    odometry : (3,) array
        Tip displacement measured over the period (m, table frame): the integral of
        J(q) q̇ on the WAM.
    q : (7,) array
        Joint angles (rad) at the end of the period; NaN for a probe without joints.
    tip : (3,) array
        True fingertip centre at the end of the period (m, table frame).
    contact_force_vector : (3,) array
        The net contact force on the probe (N, table frame), averaged over the period:
        its direction tells a side face (horizontal) from the top (vertical plus friction).
    contact_force_max : float
        The largest contact force (N) at any simulation step of the period.
    tilt : float
        Probe tilt from vertical (rad) at the end of the period (0 for the point probe).
    at_bound : (3,) array
        -1 / 0 / +1 per axis: at the end of the period the tip is held against the
        workspace's lower / upper wall along that axis (the controller's reference is
        clamped there while the command pushes outward). The workspace's walls are real
        to the arm; the loop tells the belief (``BeliefTracker.step(bound=...)``).
    """

    sensation: np.ndarray
    goal_touched: bool
    contact_force: float
    odometry: np.ndarray
    q: np.ndarray
    tip: np.ndarray
    contact_force_vector: np.ndarray = field(default_factory=lambda: np.zeros(3))
    contact_force_max: float = 0.0
    tilt: float = 0.0
    at_bound: np.ndarray = field(default_factory=lambda: np.zeros(3))


class Arm(Protocol):
    """An embodiment of the search: velocity in, touch and odometry out."""

    def reset(self, tip_position: np.ndarray) -> Any:
        """Put the fingertip at ``tip_position``, at rest, time 0."""

    def teleport(self, tip_position: np.ndarray) -> Any:
        """Move the true fingertip instantly (fault injection); the odometry does not see it."""

    def command(self, v_cmd: np.ndarray) -> StepInfo:
        """Run one control period with commanded fingertip velocity ``v_cmd`` (m/s)."""

    def tip_position(self) -> np.ndarray:
        """The true fingertip centre now (m, table frame)."""


def make_arm(arm: str | Arm, scene: Scene, control_rate: float = 100.0,
             rng: np.random.Generator | None = None, **params: Any) -> Arm:
    """The arm by name ("wam" or "point"), or ``arm`` itself if it is already one.

    ``rng`` drives the point probe's optional odometry noise; the WAM draws no random
    numbers. ``params`` go to the arm's constructor.
    """
    if not isinstance(arm, str):
        return arm
    from blindsearch.errors import BadInput

    if arm == "point":
        from blindsearch.control.kinematic import PointProbe

        return PointProbe(scene, control_rate=control_rate, rng=rng, **params)
    if arm == "wam":
        try:
            from blindsearch.control.wam import WamArm
        except ImportError as e:
            raise BadInput(f"the simulated WAM is not available ({e}); use --arm point") \
                from None
        return WamArm(scene, control_rate=control_rate, **params)
    raise BadInput(f"unknown arm '{arm}' (known: {', '.join(ARMS)})")


def default_arm() -> str:
    """"wam" when the MuJoCo arm can be imported in this install, else "point"."""
    try:
        from blindsearch.control.wam import WamArm  # noqa: F401
    except ImportError:
        return "point"
    return "wam"
