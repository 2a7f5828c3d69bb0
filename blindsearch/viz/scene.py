"""The known map as Rerun primitives: table, goal block, features, start regions, workspace.

Logged once, as static data, under ``world/scene``:

* ``world/scene/table``        the table top as a translucent solid box (its *surfaces*);
* ``world/scene/edges``        the table's 12 edges as line strips (the *edge* feature);
* ``world/scene/corners``      the table's 8 vertices as points (the *corner* feature);
* ``world/scene/goal``         the goal block, solid green;
* ``world/scene/start_regions`` the start regions as labelled wireframe boxes;
* ``world/scene/workspace``    the workspace bound, a faint wireframe.

The colours of the features are the ones every view uses for the sensation time series
(:data:`FEATURE_COLORS`), so a red corner in 3-D is a red "corner" curve in the plot.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from blindsearch.scene import FEATURES, Scene

#: RGB per sensation feature (corner, edge, surface, air).
FEATURE_COLORS: dict[str, tuple[int, int, int]] = {
    "corner": (220, 40, 40),
    "edge": (245, 150, 30),
    "surface": (70, 120, 200),
    "air": (150, 150, 150),
}
TABLE_RGBA = (190, 175, 150, 90)
GOAL_RGBA = (40, 170, 70, 255)
START_RGBA = (90, 90, 220, 255)
WORKSPACE_RGBA = (160, 160, 160, 80)
#: The white ball / blue ball of the paper's Figures 8 and 9: true and believed position.
TRUE_RGB = (245, 245, 245)
BELIEF_RGB = (40, 90, 230)

SCENE_ROOT = "world/scene"


def scene_entities() -> list[str]:
    """Entity paths :func:`log_scene` writes (each with one static row)."""
    return [f"{SCENE_ROOT}/{n}" for n in
            ("table", "edges", "corners", "goal", "start_regions", "workspace")]


def log_scene(rec: Any, scene: Scene, root: str = SCENE_ROOT) -> None:
    """Log ``scene`` as static primitives under ``root`` (see the module docstring)."""
    import rerun as rr

    # Z up, metres: the table frame. A view coordinate declaration makes the viewer's
    # camera start upright.
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    t = scene.table
    rec.log(f"{root}/table", rr.Boxes3D(centers=[t.center], half_sizes=[t.half],
                                         colors=[TABLE_RGBA], fill_mode="solid",
                                         labels=["table"], show_labels=False), static=True)
    feats = scene.feature_points()
    rec.log(f"{root}/edges", rr.LineStrips3D(feats["edge"], radii=0.002,
                                              colors=[FEATURE_COLORS["edge"]]), static=True)
    rec.log(f"{root}/corners", rr.Points3D(feats["corner"], radii=0.006,
                                            colors=[FEATURE_COLORS["corner"]]), static=True)
    g = scene.goal
    rec.log(f"{root}/goal", rr.Boxes3D(centers=[g.center], half_sizes=[g.half],
                                        colors=[GOAL_RGBA], fill_mode="solid",
                                        labels=["goal"]), static=True)
    regs = scene.start_regions
    rec.log(f"{root}/start_regions",
            rr.Boxes3D(centers=[r.center for r in regs], half_sizes=[r.spread for r in regs],
                       colors=[START_RGBA], radii=0.001, labels=[r.name for r in regs],
                       show_labels=True),
            static=True)
    w = scene.workspace
    rec.log(f"{root}/workspace", rr.Boxes3D(centers=[w.center], half_sizes=[w.half],
                                             colors=[WORKSPACE_RGBA], radii=0.0007),
            static=True)


def log_sensation_styles(rec: Any, root: str) -> None:
    """Static series styles for the four sensation curves under ``root/<feature>``."""
    import rerun as rr

    for f in FEATURES:
        rec.log(f"{root}/{f}", rr.SeriesLines(colors=[FEATURE_COLORS[f]], names=[f]),
                static=True)


def weight_colors(weights: np.ndarray, alpha: int | np.ndarray = 255) -> np.ndarray:
    """(N, 4) uint8 viridis colours for ``weights`` scaled by their maximum (per call).

    Used for particles (per step) and mixture components: the heaviest is yellow, the
    lightest dark blue. A 256-entry lookup table keeps it one vectorised take.
    """
    w = np.asarray(weights, dtype=float)
    top = np.max(w) if w.size else 1.0
    idx = np.zeros(w.shape, dtype=np.intp) if top <= 0 else \
        np.clip((w / top) * 255.0, 0, 255).astype(np.intp)
    out = _viridis_lut()[idx].copy()
    out[..., 3] = alpha
    return out


_LUT: np.ndarray | None = None


def _viridis_lut() -> np.ndarray:
    global _LUT
    if _LUT is None:
        from matplotlib import colormaps

        _LUT = (colormaps["viridis"](np.linspace(0.0, 1.0, 256)) * 255).round().astype(np.uint8)
    return _LUT
