"""``blindsearch info``: what a dataset holds.

:func:`summarize` returns a plain dict (printed as JSON by ``info --json``),
:func:`format_summary` the human-readable text. Frames are read column by column (only
``valid``, ``interpolated`` and ``strategy``), so a large dataset is summarised quickly.

A *gap* is a run of consecutive invalid frames inside an episode (or at either end of it).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from blindsearch.ingest.dataset import Dataset, read_dataset


def _runs(mask: np.ndarray) -> np.ndarray:
    """Lengths of the runs of True in ``mask``."""
    if not mask.any():
        return np.zeros(0, dtype=np.int64)
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return np.flatnonzero(d == -1) - np.flatnonzero(d == 1)


def summarize(dataset: Dataset | str | Path) -> dict[str, Any]:
    """Counts and rates of a dataset (see ``blindsearch info --help`` for the fields)."""
    ds = dataset if isinstance(dataset, Dataset) else read_dataset(dataset)
    ep = ds.episodes
    fps = ds.fps
    columns = ds.info.get("columns", {})
    want = [c for c in ("valid", "interpolated", "strategy") if c in columns]
    n_invalid = n_interp = 0
    gap_runs: list[int] = []
    strategies: Counter[str] = Counter()
    episodes_with_gaps = 0
    for i in range(len(ds)):
        t = ds.episode_table(i, want)
        if "valid" in want:
            invalid = ~t.column("valid").to_numpy(zero_copy_only=False).astype(bool)
            n_invalid += int(invalid.sum())
            runs = _runs(invalid)
            gap_runs.extend(runs.tolist())
            episodes_with_gaps += bool(len(runs))
        if "interpolated" in want:
            n_interp += int(t.column("interpolated").to_numpy(zero_copy_only=False).sum())
        if "strategy" in want:
            strategies.update(str(s) for s in t.column("strategy").to_pylist())
    n_frames = int(ep["length"].sum())
    durations = ep["duration"].to_numpy(dtype=float) if "duration" in ep else np.zeros(len(ep))

    def counts(col: str) -> dict[str, int]:
        if col not in ep:
            return {}
        return {str(k) or "-": int(v) for k, v in ep[col].astype(str).value_counts().items()}

    out: dict[str, Any] = {
        "path": str(ds.path),
        "scene": ds.info.get("scene", {}).get("name", ""),
        "fps": fps,
        "episodes": len(ds),
        "frames": n_frames,
        "duration_s": {"total": float(durations.sum()), "mean": float(durations.mean()),
                       "min": float(durations.min()), "max": float(durations.max())},
        "invalid_frames": n_invalid,
        "invalid_fraction": n_invalid / n_frames if n_frames else 0.0,
        "interpolated_frames": n_interp,
        "gaps": {"count": len(gap_runs), "episodes_with_gaps": episodes_with_gaps,
                 "longest_s": (max(gap_runs) / fps) if gap_runs else 0.0,
                 "mean_s": (float(np.mean(gap_runs)) / fps) if gap_runs else 0.0},
        "subjects": counts("subject"),
        "start_regions": counts("start_region"),
        "extra_columns": ds.extra_columns,
    }
    if "reached" in ep:
        reached = ep["reached"].astype(bool).to_numpy()
        out["reached"] = {"count": int(reached.sum()), "rate": float(reached.mean())}
    if strategies:
        out["strategies"] = dict(sorted(strategies.items(), key=lambda kv: -kv[1]))
    return out


def format_summary(s: dict[str, Any]) -> str:
    """The summary as a few aligned lines of text."""
    d = s["duration_s"]
    g = s["gaps"]
    lines = [
        f"dataset        {s['path']}",
        f"scene          {s['scene']}",
        f"episodes       {s['episodes']}",
        f"frames         {s['frames']} at {s['fps']:g} Hz",
        f"duration       {d['total']:.1f} s total, {d['mean']:.2f} s mean "
        f"({d['min']:.2f} to {d['max']:.2f})",
        f"invalid        {s['invalid_frames']} frames ({100 * s['invalid_fraction']:.2f} %), "
        f"{s['interpolated_frames']} interpolated",
        f"gaps           {g['count']} in {g['episodes_with_gaps']} episodes, longest "
        f"{g['longest_s']:.3f} s, mean {g['mean_s']:.3f} s",
    ]

    def table(title: str, counts: dict[str, int]) -> None:
        if counts:
            items = ", ".join(f"{k}: {v}" for k, v in counts.items())
            lines.append(f"{title:<15}{items}")

    table("subjects", s["subjects"])
    table("start regions", s["start_regions"])
    if "reached" in s:
        r = s["reached"]
        lines.append(f"reached        {r['count']} of {s['episodes']} ({100 * r['rate']:.1f} %)")
    if "strategies" in s:
        total = sum(s["strategies"].values())
        items = ", ".join(f"{k}: {v} ({100 * v / total:.1f} %)" for k, v in
                          s["strategies"].items())
        lines.append(f"strategy       {items} (frames)")
    if s["extra_columns"]:
        lines.append(f"extra columns  {', '.join(s['extra_columns'])}")
    return "\n".join(lines)
