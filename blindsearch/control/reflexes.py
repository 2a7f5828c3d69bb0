"""Safety reflexes: one layer around any search controller.

A controller (the learned policy, greedy, hybrid, infogain) decides a direction from the
belief alone. The touch and the arm tell more than the belief shows: the tip is held back
at the arm's reach, pressed against a side face under the table's rim, hovering over the
table feeling nothing, or believed beside the table below its top. Each of those is a
:class:`Reflex`: a small object that owns its detector, its timer or hysteresis, the
direction it proposes while active, and its statistics. :class:`ReflexArbiter` wraps
any controller with a list of reflexes in priority order (subsumption, after Brooks): the
first reflex that is active proposes the direction, else the inner controller decides.

The loop hands the arbiter one :class:`~blindsearch.control.percept.Percept` per control
period (``observe``: detectors and timers) and asks it for a velocity on every belief
update (``velocity``: proposals, then the inner controller). The loop knows nothing of
the reflexes.

The reflexes (names are also the ``mode`` they write in the trajectory), in their default
priority:

========== ==========================================================================
``lift``   pushed sideways against a solid without moving for ``pressed_after`` s, lift
           straight up; against a side face (the contact force within 60 degrees of
           horizontal) for ``wall_after`` s, lift up and towards the face, over the rim;
           either for ``hold`` s (one timer: it is one behaviour, lifting a finger over a
           ledge, with two triggers)
``blocked`` held back without contact (moving at under a fifth of the command, no contact
           force: the arm's reach or the workspace wall; neither is felt, the wall is
           told to the belief, ``StepInfo.at_bound``) for
           ``after`` s, head for the goal's footprint on the table top for ``hold`` s
``descend`` nothing felt for ``after`` s while x̂ is over the table and above its top: go
           straight down until something is felt
``return`` x̂ more than ``margin`` beyond the table's footprint and ``below`` under its top:
           head for the goal until x̂ is back over the footprint or above the top
========== ==========================================================================

Each comes from a failure seen on the WAM with the learned policy (docs/control.md).
:data:`DEFAULT_REFLEXES` is what the learned controllers run with by default; the
baselines run with none unless given a set (``make_controller(..., reflexes=...)``,
``blindsearch rollout --reflexes``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from blindsearch.belief import BeliefSummary
from blindsearch.control.controllers import NEEDS_MODEL, Controller, Particles
from blindsearch.control.percept import Percept
from blindsearch.scene import AIR, Scene

_UP = (0.0, 0.0, 1.0)


# ------------------------------------------------------------------------ detectors
def stalled(commanded_speed: Any, measured_speed: Any, frac: float = 0.2) -> Any:
    """Moving at under ``frac`` of a (non-zero) commanded speed. Scalars (the reflexes,
    every control period) or arrays (a trajectory, afterwards)."""
    if isinstance(commanded_speed, float) and isinstance(measured_speed, float):
        # Plain floats: the same comparisons, without numpy's per-scalar overhead.
        return commanded_speed > 1e-3 and measured_speed < frac * commanded_speed
    cs = np.asarray(commanded_speed)
    return (cs > 1e-3) & (np.asarray(measured_speed) < frac * cs)


def held_back(commanded_speed: Any, measured_speed: Any, contact_force: Any,
              frac: float = 0.2) -> Any:
    """Held back without contact: :func:`stalled` with no contact force, i.e. stopped by
    the arm's reach or the workspace wall, not by a solid. Scalars or arrays."""
    if isinstance(contact_force, float):
        return stalled(commanded_speed, measured_speed, frac) and contact_force < 1e-6
    return stalled(commanded_speed, measured_speed, frac) & (np.asarray(contact_force) < 1e-6)


def pressed_sideways(command: Any, measured_speed: float, contact_force: float,
                     frac: float = 0.2, max_vertical: float = 0.5,
                     speed: float | None = None) -> bool:
    """Stopped by a solid while pushing sideways: :func:`stalled` with a contact force,
    and the command within 60 degrees of horizontal (|v_z| < ``max_vertical`` |v|:
    pressing down onto the table is not this). ``speed``: ``|command|`` if known."""
    v = np.asarray(command, dtype=float)
    sp = float(np.linalg.norm(v)) if speed is None else speed
    return bool(stalled(sp, float(measured_speed), frac) and contact_force > 1e-6
                and abs(float(v[2])) < max_vertical * sp)


