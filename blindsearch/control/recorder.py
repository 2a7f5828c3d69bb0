"""The trajectory of one closed-loop episode: one row per control period, by column name."""

from __future__ import annotations

import numpy as np
import pandas as pd

from blindsearch.belief import BeliefSummary, BeliefTracker
from blindsearch.control.controllers import Controller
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

    def __init__(self, n_max: int, particles: int = 0) -> None:
        self.n = 0
        self.n_particles = int(particles)
        self._f = {c: np.full(n_max, np.nan) for c in _FLOAT}
        self._b = {c: np.zeros(n_max, dtype=bool) for c in _BOOL}
        self._mode: list[str] = []
        self._weights: list[np.ndarray] = []
        self._p_t: list[float] = []
        self._p_x: list[np.ndarray] = []
        self._p_w: list[np.ndarray] = []

    def row(self, period: Period, summary: BeliefSummary, controller: Controller) -> None:
        """Record one period (its end time, the true tip, the belief it acted on, the
        command, the touch, and what acted)."""
        k, f, info = self.n, self._f, period.info
        f["t"][k] = period.t1
        tip = np.asarray(info.tip, dtype=float)
        xh = np.asarray(summary.x_hat, dtype=float)
        f["x"][k], f["y"][k], f["z"][k] = tip
        f["bx"][k], f["by"][k], f["bz"][k] = xh
        f["err"][k] = float(np.linalg.norm(xh - tip))
        f["U"][k] = float(summary.U)
        f["H_lower"][k] = float(summary.H_lower)
        f["sigma_max"][k] = float(summary.sigma_max)
        f["u_scaled"][k] = controller.u_scaled(summary)
        f["n_modes"][k] = float(summary.n_modes)
        f["ess"][k] = float(summary.ess)
        f["s_corner"][k], f["s_edge"][k], f["s_surface"][k], f["s_air"][k] = \
            np.asarray(info.sensation, dtype=float)
        f["vx"][k], f["vy"][k], f["vz"][k] = period.command
        f["speed"][k] = period.speed
        f["contact_force"][k] = float(info.contact_force)
        f["n_switches"][k] = float(controller.n_switches)
        q = np.asarray(info.q, dtype=float)
        for i in range(7):
            f[f"q{i}"][k] = q[i]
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
        return float(self._f[column][self.n - 1])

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
        cols: dict[str, object] = {c: self._f[c][:n] for c in _FLOAT}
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
