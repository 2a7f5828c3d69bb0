"""Summary of a synthetic dataset: success, path lengths, durations, strategies, a plot.

:func:`summarize_synth` works on the dataset as written (meta table + frames), so it also
describes a dataset generated earlier. :func:`plot_trajectories` draws the trajectories
over the table seen from above, in the style of the paper's Figure 6 (top left): the
table outline, the goal block, one coloured line per episode (risk-prone ones dashed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from blindsearch.synth.demonstrator import STRATEGIES


def _quantiles(v: np.ndarray) -> dict[str, float]:
    v = np.asarray(v, dtype=float)
    if v.size == 0:
        return {}
    q = np.quantile(v, [0.0, 0.25, 0.5, 0.75, 1.0])
    return {"min": float(q[0]), "q25": float(q[1]), "median": float(q[2]),
            "q75": float(q[3]), "max": float(q[4]), "mean": float(v.mean())}


def edge_time_fraction(frames: pd.DataFrame, scene: Any, within: float = 0.03) -> float:
    """Fraction of the on-table frames (true hand within contact of the top, over the
    table) whose true position lies within ``within`` metres of the table's rim; NaN
    when the episode has no on-table frame."""
    t = scene.table
    p = frames[["x", "y", "z"]].to_numpy()
    on = ((np.abs(p[:, 2] - t.hi[2]) <= scene.contact_distance)
          & (p[:, 0] >= t.lo[0]) & (p[:, 0] <= t.hi[0])
          & (p[:, 1] >= t.lo[1]) & (p[:, 1] <= t.hi[1]))
    if not on.any():
        return float("nan")
    q = p[on]
    d = np.minimum.reduce([q[:, 0] - t.lo[0], t.hi[0] - q[:, 0],
                           q[:, 1] - t.lo[1], t.hi[1] - q[:, 1]])
    return float(np.mean(d <= within))


def summarize_synth(dataset: Any) -> dict[str, Any]:
    """Success rate, path length / duration distributions, strategy counts, per region
    and per risk attitude, of a synthetic dataset (a path or an open Dataset)."""
    from blindsearch.ingest.dataset import Dataset, read_dataset

    ds = dataset if isinstance(dataset, Dataset) else read_dataset(dataset)
    meta = ds.episodes
    counts = {s: 0 for s in STRATEGIES}
    edge_frac = []
    for i in range(len(ds)):
        f = ds.episode(i)
        vc = f["strategy"].value_counts()
        for k, v in vc.items():
            counts[str(k)] = counts.get(str(k), 0) + int(v)
        edge_frac.append(edge_time_fraction(f, ds.scene))
    meta = meta.assign(edge_fraction=edge_frac)
    reached = meta["reached"].astype(bool)
    out: dict[str, Any] = {
        "episodes": int(len(meta)),
        "frames": int(meta["length"].sum()),
        "fps": ds.fps,
        "success_rate": float(reached.mean()),
        "success_by_region": {str(k): float(v) for k, v in
                              meta.groupby("start_region")["reached"].mean().items()},
        "success_by_risk": {str(k): float(v) for k, v in
                            meta.groupby("risk")["reached"].mean().items()},
        "episodes_by_region": {str(k): int(v) for k, v in
                               meta["start_region"].value_counts().sort_index().items()},
        "episodes_by_risk": {str(k): int(v) for k, v in
                             meta["risk"].value_counts().sort_index().items()},
        "path_length_m": _quantiles(meta.loc[reached, "path_length"]),
        "duration_s": _quantiles(meta.loc[reached, "duration"]),
        "edge_time_fraction_by_risk": {
            str(k): float(np.nanmedian(v)) for k, v in
            meta.groupby("risk")["edge_fraction"]},
        "strategy_frames": counts,
    }
    return out


def format_synth_summary(s: dict[str, Any]) -> str:
    """A few readable lines."""
    pl, du = s["path_length_m"], s["duration_s"]
    lines = [
        f"{s['episodes']} episodes, {s['frames']} frames at {s['fps']:g} Hz; "
        f"goal reached in {100 * s['success_rate']:.1f} %",
        "  by start region: " + ", ".join(f"{k} {100 * v:.0f} % ({s['episodes_by_region'][k]})"
                                          for k, v in s["success_by_region"].items()),
        "  by risk: " + ", ".join(f"{k} {100 * v:.0f} % ({s['episodes_by_risk'][k]})"
                                  for k, v in s["success_by_risk"].items()),
    ]
    if pl:
        lines.append(f"  path length (reached): median {pl['median']:.2f} m "
                     f"[{pl['q25']:.2f}, {pl['q75']:.2f}], max {pl['max']:.2f}")
        lines.append(f"  duration (reached): median {du['median']:.1f} s "
                     f"[{du['q25']:.1f}, {du['q75']:.1f}], max {du['max']:.1f}")
    lines.append("  table time within 3 cm of the rim (median): " + ", ".join(
        f"{k} {100 * v:.0f} %" for k, v in s["edge_time_fraction_by_risk"].items()))
    total = max(1, sum(s["strategy_frames"].values()))
    lines.append("  strategies (frames): " + ", ".join(
        f"{k} {100 * v / total:.1f} %" for k, v in s["strategy_frames"].items()))
    return "\n".join(lines)


def plot_trajectories(dataset: Any, out_png: str | Path, max_episodes: int | None = 60
                      ) -> Path:
    """Trajectories over the table, from above (matplotlib Agg), written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from blindsearch.ingest.dataset import Dataset, read_dataset
    from blindsearch.outputs import atomic_path

    ds = dataset if isinstance(dataset, Dataset) else read_dataset(dataset)
    sc = ds.scene
    n = len(ds) if max_episodes is None else min(len(ds), max_episodes)
    idx = np.unique(np.linspace(0, len(ds) - 1, n).round().astype(int)) if n else []
    ws = sc.workspace
    # Equal aspect over the workspace seen from above: size the figure to it.
    fig, ax = plt.subplots(figsize=(6.4, 6.4 * ws.size[0] / ws.size[1] + 0.9))
    t, g = sc.table, sc.goal
    # The paper's view: the demonstrator stands at -x, so x points up the page.
    ax.add_patch(Rectangle((t.lo[1], t.lo[0]), t.size[1], t.size[0], fill=False, lw=1.5,
                           color="0.3"))
    ax.add_patch(Rectangle((g.lo[1], g.lo[0]), g.size[1], g.size[0], color="tab:green"))
    cmap = plt.get_cmap("tab20")
    for k, i in enumerate(idx):
        f = ds.episode(int(i))
        risk = str(ds.episodes.iloc[int(i)].get("risk", "averse"))
        ax.plot(f["y"], f["x"], lw=0.8, color=cmap(k % 20),
                ls="--" if risk == "prone" else "-", alpha=0.85)
        ax.plot(f["y"].iloc[0], f["x"].iloc[0], "o", ms=2.5, color=cmap(k % 20))
    ax.set_xlim(ws.hi[1], ws.lo[1])  # y to the left, as seen from the demonstrator
    ax.set_ylim(ws.lo[0], ws.hi[0])
    ax.set_aspect("equal")
    ax.set_xlabel("y (m)")
    ax.set_ylabel("x (m)")
    ax.set_title(f"{len(idx)} of {len(ds)} synthetic demonstrations "
                 "(dashed: risk-prone)", fontsize=9)
    fig.tight_layout()
    out_png = Path(out_png)
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return out_png
