"""Episode metrics of a closed-loop run: what happened, computed from its trajectory.

:func:`episode_summary` is the run summary that :func:`blindsearch.control.run_episode`
returns and ``blindsearch rollout`` writes as ``summary.json``; the helpers classify
places, failures, losses of the belief and departures from the table.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from blindsearch.control.reflexes import held_back
from blindsearch.scene import FEATURES, Scene, StartRegion


def classify_place(scene: Scene, p: np.ndarray, margin: float = 0.005) -> str:
    """Where a fingertip position is: "off-table" (beside or below the top), or the
    dominant touch feature there ("corner", "edge", "surface", "air") above the top."""
    p = np.asarray(p, dtype=float)
    t = scene.table
    beyond = np.any(p[:2] < t.lo[:2] - margin) or np.any(p[:2] > t.hi[:2] + margin)
    if beyond or p[2] < scene.table_top - scene.contact_distance:
        return "off-table"
    return FEATURES[int(np.argmax(scene.sensation(p[None])[0]))]


def episode_summary(scene: Scene, traj: pd.DataFrame, *, controller: str,
                    reflexes: dict[str, dict[str, float]], start: np.ndarray,
                    region: StartRegion | None, teleport_target: Any,
                    teleported_at: float | None, error_before_teleport: float,
                    belief_steps: int, control_rate: float, wall_time: float,
                    timing: dict[str, float]) -> dict[str, Any]:
    """The run summary: reached, time, path length, errors, where it ended and why it
    failed, teleport bookkeeping, per-reflex statistics, timings."""
    k = len(traj)
    reached = bool(k and traj["goal_touched"].iloc[-1])
    pos = traj[["x", "y", "z"]].to_numpy()
    seg = np.linalg.norm(np.diff(np.vstack([start[None], pos]), axis=0), axis=1)
    if teleported_at is not None:
        # the teleport jump is not travelled
        jump = int(np.flatnonzero(traj["teleported"].to_numpy())[0]) + 1
        if jump < len(seg):
            seg[jump] = 0.0
    duration = float(traj["t"].iloc[-1]) if k else 0.0
    end = pos[-1] if k else start
    err = traj["err"].to_numpy()
    final_err = float(err[-1]) if k else float("nan")
    out: dict[str, Any] = {
        "controller": controller,
        "reached": reached,
        "time": duration,
        "path_length": float(seg.sum()),
        "final_error": final_err,
        "n_switches": int(traj["n_switches"].iloc[-1]) if k else 0,
        "reflexes": reflexes,
        "start": start.tolist(),
        "start_region": region.name if region is not None else None,
        "end": np.asarray(end).tolist(),
        "end_place": "goal" if reached else classify_place(scene, end),
        "steps": int(k),
        "belief_steps": int(belief_steps),
        "reinits": int(traj["reinit"].sum()),
        "min_sigma_max": float(np.nanmin(traj["sigma_max"])) if k else float("nan"),
        "localised_at": _first_time(traj, traj["sigma_max"].to_numpy() < 0.01),
        "median_error": float(np.nanmedian(err)) if k else float("nan"),
        "lost": bool(final_err > 0.03),
        "stuck": _stuck(traj, control_rate),
        "time_off_table": float(np.mean([classify_place(scene, p) == "off-table"
                                         for p in pos[::10]])) * duration if k else 0.0,
        "teleported_at": teleported_at,
        "teleport_target": None if teleport_target is None else list(teleport_target),
        "error_before_teleport": error_before_teleport if teleported_at is not None else None,
        "recovered": _recovered(traj, teleported_at) if teleported_at is not None else None,
        "wall_time": wall_time,
        "timing": timing,
    }
    out["failure"] = failure_reason(out)
    out["lost_place"], out["lost_at"] = (None, None) if reached else _lost_place(scene, traj)
    out["left_table"] = _left_table(scene, traj)
    out["blocked_time"] = _blocked_time(traj, control_rate)
    return out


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
