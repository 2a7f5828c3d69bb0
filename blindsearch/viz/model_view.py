"""The model view: the policy GMM's position slice and its conditional modes on a grid.

Two of the paper's figures in one recording:

* **Figure 4**, the position slice of the 7-D mixture: each component's marginal over
  (bx, by, bz) as its 1-sigma ellipsoid (``world/model/components``, static), opacity
  proportional to its weight (the heaviest opaque), coloured by the component's mean
  direction (RGB = 0.5 + 0.5 * unit direction, so +x is pinkish-red, -z dark teal...), with
  an arrow along that direction from its centre (``world/model/directions``).
* **Figure 8**, the conditional modes: for a grid of believed positions (over the table top
  just above the surface, and one layer in the air) and each of a few U levels, the
  mixture conditioned on (x̂, U) gives K direction modes ``m_k(x̂, U)`` with weights
  ``w_k(x̂, U)``; the modes above a weight threshold are drawn as arrows from x̂, coloured
  by weight (viridis on the absolute weight, 0 to 1), on the ``u_level`` timeline
  (``world/model/modes``, ``world/model/queries``; scrub it to see the policy change from
  lost to localised). ``plots/modes/*`` has the mean number of modes per query and the
  mean top weight per level; ``plots/model/weights`` the component weights (bar chart).

U levels are on the model's rescaled [0, 1] scale (the raw value of the model's
``u_feature`` is in the text log of each level).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from blindsearch.scene import Scene
from blindsearch.viz.scene import log_scene
from blindsearch.viz.shapes import covariance_ellipsoids

POSITION_DIMS = (3, 4, 5)
DIRECTION_DIMS = (0, 1, 2)
INPUT_DIMS = (3, 4, 5, 6)
U_LEVELS = (0.0, 0.25, 0.5, 0.75, 1.0)
ARROW_LENGTH = 0.03


@dataclass(frozen=True)
class ModelData:
    """What the model view shows: plain arrays shared by the Rerun log and the PNG render.

    ``weights`` (K,), ``means`` (K, 3) and ``covariances`` (K, 3, 3): the position slice;
    ``directions`` (K, 3): each component's unit mean direction; ``queries`` (Q, 3): the grid
    of believed positions; ``u_levels`` (L,); ``mode_weights`` (L, Q, K) and
    ``mode_directions`` (L, Q, K, 3): the conditional modes (unit vectors).
    """

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    directions: np.ndarray
    queries: np.ndarray
    u_levels: np.ndarray
    mode_weights: np.ndarray
    mode_directions: np.ndarray
    u_feature: str
    u_bounds: tuple[float, float]
    name: str


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 1e-12)


def belief_grid(scene: Scene, nx: int = 7, ny: int = 9, air_height: float = 0.08
                ) -> np.ndarray:
    """Believed positions: an ``nx`` by ``ny`` grid over the table top 5 mm above the surface,
    and the same grid ``air_height`` higher (the two regimes of the demonstrations), less
    the points inside the goal block; at most (2 nx ny, 3)."""
    t = scene.table
    inset = 0.02  # keep the grid's outer points on the table, not exactly on the rim
    xs = np.linspace(t.lo[0] + inset, t.hi[0] - inset, nx)
    ys = np.linspace(t.lo[1] + inset, t.hi[1] - inset, ny)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    layers = [np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, scene.table_top + dz)])
              for dz in (0.005, 0.005 + air_height)]
    pts = np.concatenate(layers)
    # A grid point inside the goal block is no belief anyone can hold.
    return pts[scene.feasible(pts)]


def conditional_modes(gmm: Any, queries: np.ndarray, u_levels: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Conditional weights (L, Q, K) and unit mode directions (L, Q, K, 3) of ``gmm``.

    ``gmm`` is the 7-D policy mixture (:class:`blindsearch.models.GaussianMixture`); every
    query is conditioned on ``(x̂, U)`` at once through its cached conditioner (one GEMM).
    """
    L, Q = len(u_levels), len(queries)
    K = gmm.n_components
    X = np.concatenate([np.column_stack([queries, np.full(Q, u)]) for u in u_levels])
    w, m = gmm.conditioner(INPUT_DIMS).evaluate(X)
    return w.reshape(L, Q, K), _unit(m.reshape(L, Q, K, 3))


def model_data(model: Any, scene: Scene, u_levels: tuple[float, ...] = U_LEVELS,
               grid: tuple[int, int] = (7, 9)) -> ModelData:
    """The :class:`ModelData` of a :class:`blindsearch.models.PolicyModel`."""
    gmm = model.gmm
    pos = gmm.marginal(list(POSITION_DIMS))
    queries = belief_grid(scene, *grid)
    levels = np.asarray(u_levels, dtype=float)
    W, M = conditional_modes(gmm, queries, levels)
    return ModelData(np.asarray(pos.weights), np.asarray(pos.means),
                     np.asarray(pos.covariances),
                     _unit(np.asarray(gmm.means)[:, list(DIRECTION_DIMS)]), queries, levels,
                     W, M, str(model.u_feature), tuple(model.u_bounds),
                     str(model.scene_name))


