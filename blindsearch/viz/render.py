"""Headless static renders (matplotlib, Agg) of the same data the Rerun views log.

For README screenshots and for machines without a viewer: each function takes the view's
data object (:class:`~blindsearch.viz.dataset_view.EpisodeData`,
:class:`~blindsearch.viz.model_view.ModelData`,
:class:`~blindsearch.viz.rollout_view.RolloutData`) and writes one small PNG (atomically):
a 3-D panel at one moment (default: the last frame, or for the rollout the teleport) and
the view's main time series with that moment marked.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from blindsearch.outputs import atomic_path
from blindsearch.scene import FEATURES, Scene
from blindsearch.viz.scene import FEATURE_COLORS

DPI = 80
FIGSIZE = (9.0, 4.2)


def _rgb(c: tuple[int, ...], a: float | None = None) -> tuple[float, ...]:
    out = tuple(v / 255.0 for v in c[:3])
    return out + ((a,) if a is not None else ())


def _figure() -> tuple[Any, Any, Any]:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=FIGSIZE, dpi=DPI)
    ax3 = fig.add_axes((0.0, 0.0, 0.58, 1.0), projection="3d")
    ax2 = fig.add_axes((0.64, 0.14, 0.28, 0.76))
    return fig, ax3, ax2


def _save(fig: Any, out: str | Path) -> Path:
    import matplotlib.pyplot as plt

    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=DPI, format="png")
    plt.close(fig)
    return Path(out)


def _box_edges(ax: Any, lo: np.ndarray, hi: np.ndarray, **kw: Any) -> None:
    from blindsearch.scene import Box

    for a, b in Box.from_bounds(lo, hi).edges():
        ax.plot(*zip(a, b, strict=True), **kw)


def _scene(ax: Any, scene: Scene) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    t = scene.table
    lo, hi = t.lo, t.hi
    top = [[lo[0], lo[1], hi[2]], [hi[0], lo[1], hi[2]], [hi[0], hi[1], hi[2]],
           [lo[0], hi[1], hi[2]]]
    ax.add_collection3d(Poly3DCollection([top], facecolor=(0.75, 0.69, 0.59, 0.35),
                                         edgecolor="none"))
    _box_edges(ax, lo, hi, color=_rgb(FEATURE_COLORS["edge"]), lw=1.2)
    c = t.corners()
    ax.scatter(c[:, 0], c[:, 1], c[:, 2], color=_rgb(FEATURE_COLORS["corner"]), s=12)
    _box_edges(ax, scene.goal.lo, scene.goal.hi, color=(0.16, 0.67, 0.27), lw=2.0)
    ax.set_xlim(lo[0] - 0.1, hi[0] + 0.1)
    ax.set_ylim(lo[1] - 0.1, hi[1] + 0.1)
    ax.set_zlim(lo[2] - 0.05, hi[2] + 0.2)
    ax.set_box_aspect((hi[0] - lo[0] + 0.2, hi[1] - lo[1] + 0.2, 0.3))
    ax.view_init(elev=32, azim=-60)
    ax.set_xlabel("x (m)", fontsize=7)
    ax.set_ylabel("y (m)", fontsize=7)
    ax.tick_params(labelsize=6)


def _ellipsoid(ax: Any, center: np.ndarray, cov: np.ndarray, color: Any, alpha: float,
               n_std: float = 1.0) -> None:
    vals, vecs = np.linalg.eigh(cov)
    u, v = np.mgrid[0:2 * np.pi:14j, 0:np.pi:8j]
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    pts = (sphere * (n_std * np.sqrt(np.clip(vals, 0, None)))) @ vecs.T + center
    ax.plot_surface(pts[..., 0], pts[..., 1], pts[..., 2], color=color, alpha=alpha,
                    linewidth=0, shade=False)


def render_dataset(data: Any, out: str | Path, frame: int | None = None) -> Path:
    """PNG of the dataset view of ``data`` (EpisodeData) at ``frame`` (default: the last)."""
    from blindsearch.viz.scene import BELIEF_RGB, weight_colors

    fig, ax, ax2 = _figure()
    _scene(ax, data.scene)
    for p in data.overview[:50]:
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=(0.5, 0.5, 0.5, 0.25), lw=0.5)
    v = data.valid
    P = data.positions
    ax.plot(P[v, 0], P[v, 1], P[v, 2], color="k", lw=1.0)
    k = int(np.flatnonzero(v)[-1]) if frame is None else int(frame)
    ax.scatter(*P[k], color="white", edgecolor="k", s=40, depthshade=False)
    b = data.belief
    if b is not None:
        ok = np.all(np.isfinite(b.x_hat), axis=1)
        ax.scatter(b.x_hat[ok, 0], b.x_hat[ok, 1], b.x_hat[ok, 2], color=_rgb(BELIEF_RGB, 0.35),
                   s=2, depthshade=False)
        j = int(np.searchsorted(b.frames, data.frames[k]))
        j = min(j, len(b.frames) - 1)
        ax.scatter(*b.x_hat[j], color=_rgb(BELIEF_RGB), s=40, depthshade=False)
        if b.particles is not None and len(b.particles):
            i = int(np.clip(np.searchsorted(b.particles.frames, b.frames[j], "right") - 1, 0,
                            len(b.particles) - 1))
            pos, w = b.particles.step(i)
            ax.scatter(pos[:, 0], pos[:, 1], pos[:, 2], c=weight_colors(w)[:, :3] / 255.0,
                       s=2, depthshade=False)
        if b.mixtures is not None and len(b.mixtures):
            i = int(np.clip(np.searchsorted(b.mixtures.frames, b.frames[j], "right") - 1, 0,
                            len(b.mixtures) - 1))
            ws, ms, cs = b.mixtures.step(i)
            for wk, mk, ck in zip(ws, ms, cs, strict=True):
                _ellipsoid(ax, mk, ck, _rgb(BELIEF_RGB), 0.1 + 0.4 * wk / ws.max())
        ax2.plot(b.t, b.U, color=_rgb(BELIEF_RGB), label="U (nats)")
        if "H_lower" in b.columns:
            ax2.plot(b.t, b.columns["H_lower"], color=(0.55, 0.67, 0.94), label="H_lower")
        ax2.set_ylabel("entropy (nats)", fontsize=7)
        if "ess" in b.columns:
            ax3 = ax2.twinx()
            ax3.plot(b.t, b.columns["ess"], color=(0.24, 0.7, 0.35, 0.5), lw=0.6, label="ESS")
            ax3.set_ylabel("ESS", fontsize=7)
            ax3.tick_params(labelsize=6)
        ax2.set_title("belief", fontsize=8)
    else:
        for j, f in enumerate(FEATURES):
            ax2.plot(data.t[v], data.sensation[v, j], color=_rgb(FEATURE_COLORS[f]), label=f)
        ax2.set_title("sensation", fontsize=8)
    ax2.axvline(data.t[k], color="k", lw=0.6, ls="--")
    ax2.set_xlabel("time (s)", fontsize=7)
    ax2.tick_params(labelsize=6)
    ax2.legend(fontsize=6, loc="upper right")
    ax.set_title(f"episode {data.episode}", fontsize=8)
    return _save(fig, out)


def render_model(data: Any, scene: Scene, out: str | Path, level: int | None = None,
                 min_weight: float = 0.05) -> Path:
    """PNG of the model view: position slice (Figure 4) and the modes at one U level (Figure 8)."""
    from blindsearch.viz.model_view import ARROW_LENGTH, direction_colors
    from blindsearch.viz.scene import weight_colors

    fig, ax, ax2 = _figure()
    _scene(ax, scene)
    cols = direction_colors(data.directions) / 255.0
    top = data.weights.max()
    for k in np.argsort(data.weights):
        _ellipsoid(ax, data.means[k], data.covariances[k], cols[k],
                   0.05 + 0.45 * data.weights[k] / top)
    i = len(data.u_levels) // 2 if level is None else int(level)
    W, D = data.mode_weights[i], data.mode_directions[i]
    qi, ki = np.nonzero(W >= min_weight)
    lo = data.queries[qi]
    vec = ARROW_LENGTH * D[qi, ki]
    c = weight_colors(np.append(W[qi, ki], 1.0))[:-1, :3] / 255.0
    ax.quiver(lo[:, 0], lo[:, 1], lo[:, 2], vec[:, 0], vec[:, 1], vec[:, 2], colors=c,
              lw=0.8, arrow_length_ratio=0.3)
    ax.set_title(f"{len(data.weights)} components; modes at U = {data.u_levels[i]:.2f}",
                 fontsize=8)
    order = np.argsort(data.weights)[::-1]
    ax2.bar(np.arange(len(order)), data.weights[order], color=cols[order])
    ax2.set_title("component weights (sorted)", fontsize=8)
    ax2.set_xlabel("component", fontsize=7)
    ax2.tick_params(labelsize=6)
    return _save(fig, out)


def render_rollout(data: Any, out: str | Path, frame: int | None = None) -> Path:
    """PNG of the rollout view at ``frame`` (default: the teleport, else the last step)."""
    from blindsearch.viz.scene import BELIEF_RGB, weight_colors

    fig, ax, ax2 = _figure()
    _scene(ax, data.scene)
    n = len(data.t)
    if frame is None:
        frame = int(data.teleport_frames[0]) + 1 if len(data.teleport_frames) else n - 1
    k = int(np.clip(frame, 0, n - 1))
    T, B = data.tip, data.x_hat
    ax.plot(T[:, 0], T[:, 1], T[:, 2], color="k", lw=0.9)
    okb = np.all(np.isfinite(B), axis=1)
    # x̂ as points: it jumps between belief modes (a line would draw untravelled paths).
    ax.scatter(B[okb, 0], B[okb, 1], B[okb, 2], color=_rgb(BELIEF_RGB, 0.25), s=1,
               depthshade=False)
    ax.scatter(*T[k], color="white", edgecolor="k", s=40, depthshade=False)
    if okb[k]:
        ax.scatter(*B[k], color=_rgb(BELIEF_RGB), s=40, depthshade=False)
    if data.q is not None:
        from blindsearch.viz.arm import ArmKinematics

        pos, _, tip = ArmKinematics(data.scene, data.probe_length).poses(data.q[k])
        chain = np.vstack([pos[0], tip])  # body origins base..probe, then the fingertip
        ax.plot(chain[:, 0], chain[:, 1], chain[:, 2], color=(0.45, 0.45, 0.5), lw=3.0,
                marker="o", ms=2.5)
        # Equal scales on all axes, so the arm is not squashed.
        lo = np.minimum(chain.min(axis=0), [ax.get_xlim()[0], ax.get_ylim()[0], ax.get_zlim()[0]])
        hi = np.maximum(chain.max(axis=0), [ax.get_xlim()[1], ax.get_ylim()[1], ax.get_zlim()[1]])
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(hi - lo))
    p = data.particles
    if p is not None and len(p):
        i = int(np.clip(np.searchsorted(p.frames, k, "right") - 1, 0, len(p) - 1))
        pos, w = p.step(i)
        ax.scatter(pos[:, 0], pos[:, 1], pos[:, 2], c=weight_colors(w)[:, :3] / 255.0, s=2,
                   depthshade=False)
    m = data.modes
    if m is not None and m.lengths[k]:
        o = np.concatenate([[0], np.cumsum(m.lengths)])
        s = slice(o[k], o[k + 1])
        c = weight_colors(np.append(m.weights[s], 1.0))[:-1, :3] / 255.0
        ax.quiver(m.origins[s, 0], m.origins[s, 1], m.origins[s, 2], m.vectors[s, 0],
                  m.vectors[s, 1], m.vectors[s, 2], colors=c, lw=1.2, arrow_length_ratio=0.3)
    for j in data.teleport_frames:
        a, b = T[int(j)], T[min(int(j) + 1, n - 1)]
        ax.plot(*zip(a, b, strict=True), color=(1.0, 0.24, 0.78), lw=1.5, ls="--")
    if "U" in data.columns:
        ax2.plot(data.t, data.columns["U"], color=_rgb(BELIEF_RGB), label="U (nats)")
        for j in data.teleport_frames:
            ax2.plot(data.t[j], data.columns["U"][j], "x", color=(1.0, 0.24, 0.78), ms=8,
                     label="teleport")
    if "err" in data.columns:
        ax3 = ax2.twinx()
        ax3.plot(data.t, data.columns["err"], color=(0.98, 0.78, 0.24), lw=0.8)
        ax3.set_ylabel("|x̂ - x| (m)", fontsize=7)
        ax3.tick_params(labelsize=6)
    ax2.axvline(data.t[k], color="k", lw=0.6, ls="--")
    ax2.set_xlabel("time (s)", fontsize=7)
    ax2.set_ylabel("U (nats)", fontsize=7)
    ax2.tick_params(labelsize=6)
    ax2.legend(fontsize=6, loc="lower left")
    ax.set_title(f"{data.name}: {'reached' if data.reached else 'not reached'}", fontsize=8)
    return _save(fig, out)