def against_wall(force: Any, min_force: float = 0.5, max_vertical: float = 0.5
                 ) -> np.ndarray | None:
    """The outward horizontal unit normal of a side face the probe is pressed against,
    or None: a contact force of at least ``min_force`` newtons within 60 degrees of
    horizontal (|f_z| < ``max_vertical`` |f|). On the top the force is the normal plus
    friction (coefficient 0.3): within 17 degrees of vertical."""
    # Scalar arithmetic: this runs every control period.
    fx, fy, fz = (float(v) for v in force)
    h2 = fx * fx + fy * fy
    n2 = h2 + fz * fz
    if not n2 >= min_force * min_force or fz * fz >= max_vertical * max_vertical * n2:
        return None
    h = math.sqrt(h2)
    return np.array([fx / h, fy / h, 0.0])


def off_footprint(scene: Scene, x: np.ndarray, margin: float) -> bool:
    """``x`` more than ``margin`` beyond the table's footprint (in x or y)."""
    t = scene.table
    return bool(np.any((x[:2] < t.lo[:2] - margin) | (x[:2] > t.hi[:2] + margin)))


def _check(**values: float) -> None:
    for name, v in values.items():
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive number of seconds or metres, got {v}")


# ------------------------------------------------------------------------ reflexes
class Reflex:
    """One safety behaviour (see the module docstring).

    ``observe(percept)`` runs every control period (the detector and its timer, on the
    percept's clock ``t``, the end of the period); ``propose(t, x_hat)`` runs when the
    arbiter asks for a direction (``t`` the arbiter's clock: the end of the coming period)
    and returns the direction while the reflex is active, else None; ``stats()`` gives its
    counters.
    """

    name = "reflex"

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.activations = 0

    def reset(self) -> None:
        """Forget timers, hysteresis and counters (a new episode)."""
        self.activations = 0

    def observe(self, p: Percept) -> None:
        """Update the detector and timer from one period's percept."""

    def propose(self, t: float, x_hat: np.ndarray) -> np.ndarray | None:
        raise NotImplementedError

    def stats(self) -> dict[str, int]:
        """Counters for the run summary."""
        return {"activations": self.activations}

    def config(self) -> dict[str, Any]:
        raise NotImplementedError


class Lift(Reflex):
    """Lift the finger over a ledge: straight up when pressed sideways without moving for
    ``pressed_after`` s, up and towards a side face (horizontal part ``over_rim`` of the
    vertical one) after ``wall_after`` s against it; for ``hold`` s. The policy knows
    (x̂, U), not the touch: a tip a few millimetres under the rim, told to go on along
    the edge, pushes into the side face or slides to and fro along it until the time runs
    out (15 of 17 failures of one fit before this reflex). 0 disables a trigger."""

    name = "lift"

    def __init__(self, scene: Scene, pressed_after: float = 1.0, wall_after: float = 0.5,
                 hold: float = 1.0, over_rim: float = 0.5) -> None:
        super().__init__(scene)
        if pressed_after < 0 or wall_after < 0 or over_rim < 0:
            raise ValueError("lift: pressed_after, wall_after and over_rim must be >= 0")
        if pressed_after == 0 and wall_after == 0:
            raise ValueError("lift: at least one of pressed_after and wall_after must be > 0")
        _check(hold=hold)
        self.pressed_after, self.wall_after = float(pressed_after), float(wall_after)
        self.hold, self.over_rim = float(hold), float(over_rim)
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.wall_lifts = 0
        self._pressed_for = 0.0
        self._wall_for = 0.0
        self._until = -np.inf
        self._dir = np.array(_UP)

    def observe(self, p: Percept) -> None:
        pressed = pressed_sideways(p.command, p.measured_speed, p.contact_force,
                                   speed=p.speed)
        self._pressed_for = self._pressed_for + p.dt if pressed else 0.0
        if 0 < self.pressed_after <= self._pressed_for and p.t >= self._until:
            self._until = p.t + self.hold
            self._dir = np.array(_UP)
            self.activations += 1
        normal = against_wall(p.contact_force_vector)
        self._wall_for = self._wall_for + p.dt if normal is not None else 0.0
        if (normal is not None and 0 < self.wall_after <= self._wall_for
                and p.t >= self._until):
            d = np.array([-self.over_rim * normal[0], -self.over_rim * normal[1], 1.0])
            self._until = p.t + self.hold
            self._dir = d / np.linalg.norm(d)
            self.activations += 1
            self.wall_lifts += 1

    def propose(self, t: float, x_hat: np.ndarray) -> np.ndarray | None:
        return self._dir.copy() if t < self._until else None

    def stats(self) -> dict[str, int]:
        return {"activations": self.activations, "wall": self.wall_lifts}

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "pressed_after": self.pressed_after,
                "wall_after": self.wall_after, "hold": self.hold, "over_rim": self.over_rim}