def direction_colors(directions: np.ndarray) -> np.ndarray:
    """(K, 3) uint8: RGB = 0.5 + 0.5 * unit direction."""
    return np.clip((0.5 + 0.5 * directions) * 255.0, 0, 255).astype(np.uint8)


def log_model(rec: Any, data: ModelData, scene: Scene, min_weight: float = 0.05) -> None:
    """Log the model view (see the module docstring). Modes lighter than ``min_weight``
    (after conditioning) are not drawn."""
    import rerun as rr

    from blindsearch.viz.scene import weight_colors

    log_scene(rec, scene)
    K = len(data.weights)
    half, quat = covariance_ellipsoids(data.covariances, 1.0)
    rgba = np.empty((K, 4), np.uint8)
    rgba[:, :3] = direction_colors(data.directions)
    rgba[:, 3] = np.clip(25 + 230 * data.weights / data.weights.max(), 0, 255).astype(np.uint8)
    labels = [f"k={k} w={w:.3f}" for k, w in enumerate(data.weights)]
    rec.log("world/model/components",
            rr.Ellipsoids3D(centers=data.means, half_sizes=half, quaternions=quat, colors=rgba,
                            fill_mode="solid", labels=labels, show_labels=False), static=True)
    rec.log("world/model/directions",
            rr.Arrows3D(origins=data.means, vectors=ARROW_LENGTH * data.directions,
                        colors=rgba[:, :3], radii=0.0015), static=True)
    rec.log("plots/model/weights", rr.BarChart(data.weights), static=True)
    lo, hi = data.u_bounds
    rec.log("log/model", rr.TextDocument(
        f"policy model {data.name}: K = {K} components, U = {data.u_feature} rescaled from "
        f"[{lo:g}, {hi:g}] to [0, 1]", media_type="text/plain"), static=True)
    Q = len(data.queries)
    n_modes, top = [], []
    for i, u in enumerate(data.u_levels):
        rec.set_time("u_level", sequence=i)
        W, D = data.mode_weights[i], data.mode_directions[i]
        keep = W >= min_weight
        qi, ki = np.nonzero(keep)
        w = W[qi, ki]
        rec.log("world/model/queries", rr.Points3D(data.queries, radii=0.004,
                                                   colors=[(40, 90, 230)]))
        rec.log("world/model/modes",
                rr.Arrows3D(origins=data.queries[qi], vectors=ARROW_LENGTH * D[qi, ki],
                            colors=_absolute_weight_colors(w, weight_colors), radii=0.001))
        rec.log("log/model", rr.TextLog(
            f"U = {u:.2f} (raw {data.u_feature} = {lo + u * (hi - lo):.4g}): "
            f"{len(w)} modes over {Q} beliefs", level="INFO"))
        n_modes.append(keep.sum(axis=1).mean())
        top.append(W.max(axis=1).mean())
        rec.log("plots/modes/mean_modes_per_belief", rr.Scalars(n_modes[-1]))
        rec.log("plots/modes/mean_top_weight", rr.Scalars(top[-1]))


def _absolute_weight_colors(w: np.ndarray, weight_colors: Any) -> np.ndarray:
    # Absolute scale: weight 1 is yellow whatever the other modes weigh (Figure 8).
    return weight_colors(np.append(w, 1.0))[:-1]


def record_model(model_path: str | Path, out: str | Path, *, scene: Scene | None = None,
                 u_levels: tuple[float, ...] = U_LEVELS, grid: tuple[int, int] = (7, 9),
                 spawn: bool = False, png: str | Path | None = None) -> Path:
    """Write the model view of the policy model at ``model_path`` to ``out`` (.rrd).

    ``scene`` defaults to :meth:`Scene.default` (the model records only the scene's name);
    ``png`` also writes the headless render of the same data.
    """
    try:
        from blindsearch.models import load
    except ImportError:  # the package's re-exports not in place: the module itself
        from blindsearch.models.files import load
    from blindsearch.viz.blueprints import model_blueprint
    from blindsearch.viz.recording import open_recording

    model = load(model_path)
    scene = scene or Scene.default()
    data = model_data(model, scene, u_levels, grid)
    with open_recording("blindsearch-model", out, model_blueprint(), spawn=spawn) as rec:
        log_model(rec, data, scene)
    if png is not None:
        from blindsearch.viz.render import render_model

        render_model(data, scene, png)
    return Path(out)
