"""One control period of the closed loop (method.md section 6, the paper's Figure 5)::

    sensation + odometry -> BeliefTracker (particle filter -> belief GMM -> x̂, U)
                         -> controller (direction x speed law) -> arm.command(v)
                         -> Percept (motion, force, touch) -> controller.observe

Choices (parameters of :class:`Stepper`):

* ``belief_every``: the belief is updated every that many control periods, with the
  odometry summed over them and the latest sensation (1 = every period). The controller
  is asked for a velocity on each update and its output is held in between (its inputs
  have not changed). Period 0 stands still and feels: the first update uses its sensation.
* ``heading``: the direction-consistency reference handed to the controller. "measured"
  (default): the direction of the tip's measured motion over the last period (odometry;
  the robot knows it from J(q) q̇), falling back to the last command when the tip is
  (nearly) still, e.g. pushed against a face; "command": the last commanded direction.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from blindsearch.belief import BeliefSummary, BeliefTracker
from blindsearch.control.arm import Arm, StepInfo
from blindsearch.control.controllers import SearchController
from blindsearch.control.percept import Percept

HEADINGS: tuple[str, ...] = ("measured", "command")


@dataclass(frozen=True)
class Teleport:
    """Move the true fingertip to ``target`` once, without telling the filter.

    Triggered at ``at_time`` (s) if given, else when ``getattr(summary, feature)`` first
    falls below ``below`` (after ``min_time`` seconds). With neither given the trigger is
    "localised": ``sigma_max < 0.01`` m.
    """

    target: tuple[float, float, float]
    at_time: float | None = None
    below: float | None = None
    feature: str = "sigma_max"
    min_time: float = 0.5

    def due(self, t: float, summary: BeliefSummary) -> bool:
        if self.at_time is not None:
            return t >= self.at_time
        below = 0.01 if self.below is None else self.below
        return t >= self.min_time and float(getattr(summary, self.feature)) < below


@dataclass(frozen=True)
class Period:
    """What one :meth:`Stepper.step` did: from ``t0`` to ``t1`` (s), the arm's report, the
    commanded velocity and its norm, whether the belief was updated first, and whether the
    true tip was teleported at the end (``info`` is from before the jump)."""

    t0: float
    t1: float
    info: StepInfo
    command: np.ndarray
    speed: float
    fresh: bool
    teleported: bool = False


class Stepper:
    """Arm, belief tracker and controller, advanced one control period at a time.

    Parameters
    ----------
    arm : Arm
        Reset to the start already.
    tracker : BeliefTracker
        The robot's belief.
    controller : SearchController
        Reset for the episode already.
    dt : float
        The control period (s).
    belief_every : int
        Belief update every that many periods.
    heading : {"measured", "command"}
        Direction-consistency reference (see the module docstring).
    filter_noise : float, optional
        Motion-noise standard deviation (m per belief step); None = the tracker's own.
    teleport : Teleport, optional
        Fault injection: checked after every period (not once the goal is touched); when
        due, the arm's true tip jumps and ``teleported_at`` records when.
    walls : bool
        Tell the belief when the arm is held against a workspace wall (``StepInfo.at_bound``;
        default True). False: the touch alone, as before the walls were observed.
    """

    def __init__(self, arm: Arm, tracker: BeliefTracker, controller: SearchController, dt: float,
                 belief_every: int = 2, heading: str = "measured",
                 filter_noise: float | None = None, teleport: Teleport | None = None,
                 walls: bool = True) -> None:
        if heading not in HEADINGS:
            raise ValueError("heading must be 'measured' or 'command'")
        if belief_every < 1:
            raise ValueError("belief_every must be >= 1")
        self.arm, self.tracker, self.controller = arm, tracker, controller
        self.dt, self.belief_every, self.heading = float(dt), int(belief_every), heading
        self.filter_noise = filter_noise
        self.walls = bool(walls)
        self.teleport = teleport
        self.teleported_at: float | None = None
        self.summary = tracker.summary()
        self.t = 0.0
        self.n_belief = 0
        self.timing = {"physics": 0.0, "belief": 0.0, "controller": 0.0}
        self._info: StepInfo | None = None
        self._odo = np.zeros(3)  # odometry since the last belief update
        self._pending = 0  # periods since the last belief update
        self._v = np.zeros(3)
        self._last_cmd_dir = np.zeros(3)
        self._heading = np.zeros(3)

    def step(self) -> Period:
        """Run one control period: the belief update when due, then :meth:`act`."""
        fresh = self.belief_due()
        if fresh:
            self.update_belief()
        return self.act(decide=fresh)

    def belief_due(self) -> bool:
        """A belief update is due before the next period (never before period 0)."""
        return self._info is not None and (self.n_belief == 0
                                           or self._pending >= self.belief_every)

    def update_belief(self) -> None:
        """Update the belief with the odometry since the last update and the latest touch."""
        t0 = time.perf_counter()
        info = self._info
        bound = info.at_bound if self.walls else None
        self.summary = self.tracker.step(self._odo, np.asarray(info.sensation, dtype=float),
                                         self.filter_noise, bound)
        self.timing["belief"] += time.perf_counter() - t0
        self._odo[:] = 0.0
        self._pending = 0
        self.n_belief += 1

    def act(self, decide: bool) -> Period:
        """One period of motion: time passes, the controller decides (``decide``: a new
        velocity from the current belief; else the last one is held), the arm moves, and
        the controller observes what happened."""
        c, clock, timing = self.controller, time.perf_counter, self.timing
        t0 = clock()
        c.advance(self.dt)
        if decide:
            belief = (self.tracker.particles, self.tracker.weights) if c.wants_particles \
                else None
            self._v = np.asarray(c.velocity(self.summary, self._heading, belief), dtype=float)
        timing["controller"] += clock() - t0
        v = self._v
        sp = float(np.linalg.norm(v))
        if sp > 1e-12:
            self._last_cmd_dir = v / sp

        t0 = clock()
        info = self.arm.command(v)
        timing["physics"] += clock() - t0
        self._pending += 1
        odo = np.asarray(info.odometry, dtype=float)
        self._odo += odo
        on = float(np.linalg.norm(odo))
        # Measured heading: the tip's own motion, unless it barely moved (blocked, or
        # just starting), when the command is the better statement of where we go.
        if self.heading == "measured" and on > 0.2 * max(sp, 1e-3) * self.dt:
            self._heading = odo / on
        else:
            self._heading = self._last_cmd_dir.copy()
        t_start, t_end = self.t, self.t + self.dt
        t0 = clock()
        c.observe(Percept(t=t_end, dt=self.dt, command=v, speed=sp, odometry=odo,
                          measured_speed=on / self.dt, contact_force=float(info.contact_force),
                          contact_force_vector=np.asarray(info.contact_force_vector,
                                                          dtype=float),
                          sensation=np.asarray(info.sensation, dtype=float),
                          summary=self.summary))
        timing["controller"] += clock() - t0
        self.t = t_end
        self._info = info
        jump = (self.teleport is not None and self.teleported_at is None
                and not info.goal_touched and self.teleport.due(t_end, self.summary))
        if jump:
            self.arm.teleport(np.asarray(self.teleport.target, dtype=float))
            self.teleported_at = t_end
        return Period(t_start, t_end, info, v, sp, decide, bool(jump))

    @property
    def heading_estimate(self) -> np.ndarray:
        """The direction-consistency reference the controller gets next (see ``heading``)."""
        return self._heading.copy()