class Blocked(Reflex):
    """Held back without contact for ``after`` s (the arm's reach: the direction is one the
    arm cannot follow), head for the goal for ``hold`` s, then hand back. The target is the
    goal's footprint on the table top (``on_top``, default) rather than the block's
    centre 1.25 cm above it: a tip flying at the centre's height over the top is at the
    contact distance, where the touch is half surface, half air, and in 6 of 7 failed WAM
    runs the belief jumped to another hypothesis there; on the top, touch keeps it."""

    name = "blocked"

    def __init__(self, scene: Scene, after: float = 1.0, hold: float = 10.0,
                 on_top: bool = True) -> None:
        super().__init__(scene)
        _check(after=after, hold=hold)
        self.after, self.hold, self.on_top = float(after), float(hold), bool(on_top)
        self.target = scene.goal_center.copy()
        if self.on_top:
            self.target[2] = scene.table_top
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._for = 0.0
        self._until = -np.inf

    def observe(self, p: Percept) -> None:
        held = held_back(p.speed, p.measured_speed, p.contact_force)
        self._for = self._for + p.dt if held else 0.0
        if self._for >= self.after and p.t >= self._until:
            self._until = p.t + self.hold
            self.activations += 1

    def propose(self, t: float, x_hat: np.ndarray) -> np.ndarray | None:
        return self.target - x_hat if t < self._until else None

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "after": self.after, "hold": self.hold,
                "on_top": self.on_top}


class Descend(Reflex):
    """Nothing felt (air, no contact force) for ``after`` s while x̂ is over the table's
    footprint and above its top: straight down until something is felt. Over the table
    the demonstrators never hover: in the air they go down until they touch; a learned
    field can hold a limit cycle a few centimetres above the top (3 of 8 failures of one
    fit before this reflex). Counted once per descent."""

    name = "descend"

    def __init__(self, scene: Scene, after: float = 5.0) -> None:
        super().__init__(scene)
        _check(after=after)
        self.after = float(after)
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._for = 0.0
        self._on = False

    def observe(self, p: Percept) -> None:
        nothing = p.sensation[AIR] > 0.5 and p.contact_force < 1e-6
        self._for = self._for + p.dt if nothing else 0.0

    def propose(self, t: float, x_hat: np.ndarray) -> np.ndarray | None:
        if (self._for >= self.after and x_hat[2] > self.scene.table_top
                and not off_footprint(self.scene, x_hat, 0.0)):
            if not self._on:
                self.activations += 1
            self._on = True
            return np.array([0.0, 0.0, -1.0])
        self._on = False
        return None

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "after": self.after}


