"""Scripted touch-search demonstrations: known ground truth for tests and benchmarks.

A scripted searcher starts in a start region, goes down to the table's height, slides
straight to an edge, follows it to a corner (pausing there), follows the next edge, and
heads for the goal; the episode ends when the goal is touched or the script runs out.
These are not models of people (``blindsearch.synth`` makes those); they are trajectories
whose contacts are known, which is what checking a belief reconstruction needs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from blindsearch.scene import Scene


def _segment(a: np.ndarray, b: np.ndarray, step: float) -> np.ndarray:
    n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
    f = (np.arange(1, n + 1) / n)[:, None]
    return a + f * (b - a)


def _beside_goal(scene: Scene, foot: np.ndarray, margin: float, room_lo: np.ndarray,
                 room_hi: np.ndarray) -> np.ndarray:
    """``foot`` (2,), moved out of the goal's footprint grown by ``margin`` along the
    axis that needs the shorter move, to a side within ``room_lo``-``room_hi``."""
    g = scene.goal
    lo, hi = g.lo[:2] - margin, g.hi[:2] + margin
    if not np.all((foot > lo) & (foot < hi)):
        return foot
    best = None
    for a in range(2):
        for target in (lo[a], hi[a]):
            if room_lo[a] <= target <= room_hi[a]:
                move = abs(target - foot[a])
                if best is None or move < best[0]:
                    best = (move, a, target)
    if best is None:  # the goal covers the table: nowhere to go
        return foot
    out = foot.copy()
    out[best[1]] = best[2]
    return out


def scripted_path(scene: Scene, start: np.ndarray, rng: np.random.Generator, *,
                  step: float = 0.002, clearance: float = 0.004, inset: float = 0.002,
                  pause_steps: int = 10, until_corner: bool = False) -> np.ndarray:
    """(n, 3) positions: down, to an edge, along it to a corner, along the next edge, to
    the goal. ``step`` is the distance per frame (m), ``clearance`` the hand's height above
    the top surface (in contact), ``inset`` how far inside the rim an edge is followed;
    ``until_corner``: stop at the end of the pause in the corner.

    A full search ends where it first touches the goal (the descent may land on it). A
    search ``until_corner`` must reach the corner, so it never comes near the goal block
    (a path through the block is one no hand could take, and its touches would contradict
    each other): a footprint over the block, or within the contact distance + 5 mm of it,
    is moved beside it, and a slide to the edge that would pass it takes the other edge
    first. Other paths are unchanged by this."""
    t = scene.table
    z = scene.table_top + clearance
    sx = float(rng.choice([-1.0, 1.0]))
    sy = float(rng.choice([-1.0, 1.0]))
    ex = sx * (t.half[0] - inset) + t.center[0]
    ey = sy * (t.half[1] - inset) + t.center[1]
    p0 = np.asarray(start, dtype=float)
    # Keep the approach on the table: clamp the start's footprint inside it.
    room_lo, room_hi = t.lo[:2] + 0.02, t.hi[:2] - 0.02
    foot = np.clip(p0[:2], room_lo, room_hi)
    if until_corner:
        foot = _beside_goal(scene, foot, scene.contact_distance + 0.005, room_lo, room_hi)
    pts = [p0[None]]
    above = np.array([foot[0], foot[1], p0[2]])
    pts.append(_segment(p0, above, step))
    down = np.array([foot[0], foot[1], z])
    pts.append(_segment(above, down, step))

    def to_edge(x_first: bool) -> tuple[np.ndarray, np.ndarray]:
        edge = np.array([ex, foot[1], z]) if x_first else np.array([foot[0], ey, z])
        return edge, _segment(down, edge, step)

    x_first = rng.random() < 0.5  # reach the x-edge first, then run along y to the corner
    edge, slide = to_edge(x_first)
    if until_corner and scene.goal_touched(slide).any():
        edge, slide = to_edge(not x_first)  # clear of the goal, from a footprint beside it
    pts.append(slide)
    corner = np.array([ex, ey, z])
    pts.append(_segment(edge, corner, step))
    pts.append(np.repeat(corner[None], pause_steps, axis=0))
    if until_corner:
        return np.concatenate(pts)
    along = corner.copy()
    if edge[0] == ex:  # came along the x-edge (varying y): now follow the y-edge
        along[0] = corner[0] - sx * rng.uniform(0.05, 0.2)
    else:
        along[1] = corner[1] - sy * rng.uniform(0.05, 0.2)
    pts.append(_segment(corner, along, step))
    goal = scene.goal_center.copy()
    goal[2] = z
    pts.append(_segment(along, goal, step))
    path = np.concatenate(pts)
    hit = np.flatnonzero(scene.goal_touched(path))
    if len(hit):
        path = path[:hit[0] + 1]
    return path


def scripted_episode(scene: Scene, rng: np.random.Generator, *, fps: float = 100.0,
                     speed: float = 0.2, region: str | None = None,
                     noise: float = 0.0) -> tuple[pd.DataFrame, dict]:
    """One scripted episode: frames (t, x, y, z, valid) and its meta (start_region)."""
    regions = scene.start_regions if region is None else (scene.start_region(region),)
    r = regions[int(rng.integers(len(regions)))]
    start = r.sample(1, rng)[0]
    path = scripted_path(scene, start, rng, step=speed / fps)
    if noise > 0:
        path = path + rng.normal(0.0, noise, size=path.shape)
    n = len(path)
    df = pd.DataFrame({"t": np.arange(n) / fps, "x": path[:, 0], "y": path[:, 1],
                       "z": path[:, 2], "valid": np.ones(n, dtype=bool)})
    return df, {"start_region": r.name, "subject": "scripted"}


def scripted_dataset(path: str | Path, n_episodes: int, seed: int = 0, *,
                     scene: Scene | None = None, fps: float = 100.0,
                     speed: tuple[float, float] = (0.1, 0.25), noise: float = 0.0,
                     region: str | None = None) -> Path:
    """Write a dataset of ``n_episodes`` scripted episodes (speeds uniform in ``speed``)."""
    from blindsearch.ingest.dataset import EpisodeRecord, write_dataset

    scene = scene or Scene.default()
    rng = np.random.default_rng(seed)
    eps = []
    for i in range(n_episodes):
        df, meta = scripted_episode(scene, rng, fps=fps, speed=float(rng.uniform(*speed)),
                                    region=region, noise=noise)
        meta["trial"] = i
        eps.append(EpisodeRecord(df, meta))
    return write_dataset(path, eps, fps=fps, scene=scene,
                         extra_info={"generator": "blindsearch.belief.scripted",
                                     "seed": seed})


def polyline(start: Any, *targets: Any, step: float = 0.01) -> np.ndarray:
    """(n, 3) points from ``start`` through ``targets`` at most ``step`` apart."""
    pts = [np.asarray(start, dtype=float)[None]]
    for t in targets:
        pts.append(_segment(pts[-1][-1], np.asarray(t, dtype=float), step))
    return np.concatenate(pts)


@dataclass(frozen=True)
class ScriptedSearch:
    """A scripted search with a known truth: what checking a filter against the exact one
    needs.

    Attributes
    ----------
    name : str
    truth : (n, 3) array
        The true hand positions.
    displacements : (n - 1, 3) array
        What the filter is told the hand did between frames (the truth's differences,
        except across a teleport, which the filter is not told about).
    concentrated : bool
        Whether the exact posterior ends concentrated (compare heaviest modes) or broad
        (compare mean and spread).
    """

    name: str
    truth: np.ndarray
    displacements: np.ndarray
    concentrated: bool


def scripted_searches(scene: Scene, step: float = 0.01, pause: int = 10
                      ) -> list[ScriptedSearch]:
    """Six scripted searches on ``scene`` (built for the default one), ``step`` metres a
    frame, each from a belief uniform over the workspace: into a corner (down, -x to the
    edge, -y along it), to an edge's end (down, +y to the edge, +x along it), a false belief
    (the first search, then the hand is moved unseen into the air over the table's
    middle and searches the +x+y corner), and three that end broad: a slide over the middle
    of the surface, the same slide after a slow first contact (the last 2 cm of the
    descent at 0.4 mm a frame, as an arm slowing onto the table feels contact rise over
    several frames), and a move through the air. The concentrated ones pause ``pause``
    frames at the end."""
    t = scene.table
    z = scene.table_top + 0.004
    ex, ey = t.half[0] - 0.002, t.half[1] - 0.002

    def hold(p: np.ndarray) -> np.ndarray:
        return np.vstack([p, np.repeat(p[-1:], pause, axis=0)])

    corner = hold(polyline([-0.05, -0.05, 0.20], [-0.05, -0.05, z], [-ex, -0.05, z],
                           [-ex, -ey, z], step=step))
    edge_end = hold(polyline([0.10, 0.15, 0.20], [0.10, 0.15, z], [0.10, ey, z],
                             [ex, ey, z], step=step))
    after = hold(polyline([0.02, 0.10, 0.15], [0.02, 0.10, z], [ex, 0.10, z], [ex, ey, z],
                          step=step))
    teleport = np.vstack([corner, after])
    d_tel = np.diff(teleport, axis=0)
    d_tel[len(corner) - 1] = 0.0  # the move the filter is not told about
    surface = polyline([0.0, 0.0, 0.20], [0.0, 0.0, z], [0.10, 0.0, z], step=step)
    slow = np.vstack([polyline([0.0, 0.0, 0.20], [0.0, 0.0, z + 0.02], step=step),
                      polyline([0.0, 0.0, z + 0.02], [0.0, 0.0, z], step=0.0004)[1:],
                      polyline([0.0, 0.0, z], [0.10, 0.0, z], step=step)[1:]])
    air = polyline([0.0, 0.0, 0.25], [0.0, 0.0, 0.12], [0.1, 0.05, 0.12], step=step)
    out = []
    for name, path, conc, d in (("corner", corner, True, None),
                                ("edge end", edge_end, True, None),
                                ("after a teleport", teleport, True, d_tel),
                                ("mid-surface", surface, False, None),
                                ("slow contact", slow, False, None),
                                ("air", air, False, None)):
        out.append(ScriptedSearch(name, path, np.diff(path, axis=0) if d is None else d,
                                  conc))
    return out
