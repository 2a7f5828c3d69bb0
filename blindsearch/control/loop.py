"""The closed search loop (method.md section 6, the paper's Figure 5).

One control period::

    sensation + odometry  ->  BeliefTracker (particle filter -> belief GMM -> x̂, U)
                          ->  controller (direction x speed law)  ->  arm.command(v)
                          ->  new sensation + odometry ...

until the goal block is touched or the time budget is spent. The arm is a
:class:`blindsearch.control.wam.WamArm` (MuJoCo, impedance control) or the kinematic
:class:`blindsearch.control.kinematic.PointProbe`; both report a
:class:`~blindsearch.control.kinematic.StepInfo` per period.

Choices (named parameters of :func:`run_episode`):

* ``belief_every``: the belief is updated every that many control periods, with the
  odometry summed over them and the latest sensation (1 = every period). The controller's
  output is held in between (its inputs have not changed).
* ``heading``: the direction-consistency reference handed to the controller. "measured"
  (default): the direction of the tip's measured motion over the last period (odometry;
  the robot knows it from J(q) q̇), falling back to the last command when the tip is
  (nearly) still, e.g. pushed against a face; "command": the last commanded direction.
* ``init``: the initial belief. "region" (uniform over the start region: the
  demonstrators' protocol, the default when the start is a region), "workspace" (uniform
  over the workspace: the default for an explicit start point), "perfect" (every particle
  within 1 mm of the true start), or anything the tracker's ``init`` accepts.
* Fault injection (:class:`Teleport`): the true tip is moved at a given time, or when a
  belief field (default ``sigma_max``, the largest standard deviation of the heaviest
  belief component) first falls below a threshold, i.e. once localised. The filter is
  not told.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from blindsearch.scene import AIR, FEATURES, Box, Scene, StartRegion

ARMS: tuple[str, ...] = ("wam", "point")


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

    def due(self, t: float, summary: Any) -> bool:
        if self.at_time is not None:
            return t >= self.at_time
        below = 0.01 if self.below is None else self.below
        return t >= self.min_time and float(getattr(summary, self.feature)) < below


@dataclass
class EpisodeResult:
    """One closed-loop run.

    Attributes
    ----------
    reached : bool
        The goal block was touched within the time budget.
    path_length : float
        Length of the true fingertip path (m).
    duration : float
        Simulated time (s) until the goal was touched or the budget ran out.
    trajectory : pandas.DataFrame
        One row per control period (see :data:`TRAJECTORY_COLUMNS`).
    summary : dict
        reached, time, path length, final error, mode switches, where it ended, timings...
    particles : dict or None
        Decimated particles (``t`` (M,), ``particles`` (M, n, 3), ``weights`` (M, n))
        when asked for.
    """

    reached: bool
    path_length: float
    duration: float
    trajectory: pd.DataFrame
    summary: dict[str, Any]
    particles: dict[str, np.ndarray] | None = field(default=None, repr=False)


TRAJECTORY_COLUMNS: dict[str, str] = {
    "t": "time since the start (s)",
    "x": "true fingertip x (m, table frame)", "y": "true fingertip y", "z": "true fingertip z",
    "bx": "believed x̂ x (m)", "by": "believed y", "bz": "believed z",
    "err": "|x̂ - x| (m)",
    "U": "belief U (entropy upper bound, nats)", "H_lower": "entropy lower bound (nats)",
    "sigma_max": "largest std of the heaviest belief component (m)",
    "u_scaled": "the policy's U rescaled to [0, 1] (NaN without a model)",
    "n_modes": "belief GMM components", "ess": "effective sample size",
    "resampled": "the filter resampled", "reinit": "the filter reinitialised",
    "s_corner": "sensation: corner", "s_edge": "sensation: edge",
    "s_surface": "sensation: surface", "s_air": "sensation: air",
    "goal_touched": "the fingertip touches the goal",
    "vx": "commanded velocity x (m/s)", "vy": "commanded y", "vz": "commanded z",
    "speed": "commanded speed (m/s)", "contact_force": "contact force (N)",
    "mode": "which controller acted (gmr / greedy / infogain ...)",
    "n_switches": "mode switches so far",
    "teleported": "the true tip was teleported at this step",
    **{f"q{i}": f"joint {i} angle (rad; NaN for the point probe)" for i in range(7)},
    "mode_weights": "the policy's component weights (list; empty without a model)",
}
"""Columns of :attr:`EpisodeResult.trajectory` and what they hold."""


def make_arm(arm: str | Any, scene: Scene, control_rate: float = 100.0,
             rng: np.random.Generator | None = None, **params: Any) -> Any:
    """The arm by name ("wam" or "point"), or ``arm`` itself if it is already one."""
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
    """"wam" when the MuJoCo arm is available in this install, else "point"."""
    try:
        from blindsearch.control import wam  # noqa: F401
    except ImportError:
        return "point"
    return "wam" if hasattr(wam, "WamArm") else "point"


def classify_place(scene: Scene, p: np.ndarray, margin: float = 0.005) -> str:
    """Where a fingertip position is: "off-table" (beside or below the top), or the
    dominant touch feature there ("corner", "edge", "surface", "air") above the top."""
    p = np.asarray(p, dtype=float)
    t = scene.table
    beyond = np.any(p[:2] < t.lo[:2] - margin) or np.any(p[:2] > t.hi[:2] + margin)
    if beyond or p[2] < scene.table_top - scene.contact_distance:
        return "off-table"
    return FEATURES[int(np.argmax(scene.sensation(p[None])[0]))]


def _resolve_start(scene: Scene, start: Any, rng: np.random.Generator
                   ) -> tuple[np.ndarray, StartRegion | None]:
    if isinstance(start, str):
        start = scene.start_region(start)
    if isinstance(start, StartRegion):
        return start.sample(1, rng)[0], start
    p = np.asarray(start, dtype=float).reshape(3)
    if not np.all(np.isfinite(p)):
        raise ValueError("start must be finite")
    return p, None


def _resolve_init(init: Any, start: np.ndarray, region: StartRegion | None, n: int,
                  rng: np.random.Generator) -> Any:
    if init is None:
        init = "region" if region is not None else "workspace"
    if isinstance(init, str):
        if init == "region":
            if region is None:
                raise ValueError("init='region' needs a start region")
            return region
        if init == "workspace":
            return None
        if init == "perfect":
            return start + rng.normal(0.0, 0.001, size=(n, 3))
        raise ValueError(f"unknown init '{init}' (region, workspace, perfect)")
    if isinstance(init, Box | StartRegion):
        return init
    return np.asarray(init, dtype=float)


def run_episode(controller: Any, scene: Scene, start: Any, rng: np.random.Generator,
                teleport: Teleport | None = None, *, arm: str | Any = "point",
                n_particles: int = 1000, init: Any = None, time_budget: float = 120.0,
                control_rate: float = 100.0, belief_every: int = 2,
                filter_noise: float | None = None, heading: str = "measured",
                tracker_params: dict[str, Any] | None = None,
                arm_params: dict[str, Any] | None = None, record_particles: int = 0,
                particles_every: int = 10, uniform_rate: float | None = 0.1,
                tracker: Any = None) -> EpisodeResult:
    """Run one closed-loop search.

    Parameters
    ----------
    controller
        From :func:`blindsearch.control.make_controller`.
    scene : Scene
        The map.
    start : (3,) array, StartRegion or str
        The true start of the fingertip, or a start region (name) to draw it from.
    rng : numpy.random.Generator
        The episode's random stream (split into start, filter, controller and arm streams).
    teleport : Teleport, optional
        Fault injection.
    arm : "point", "wam", or an arm object
        The embodiment (see the module docstring).
    n_particles : int
        Particles of the belief filter.
    init : str, Box, StartRegion or (N, 3) array, optional
        The initial belief (see the module docstring).
    time_budget : float
        Simulated seconds before the run is declared a failure.
    control_rate : float
        Control periods per second.
    belief_every : int
        Belief update every that many periods.
    filter_noise : float, optional
        Motion-noise standard deviation (m per belief step) for the filter's prediction;
        None = the tracker's default.
    heading : {"measured", "command"}
        Direction-consistency reference (see the module docstring).
    tracker_params, arm_params : dict, optional
        Extra keyword arguments for the tracker and the arm.
    uniform_rate : float or None
        Fraction of the particles re-drawn uniformly over the workspace *per second*
        (the recovery particles of method.md section 2). The filter re-draws a fraction
        per step, so the per-step fraction is ``uniform_rate * belief_every /
        control_rate``: 0.1/s is the 1 % per step of a 10 Hz reconstruction, which keeps
        the robot's belief (and so its U) diffusing in the air at the rate the policy saw
        in training. None = the tracker's default per step.
    record_particles : int
        Keep that many particles (evenly spaced indices) every ``particles_every`` belief
        steps for viewers (0 = none).
    tracker : optional
        A ready tracker to use instead of building a
        :class:`blindsearch.belief.BeliefTracker` (tests, ablations).

    Returns
    -------
    EpisodeResult
    """
    if heading not in ("measured", "command"):
        raise ValueError("heading must be 'measured' or 'command'")
    if belief_every < 1:
        raise ValueError("belief_every must be >= 1")
    r_start, r_filter, r_ctrl, r_arm = rng.spawn(4)
    start_pos, region = _resolve_start(scene, start, r_start)
    init_obj = _resolve_init(init, start_pos, region, n_particles, r_start)
    dt = 1.0 / control_rate
    arm_obj = make_arm(arm, scene, control_rate, rng=r_arm, **(arm_params or {}))
    arm_obj.reset(start_pos)
    if tracker is None:
        from blindsearch.belief import ROBOT_MOTION, BeliefTracker

        # The robot's odometry (J(q) qdot) is precise: the robot motion model, with the
        # belief step's real duration for its diffusion term, unless told otherwise.
        tp = {"motion": ROBOT_MOTION, "dt": belief_every / control_rate,
              **(tracker_params or {})}
        if uniform_rate is not None and "uniform_fraction" not in tp:
            tp["uniform_fraction"] = min(0.5, uniform_rate * belief_every / control_rate)
        tracker = BeliefTracker(scene, n_particles=n_particles, rng=r_filter, init=init_obj,
                                **tp)
    controller.reset(r_ctrl)
    model = getattr(controller, "model", None)
    wants_particles = getattr(controller, "name", "") == "infogain"

    n_max = int(np.ceil(time_budget * control_rate)) + 2
    cols_f = ["t", "x", "y", "z", "bx", "by", "bz", "err", "U", "H_lower", "sigma_max",
              "u_scaled", "n_modes", "ess", "s_corner", "s_edge", "s_surface", "s_air",
              "vx", "vy", "vz", "speed", "contact_force", "n_switches"] + \
             [f"q{i}" for i in range(7)]
    rec = np.full((n_max, len(cols_f)), np.nan)
    ci = {c: i for i, c in enumerate(cols_f)}
    flags = np.zeros((n_max, 4), dtype=bool)  # resampled, reinit, goal_touched, teleported
    modes: list[str] = []
    weights_rec: list[np.ndarray] = []
    p_t: list[float] = []
    p_x: list[np.ndarray] = []
    p_w: list[np.ndarray] = []
    timing = {"physics": 0.0, "belief": 0.0, "controller": 0.0}
    wall0 = _time.perf_counter()

    # Period 0 stands still and feels: the first belief update uses its sensation, then
    # one update every `belief_every` periods. Row k describes period k (t = its end).
    summary = tracker.summary()
    info = None
    odo_acc = np.zeros(3)
    pending = 0
    n_belief = 0
    last_cmd_dir = np.zeros(3)
    cur_heading = np.zeros(3)
    t_now = 0.0
    reached = False
    teleported_at: float | None = None
    err_before_teleport = float("nan")
    v = np.zeros(3)
    blocked_for = 0.0
    pressed_for = 0.0
    notify_blocked = getattr(controller, "notify_blocked", None)
    notify_pressed = getattr(controller, "notify_pressed", None)
    wall_for = 0.0
    notify_wall = getattr(controller, "notify_wall", None)
    air_for = 0.0
    notify_air = getattr(controller, "notify_air", None)
    k = 0
    while not reached and t_now < time_budget - 1e-9:
        fresh = False
        if info is not None and (n_belief == 0 or pending >= belief_every):
            t0 = _time.perf_counter()
            summary = tracker.step(odo_acc, np.asarray(info.sensation, dtype=float),
                                   filter_noise)
            timing["belief"] += _time.perf_counter() - t0
            odo_acc[:] = 0.0
            pending = 0
            n_belief += 1
            fresh = True
            if record_particles and n_belief % particles_every == 1:
                parts = np.asarray(tracker.particles)
                idx = np.linspace(0, len(parts) - 1, min(record_particles, len(parts)))
                idx = idx.astype(int)
                p_t.append(t_now)
                p_x.append(parts[idx].astype(np.float32))
                p_w.append(np.asarray(tracker.weights)[idx].astype(np.float32))
        t0 = _time.perf_counter()
        if hasattr(controller, "advance"):
            controller.advance(dt)
        if fresh:
            belief = (tracker.particles, tracker.weights) if wants_particles else None
            v = np.asarray(controller.velocity(summary, cur_heading, belief), dtype=float)
        timing["controller"] += _time.perf_counter() - t0
        sp = float(np.linalg.norm(v))
        if sp > 1e-12:
            last_cmd_dir = v / sp

        t0 = _time.perf_counter()
        info = arm_obj.command(v)
        timing["physics"] += _time.perf_counter() - t0
        pending += 1
        odo = np.asarray(info.odometry, dtype=float)
        odo_acc += odo
        on = float(np.linalg.norm(odo))
        # Measured heading: the tip's own motion, unless it barely moved (blocked, or
        # just starting), when the command is the better statement of where we go.
        if heading == "measured" and on > 0.2 * max(sp, 1e-3) * dt:
            cur_heading = odo / on
        else:
            cur_heading = last_cmd_dir.copy()

        # Held back without contact (moving at under a fifth of the command, no contact
        # force): the arm's reach or the workspace wall, which no sensation reports. The
        # controller is told for how long (the learned policy then falls back, see
        # GMRController.notify_blocked).
        force = float(info.contact_force)
        blocked_for = blocked_for + dt if held_back(sp, on / dt, force) else 0.0
        if notify_blocked is not None:
            notify_blocked(blocked_for)
        # Pushed sideways against a solid without moving (GMRController.notify_pressed).
        pressed_for = pressed_for + dt if pressed_sideways(v, on / dt, force) else 0.0
        if notify_pressed is not None:
            notify_pressed(pressed_for)
        # Against a side face, below a rim (GMRController.notify_wall).
        wall = against_wall(getattr(info, "contact_force_vector", None))
        wall_for = wall_for + dt if wall is not None else 0.0
        if notify_wall is not None:
            notify_wall(wall_for, wall)
        # Nothing felt (GMRController.notify_air).
        air_for = air_for + dt if (info.sensation[AIR] > 0.5 and force < 1e-6) else 0.0
        if notify_air is not None:
            notify_air(air_for)

        tip = np.asarray(info.tip, dtype=float)
        row = rec[k]
        row[ci["t"]] = t_now + dt
        row[ci["x"]:ci["z"] + 1] = tip
        xh = np.asarray(summary.x_hat, dtype=float)
        row[ci["bx"]:ci["bz"] + 1] = xh
        row[ci["err"]] = float(np.linalg.norm(xh - tip))
        row[ci["U"]] = float(summary.U)
        row[ci["H_lower"]] = float(summary.H_lower)
        row[ci["sigma_max"]] = float(summary.sigma_max)
        if model is not None and hasattr(model, "scale_u"):
            row[ci["u_scaled"]] = float(model.scale_u(
                float(getattr(summary, getattr(model, "u_feature", "H_upper")))))
        row[ci["n_modes"]] = float(summary.n_modes)
        row[ci["ess"]] = float(summary.ess)
        row[ci["s_corner"]:ci["s_air"] + 1] = np.asarray(info.sensation, dtype=float)
        row[ci["vx"]:ci["vz"] + 1] = v
        row[ci["speed"]] = sp
        row[ci["contact_force"]] = float(info.contact_force)
        row[ci["n_switches"]] = float(getattr(controller, "n_switches", 0))
        row[ci["q0"]:ci["q6"] + 1] = np.asarray(info.q, dtype=float)
        flags[k, 0] = bool(summary.resampled)
        flags[k, 1] = bool(summary.reinit)
        flags[k, 2] = bool(info.goal_touched)
        modes.append(str(getattr(controller, "mode", getattr(controller, "name", ""))))
        lw = getattr(controller, "last_weights", None)
        weights_rec.append(np.asarray(lw, dtype=np.float32) if lw is not None
                           else np.zeros(0, np.float32))
        reached = bool(info.goal_touched)
        k += 1
        t_now += dt
        if (teleport is not None and teleported_at is None and not reached
                and teleport.due(t_now, summary)):
            err_before_teleport = float(row[ci["err"]])
            arm_obj.teleport(np.asarray(teleport.target, dtype=float))
            teleported_at = t_now
            flags[k - 1, 3] = True

    wall = _time.perf_counter() - wall0
    traj = pd.DataFrame(rec[:k], columns=cols_f)
    traj["n_modes"] = traj["n_modes"].astype("int64")
    traj["n_switches"] = traj["n_switches"].astype("int64")
    traj["resampled"] = flags[:k, 0]
    traj["reinit"] = flags[:k, 1]
    traj["goal_touched"] = flags[:k, 2]
    traj["teleported"] = flags[:k, 3]
    traj["mode"] = pd.Series(modes, dtype="string")
    traj["mode_weights"] = weights_rec
    traj = traj[[c for c in TRAJECTORY_COLUMNS if c in traj.columns]]

    pos = traj[["x", "y", "z"]].to_numpy()
    path = np.vstack([start_pos[None], pos])
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    if teleported_at is not None:
        # the teleport jump is not travelled
        jump = int(np.flatnonzero(traj["teleported"].to_numpy())[0]) + 1
        if jump < len(seg):
            seg[jump] = 0.0
    path_length = float(seg.sum())
    duration = float(traj["t"].iloc[-1]) if k else 0.0
    end = pos[-1] if k else start_pos
    err = traj["err"].to_numpy()
    final_err = float(err[-1]) if k else float("nan")
    summary_out: dict[str, Any] = {
        "controller": getattr(controller, "name", type(controller).__name__),
        "reached": bool(reached),
        "time": duration,
        "path_length": path_length,
        "final_error": final_err,
        "n_switches": int(getattr(controller, "n_switches", 0)),
        "n_blocked": int(getattr(controller, "n_blocked", 0)),
        "n_lifts": int(getattr(controller, "n_lifts", 0)),
        "n_wall_lifts": int(getattr(controller, "n_wall_lifts", 0)),
        "n_descents": int(getattr(controller, "n_descents", 0)),
        "n_returns": int(getattr(controller, "n_returns", 0)),
        "start": start_pos.tolist(),
        "start_region": region.name if region is not None else None,
        "end": np.asarray(end).tolist(),
        "end_place": "goal" if reached else classify_place(scene, end),
        "steps": int(k),
        "belief_steps": int(n_belief),
        "reinits": int(traj["reinit"].sum()),
        "min_sigma_max": float(np.nanmin(traj["sigma_max"])) if k else float("nan"),
        "localised_at": _first_time(traj, traj["sigma_max"].to_numpy() < 0.01),
        "median_error": float(np.nanmedian(err)) if k else float("nan"),
        "lost": bool(final_err > 0.03),
        "stuck": _stuck(traj, control_rate),
        "time_off_table": float(np.mean([classify_place(scene, p) == "off-table"
                                         for p in pos[::10]])) * duration if k else 0.0,
        "teleported_at": teleported_at,
        "teleport_target": list(teleport.target) if teleport is not None else None,
        "error_before_teleport": err_before_teleport if teleported_at is not None else None,
        "recovered": _recovered(traj, teleported_at) if teleported_at is not None else None,
        "wall_time": wall,
        "timing": timing,
    }
    summary_out["failure"] = failure_reason(summary_out)
    summary_out["lost_place"], summary_out["lost_at"] = (
        (None, None) if reached else _lost_place(scene, traj))
    summary_out["left_table"] = _left_table(scene, traj)
    summary_out["blocked_time"] = _blocked_time(traj, control_rate)
    particles = None
    if record_particles and p_t:
        particles = {"t": np.asarray(p_t), "particles": np.stack(p_x), "weights": np.stack(p_w)}
    return EpisodeResult(bool(reached), path_length, duration, traj, summary_out, particles)


def failure_reason(summary: dict[str, Any]) -> str | None:
    """Why a run failed, from its summary: None (reached), "belief lost" (final |x̂ - x|
    above 3 cm), "stuck" (belief fine, the tip barely moved over the last 5 s) or
    "wandering" (belief fine, moving, but not to the goal within the budget)."""
    if summary["reached"]:
        return None
    if summary["lost"]:
        return "belief lost"
    return "stuck" if summary["stuck"] else "wandering"


def _lost_place(scene: Scene, traj: pd.DataFrame, good: float = 0.02, bad: float = 0.03
                ) -> tuple[str | None, float | None]:
    """Where and when the belief was lost *for good*: the place of the tip, and the time, at
    the first step with error above ``bad`` after the last step with error below ``good``.
    (None, None) when the run ended with a good belief (final error <= ``bad``) or never had
    one; an early transient that the filter corrected is not the loss that failed the run.
    """
    err = traj["err"].to_numpy()
    if not len(err) or err[-1] <= bad:
        return None, None
    ok = np.flatnonzero(err < good)
    if not len(ok):
        return None, None
    after = np.flatnonzero(err[ok[-1]:] > bad)
    if not len(after):
        return None, None
    r = traj.iloc[ok[-1] + after[0]]
    return classify_place(scene, np.array([r["x"], r["y"], r["z"]])), float(r["t"])


def _left_table(scene: Scene, traj: pd.DataFrame) -> dict[str, Any] | None:
    """The first time the tip went off the table after having touched its top: when, where
    (x, y, z) and the feature it left from ("edge" / "corner" / "surface": the place of the
    last on-table step). None if it never touched the top or never left it."""
    pos = traj[["x", "y", "z"]].to_numpy()
    if not len(pos):
        return None
    places = [classify_place(scene, p) for p in pos]
    on = np.flatnonzero([q in ("surface", "edge", "corner") and c
                         for q, c in zip(places, traj["s_air"].to_numpy() < 0.5, strict=True)])
    if not len(on):
        return None
    off = [i for i in range(on[0], len(places)) if places[i] == "off-table"]
    if not off:
        return None
    i = off[0]
    last_on = int(on[on < i][-1])
    return {"t": float(traj["t"].iloc[i]), "x": float(pos[i, 0]), "y": float(pos[i, 1]),
            "z": float(pos[i, 2]), "from": places[last_on]}


def stalled(commanded_speed: Any, measured_speed: Any, frac: float = 0.2) -> Any:
    """Moving at under ``frac`` of a (non-zero) commanded speed. Scalars or arrays."""
    cs = np.asarray(commanded_speed)
    return (cs > 1e-3) & (np.asarray(measured_speed) < frac * cs)


def held_back(commanded_speed: Any, measured_speed: Any, contact_force: Any,
              frac: float = 0.2) -> Any:
    """Held back without contact: :func:`stalled` with no contact force, i.e. stopped by
    the arm's reach or the workspace wall, not by a solid. Scalars (the loop, step by
    step) or arrays (a trajectory, afterwards)."""
    return stalled(commanded_speed, measured_speed, frac) & (np.asarray(contact_force) < 1e-6)


def pressed_sideways(command: Any, measured_speed: float, contact_force: float,
                     frac: float = 0.2, max_vertical: float = 0.5) -> bool:
    """Stopped by a solid while pushing sideways: :func:`stalled` with a contact force,
    and the command within 60 degrees of horizontal (|v_z| < ``max_vertical`` |v|:
    pressing down onto the table is not this)."""
    v = np.asarray(command, dtype=float)
    sp = float(np.linalg.norm(v))
    return bool(stalled(sp, measured_speed, frac) and contact_force > 1e-6
                and abs(v[2]) < max_vertical * sp)


def against_wall(force: Any, min_force: float = 0.5, max_vertical: float = 0.5
                 ) -> np.ndarray | None:
    """The outward horizontal unit normal of a side face the probe is pressed against,
    or None: a contact force of at least ``min_force`` newtons within 60 degrees of
    horizontal (|f_z| < ``max_vertical`` |f|). On the top the force is the normal plus
    friction (coefficient 0.3): within 17 degrees of vertical."""
    if force is None:
        return None
    # Scalar arithmetic: this runs every control period.
    fx, fy, fz = (float(v) for v in force)
    h2 = fx * fx + fy * fy
    n2 = h2 + fz * fz
    if not n2 >= min_force * min_force or fz * fz >= max_vertical * max_vertical * n2:
        return None
    h = math.sqrt(h2)
    return np.array([fx / h, fy / h, 0.0])


def _blocked_time(traj: pd.DataFrame, rate: float, frac: float = 0.2) -> float:
    """Seconds during which the tip was :func:`held_back`."""
    if len(traj) < 2:
        return 0.0
    pos = traj[["x", "y", "z"]].to_numpy()
    moved = np.r_[0.0, np.linalg.norm(np.diff(pos, axis=0), axis=1)] * rate
    blocked = held_back(traj["speed"].to_numpy(), moved, traj["contact_force"].to_numpy(),
                        frac)
    blocked[0] = False
    return float(blocked.sum()) / rate


def _first_time(traj: pd.DataFrame, mask: np.ndarray) -> float | None:
    idx = np.flatnonzero(mask)
    return float(traj["t"].iloc[idx[0]]) if len(idx) else None


def _stuck(traj: pd.DataFrame, rate: float, window: float = 5.0, tol: float = 0.02) -> bool:
    """Net motion of the tip over the last ``window`` seconds below ``tol`` metres."""
    n = int(window * rate)
    if len(traj) < n:
        return False
    p = traj[["x", "y", "z"]].to_numpy()
    return bool(np.linalg.norm(p[-1] - p[-n]) < tol)


def _recovered(traj: pd.DataFrame, t_tel: float, tol: float = 0.02) -> bool:
    """After the teleport the belief error fell back below ``tol`` metres."""
    after = traj[traj["t"] > t_tel + 0.05]
    return bool((after["err"] < tol).any())