class Return(Reflex):
    """x̂ more than ``margin`` beyond the table's footprint and more than ``below`` under
    its top (nothing to find there, and no demonstrator went there): head for the goal's
    centre until x̂ is over the footprint or above the top (hysteresis: with one threshold
    a belief wandering along it switched this on and off up to 181 times a run). From
    there the goal lies inwards, onto the side face (felt; then ``lift`` takes the tip
    over the rim), not down beside the table to the workspace floor, where nothing is
    felt and the belief was lost in 4 of 7 failed WAM runs. The margin (1 cm, the contact
    distance) keeps a tip touching the side face from counting as beside the table.

    ``above`` (default 5 cm; 0: off) widens the region upwards: x̂ more than ``far`` (4 cm)
    beyond the footprint and less than ``above`` over the top counts too, until x̂ is over
    the footprint or ``above`` over the top. That band (a tip that slid off an edge into
    the air, level with the top) is where the demonstrations have no direction to teach:
    of the training triples with x̂ from 1 cm under to 5 cm over the top and more than 4 cm
    beyond the footprint, the mean inward heading is 0.00 (330 triples; within 2 cm of the
    edge, where the demonstrators step back, +0.27), and the learned policy hovered there
    with a right belief until the belief spread and was lost (docs/control.md, "Beside the
    table, level with its top"). The side start regions lie above it (5.5 cm and more over
    the top): an approach from one that comes down into the band while still beside the
    table is sent inwards (on the WAM from the left region, seeds 0-2, once each; all
    three reached).
    """

    name = "return"

    def __init__(self, scene: Scene, below: float = 0.01, margin: float = 0.01,
                 above: float = 0.05, far: float = 0.04) -> None:
        super().__init__(scene)
        if not (below >= 0 and margin >= 0 and above >= 0 and far >= 0):
            raise ValueError("return: below, margin, above and far must be >= 0")
        self.below, self.margin = float(below), float(margin)
        self.above, self.far = float(above), float(far)
        self.goal = scene.goal_center
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._on = False

    def _beside_and_low(self, x_hat: np.ndarray, margin: float, below: float) -> bool:
        return (off_footprint(self.scene, x_hat, margin)
                and x_hat[2] < self.scene.table_top - below)

    def _in_region(self, x_hat: np.ndarray) -> bool:
        if self._on:  # until over the footprint or above the region's top
            return self._beside_and_low(x_hat, 0.0, -self.above)
        return (self._beside_and_low(x_hat, self.margin, self.below)
                or (self.above > 0 and self._beside_and_low(x_hat, self.far, -self.above)))

    def propose(self, t: float, x_hat: np.ndarray) -> np.ndarray | None:
        low = self._in_region(x_hat)
        if low and not self._on:
            self.activations += 1
        self._on = low
        return self.goal - x_hat if low else None

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "below": self.below, "margin": self.margin,
                "above": self.above, "far": self.far}


REFLEXES: dict[str, type[Reflex]] = {r.name: r for r in (Lift, Blocked, Descend, Return)}
"""Every reflex by name, in the default priority order."""

DEFAULT_REFLEXES: tuple[str, ...] = tuple(REFLEXES)
"""The set the learned controllers run with by default (every reflex, default settings)."""


def default_reflexes(controller: str) -> tuple[str, ...]:
    """The reflex names a controller runs with when none are asked for: every reflex for
    the learned controllers (``gmr``, ``gmr-plain``, ``hybrid``), none for the baselines
    (``greedy``, ``infogain``, ``coastal``), as in the paper."""
    return DEFAULT_REFLEXES if controller in NEEDS_MODEL else ()


def reflex_names(text: str, controller: str) -> list[str]:
    """The reflex names a keyword or list asks for: "default" (:func:`default_reflexes`),
    "all", "none", or names separated by commas, in priority order."""
    text = text.strip()
    if text == "default":
        return list(default_reflexes(controller))
    if text == "all":
        return list(DEFAULT_REFLEXES)
    if text == "none":
        return []
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in REFLEXES]
    if unknown:
        raise ValueError(f"unknown reflex {unknown[0]!r} (known: {', '.join(REFLEXES)}; "
                         "or all, none, default)")
    return names


