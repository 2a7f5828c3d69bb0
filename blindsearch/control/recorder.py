"""The trajectory of one closed-loop episode: one row per control period, by column name."""

from __future__ import annotations

import numpy as np
import pandas as pd

from blindsearch.belief import BeliefSummary, BeliefTracker
from blindsearch.control.controllers import SearchController
from blindsearch.control.stepper import Period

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
    "mode": "what acted: the controller (gmr / greedy / infogain ...) or a reflex",
    "n_switches": "mode switches so far",
    "teleported": "the true tip was teleported at this step",
    **{f"q{i}": f"joint {i} angle (rad; NaN for the point probe)" for i in range(7)},
    "mode_weights": "the policy's component weights (list; empty without a model)",
}
"""Columns of :attr:`blindsearch.control.EpisodeResult.trajectory` and what they hold."""

_BOOL = ("resampled", "reinit", "goal_touched", "teleported")
_INT = ("n_modes", "n_switches")
_FLOAT = tuple(c for c in TRAJECTORY_COLUMNS if c not in _BOOL + ("mode", "mode_weights"))
_NO_WEIGHTS = np.zeros(0, np.float32)


def _span(first: str, last: str) -> slice:
    """The float columns ``first`` .. ``last`` (adjacent in :data:`TRAJECTORY_COLUMNS`)."""
    i, j = _FLOAT.index(first), _FLOAT.index(last) + 1
    assert _FLOAT[i:j] == tuple(TRAJECTORY_COLUMNS)[
        list(TRAJECTORY_COLUMNS).index(first):list(TRAJECTORY_COLUMNS).index(last) + 1]
    return slice(i, j)


class Recorder:
    """Preallocated columns for at most ``n_max`` periods, and decimated particles.

    Parameters
    ----------
    n_max : int
        Most rows the episode can have.
    particles : int
        Keep that many particles (evenly spaced indices) at the belief updates the loop
        passes to :meth:`particles` (0 = none).
    """

    # Where each float column (and each vector of adjacent ones) sits in a row.
    _COL = {c: i for i, c in enumerate(_FLOAT)}
    _TIP, _XHAT = _span("x", "z"), _span("bx", "bz")
    _TOUCH, _CMD, _Q = _span("s_corner", "s_air"), _span("vx", "vz"), _span("q0", "q6")

    def __init__(self, n_max: int, particles: int = 0) -> None:
        self.n = 0
        self.n_particles = int(particles)
        self._rows = np.full((n_max, len(_FLOAT)), np.nan)
        self._b = {c: np.zeros(n_max, dtype=bool) for c in _BOOL}
        self._mode: list[str] = []
        self._weights: list[np.ndarray] = []
        self._p_t: list[float] = []
        self._p_x: list[np.ndarray] = []
        self._p_w: list[np.ndarray] = []

    def row(self, period: Period, summary: BeliefSummary, controller: SearchController) -> None:
        """Record one period (its end time, the true tip, the belief it acted on, the
        command, the touch, and what acted)."""
        k, c, info = self.n, self._COL, period.info
        r = self._rows[k]
        tip = np.asarray(info.tip, dtype=float)
        xh = np.asarray(summary.x_hat, dtype=float)
        r[c["t"]] = period.t1
        r[self._TIP] = tip
        r[self._XHAT] = xh
        r[c["err"]] = float(np.linalg.norm(xh - tip))
        r[c["U"]] = float(summary.U)
        r[c["H_lower"]] = float(summary.H_lower)
        r[c["sigma_max"]] = float(summary.sigma_max)
        r[c["u_scaled"]] = controller.u_scaled(summary)
        r[c["n_modes"]] = float(summary.n_modes)
        r[c["ess"]] = float(summary.ess)
        r[self._TOUCH] = np.asarray(info.sensation, dtype=float)
        r[self._CMD] = period.command
        r[c["speed"]] = period.speed
        r[c["contact_force"]] = float(info.contact_force)
        r[c["n_switches"]] = float(controller.n_switches)
        r[self._Q] = np.asarray(info.q, dtype=float)
        self._b["resampled"][k] = bool(summary.resampled)
        self._b["reinit"][k] = bool(summary.reinit)
        self._b["goal_touched"][k] = bool(info.goal_touched)
        self._mode.append(controller.mode)
        lw = controller.last_weights
        self._weights.append(_NO_WEIGHTS if lw is None else np.asarray(lw, dtype=np.float32))
        self.n += 1

    def mark_teleport(self) -> None:
        """The last recorded period ended with a teleport."""
        self._b["teleported"][self.n - 1] = True

    def last(self, column: str) -> float:
        """The last recorded value of a float column."""
        return float(self._rows[self.n - 1, self._COL[column]])

    def particles(self, t: float, tracker: BeliefTracker) -> None:
        """Keep ``n_particles`` of the tracker's particles and weights at time ``t``."""
        parts = np.asarray(tracker.particles)
        idx = np.linspace(0, len(parts) - 1, min(self.n_particles, len(parts))).astype(int)
        self._p_t.append(t)
        self._p_x.append(parts[idx].astype(np.float32))
        self._p_w.append(np.asarray(tracker.weights)[idx].astype(np.float32))

    def trajectory(self) -> pd.DataFrame:
        """The rows so far, columns in :data:`TRAJECTORY_COLUMNS` order."""
        n = self.n
        cols: dict[str, object] = {c: self._rows[:n, i] for c, i in self._COL.items()}
        cols.update({c: self._b[c][:n] for c in _BOOL})
        for c in _INT:
            cols[c] = cols[c].astype("int64")
        cols["mode"] = pd.Series(self._mode, dtype="string")
        cols["mode_weights"] = self._weights
        return pd.DataFrame({c: cols[c] for c in TRAJECTORY_COLUMNS})

    def particle_record(self) -> dict[str, np.ndarray] | None:
        """``t`` (M,), ``particles`` (M, n, 3), ``weights`` (M, n); None if none kept."""
        if not self._p_t:
            return None
        return {"t": np.asarray(self._p_t), "particles": np.stack(self._p_x),
                "weights": np.stack(self._p_w)}