def make_reflexes(spec: Sequence[str | dict[str, Any] | Reflex] | None, scene: Scene
                  ) -> list[Reflex]:
    """Reflexes from a spec, in its order (the priority order).

    Each item is a name from :data:`REFLEXES` (default settings), a dict ``{"name": ...,
    **settings}`` (what :meth:`Reflex.config` writes, so a recorded configuration builds
    the same set again) or a ready :class:`Reflex`. None or empty: no reflex.
    """
    out: list[Reflex] = []
    for item in spec or ():
        if isinstance(item, Reflex):
            out.append(item)
            continue
        params = {"name": item} if isinstance(item, str) else dict(item)
        name = params.pop("name", None)
        if name not in REFLEXES:
            raise ValueError(f"unknown reflex {name!r} (known: {', '.join(REFLEXES)})")
        try:
            out.append(REFLEXES[name](scene, **params))
        except TypeError as e:
            raise ValueError(f"bad setting for reflex '{name}': {e}") from None
    names = [r.name for r in out]
    if len(set(names)) != len(names):
        raise ValueError(f"a reflex appears twice in {names}")
    return out


# ------------------------------------------------------------------------ the layer
class ReflexArbiter(Controller):
    """Reflexes around any controller: the first active reflex in priority order proposes
    the direction, else the inner controller decides (subsumption).

    It is itself a :class:`~blindsearch.control.controllers.Controller` with the inner
    controller's name, speed law and capabilities, so the loop runs either the same way.
    A reflex's direction goes at the speed law's speed; otherwise the inner controller's
    velocity passes through untouched. ``mode`` is the acting reflex's name or the inner
    controller's mode. The inner controller is not asked while a reflex acts: its strategy
    state stays where it was (the learned policy's followed mode; the hybrid's hand-over
    is decided when the reflex has finished).

    Parameters
    ----------
    inner : Controller
        The search controller (learned policy, greedy, hybrid, infogain, ...).
    reflexes : sequence of Reflex
        In priority order (first wins); see :func:`make_reflexes`.
    """

    def __init__(self, inner: Controller, reflexes: Sequence[Reflex]) -> None:
        super().__init__(inner.scene, inner.speed_law)
        self.inner = inner
        self.reflexes = tuple(reflexes)
        self.name = inner.name
        self.wants_particles = inner.wants_particles
        self._seconds = {r.name: 0.0 for r in self.reflexes}

    def reset(self, rng: np.random.Generator) -> None:
        super().reset(rng)
        self.inner.reset(rng)
        for r in self.reflexes:
            r.reset()
        self._seconds = {r.name: 0.0 for r in self.reflexes}

    def advance(self, dt: float) -> None:
        super().advance(dt)
        self.inner.advance(dt)

    def velocity(self, summary: BeliefSummary, heading: np.ndarray,
                 belief: Particles | None = None) -> np.ndarray:
        """The first active reflex's direction at the speed law's speed, else the inner
        controller's own velocity (its direction and speed, untouched)."""
        x_hat = np.asarray(summary.x_hat, dtype=float)
        for r in self.reflexes:
            d = r.propose(self.t, x_hat)
            if d is not None:
                self.mode = r.name
                self.last_weights = None
                self.n_switches = self.inner.n_switches
                return self._at_speed(summary, d)
        # One "keep going the way we went" for the layer and its controller: a degenerate
        # direction of either falls back on the last direction of either.
        self.inner._last_dir = self._last_dir
        v = self.inner.velocity(summary, heading, belief)
        self._last_dir = self.inner._last_dir
        self.mode = self.inner.mode
        self.last_weights = self.inner.last_weights
        self.n_switches = self.inner.n_switches
        return v

    def observe(self, percept: Percept) -> None:
        if self.mode in self._seconds:  # the command of this period was the reflex's
            self._seconds[self.mode] += percept.dt
        for r in self.reflexes:
            r.observe(percept)
        self.inner.observe(percept)

    def u_scaled(self, summary: BeliefSummary) -> float:
        return self.inner.u_scaled(summary)

    def reflex_stats(self) -> dict[str, dict[str, float]]:
        """``{name: {"activations": n, "seconds": s, ...}}``: how often each reflex
        started, how long it commanded the arm, and its own counters."""
        return {r.name: {**r.stats(), "seconds": self._seconds[r.name]}
                for r in self.reflexes}

    def config(self) -> dict[str, Any]:
        return {**self.inner.config(), "reflexes": [r.config() for r in self.reflexes]}
