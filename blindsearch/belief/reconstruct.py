"""Belief reconstruction of recorded demonstrations -> training triples.

For each demonstration, a :class:`~blindsearch.belief.tracker.BeliefTracker` runs over
the recorded positions: the motion is the tracked displacement between consecutive valid
frames, the real sensation is the tracked hand's against the map
(:meth:`Scene.sensation`), and the initial belief is uniform over the episode's start
region (the demonstrator was disoriented inside it; method.md section 1) or over the
workspace. Every valid frame is filtered and gets one row; occluded frames (``valid``
false) are not filtered (the next valid frame's displacement spans the gap) and get no
row.

Direction of motion: the action that follows the belief at frame t is where the hand
goes next, so ``(dx, dy, dz)`` is the unit vector of ``x[t + w] - x[t]`` over a short
forward window of ``direction_window`` seconds (default 0.03 s, 3 frames at 100 Hz:
long enough to average out tracking jitter, short enough to keep turns). A frame is
*still* when that displacement's speed is below ``still_speed`` (default 0.01 m/s);
still frames keep NaN directions and ``moving = False``, and are filtered all the same.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from blindsearch.belief.filter import DEFAULT_SETTLE_STEPS
from blindsearch.belief.gmm import DEFAULT_KERNEL
from blindsearch.belief.models import HUMAN_MOTION, MotionModel
from blindsearch.belief.tracker import FILTERS, BeliefTracker
from blindsearch.errors import BadInput
from blindsearch.scene import Box, Scene, StartRegion

TRIPLE_COLUMNS: tuple[str, ...] = (
    "episode_index", "frame_index", "t", "dx", "dy", "dz", "bx", "by", "bz", "U", "H_lower",
    "H_upper", "sigma_max", "x", "y", "z", "err", "ess", "n_modes", "resampled", "reinit",
    "s_corner", "s_edge", "s_surface", "s_air", "moving")
"""Column order of the triples file."""

COLUMN_DOCS: dict[str, str] = {
    "episode_index": "episode of the dataset",
    "frame_index": "frame of the episode",
    "t": "time since the episode's start (s)",
    "dx": "unit direction of the tracked hand's motion (NaN when still)",
    "bx": "believed position x̂ = mean of the heaviest belief component (m)",
    "U": "uncertainty = entropy upper bound of the belief GMM (nats)",
    "H_lower": "entropy lower bound (nats)",
    "H_upper": "entropy upper bound (nats)",
    "sigma_max": "largest standard deviation of the heaviest belief component (m)",
    "x": "tracked hand position (m)",
    "err": "|x̂ - x| (m)",
    "ess": "effective sample size after weighting, before resampling",
    "n_modes": "number of belief components",
    "resampled": "the filter resampled at this frame",
    "reinit": "the filter reinitialised (total degeneracy) at this frame",
    "s_corner": "real sensation of the tracked hand (corner, edge, surface, air)",
    "moving": "the row is a training triple (the hand moves)",
}


#: Most particles a reconstruction uses (``belief --particles``); a replay of its triples
#: (``view --belief``) allocates the same, so it refuses more from a config file.
MAX_PARTICLES = 1_000_000

@dataclass(frozen=True)
class ReconstructionParams:
    """Settings of the reconstruction (every one is written to the config file)."""

    n_particles: int = 1000
    init: str = "region"
    """``"region"``: uniform over the episode's start region when the scene names it,
    else the workspace; ``"workspace"``: always the workspace."""
    motion_diffusion: float = HUMAN_MOTION.diffusion
    motion_fraction: float = HUMAN_MOTION.fraction
    direction_window: float = 0.03
    still_speed: float = 0.01
    bandwidth: float = 0.03
    covariance_floor: float = 0.002
    kernel: str = DEFAULT_KERNEL
    """The belief summary (:func:`blindsearch.belief.fit_belief_mixture`'s ``kernel``)."""
    likelihood_floor: float = 1e-3
    jitter_cap: float = 0.03
    n_moves: int = 2
    uniform_fraction: float = 0.01
    resample_threshold: float = 0.5
    resampler: str = "systematic"
    settle_steps: int = DEFAULT_SETTLE_STEPS
    """The particle filter's settled regeneration (``ParticleFilter(settle_steps=...)``;
    default 3, 0: off). A config written without it (before the option) read back as 0."""
    filter: str = "particles"
    """``"particles"`` (default) or ``"grid"``: the exact grid filter (hours for a dataset)."""
    grid_cell: float = 0.005

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: Any, source: str | Path = "<params>") -> ReconstructionParams:
        """Settings read back from a file (a triples config's ``params``), each checked to
        have its field's type (an int, a finite number, a string): :class:`BadInput`
        naming the field otherwise."""
        if not isinstance(data, dict):
            raise BadInput("must be a JSON object of settings", source, "field 'params'")
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise BadInput(f"unknown settings {unknown}", source, "field 'params'")
        for name, v in data.items():
            kind = type(getattr(cls, name))
            ok = (isinstance(v, str) if kind is str else
                  isinstance(v, int) and not isinstance(v, bool) if kind is int else
                  isinstance(v, int | float) and not isinstance(v, bool)
                  and np.isfinite(float(v)))
            if not ok:
                raise BadInput(f"must be {'a string' if kind is str else 'a number'}, got "
                               f"{v!r:.40}", source, f"field 'params.{name}'")
        if data.get("filter", "particles") not in FILTERS:
            raise BadInput(f"unknown filter {data['filter']!r} (known: {', '.join(FILTERS)})",
                           source, "field 'params.filter'")
        # A config from before the option ran without it (its default then).
        return cls(**{"settle_steps": 0, **data})


def _directions(pos: np.ndarray, t: np.ndarray, window: float, still_speed: float
                ) -> tuple[np.ndarray, np.ndarray]:
    n = len(pos)
    j = np.searchsorted(t, t + window - 1e-9, side="left")  # first frame >= t + window
    j = np.minimum(np.maximum(j, np.arange(n) + 1), n - 1)
    d = pos[j] - pos
    dt = t[j] - t
    dist = np.linalg.norm(d, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.where(dt > 0, dist / np.where(dt > 0, dt, 1.0), 0.0)
        moving = (j > np.arange(n)) & (speed >= still_speed) & (dist > 0)
        u = d / np.where(dist > 0, dist, 1.0)[:, None]
    u[~moving] = np.nan
    return u, moving


def reconstruct_episode(frames: pd.DataFrame, scene: Scene, rng: np.random.Generator | int,
                        *, init: Box | StartRegion | np.ndarray | None = None,
                        episode_index: int = 0, params: ReconstructionParams | None = None,
                        **overrides: Any) -> pd.DataFrame:
    """Filter one demonstration and return its rows of the triples table.

    Parameters
    ----------
    frames : DataFrame
        ``t, x, y, z`` and optionally ``valid`` (an episode of a dataset).
    scene : Scene
    rng : numpy.random.Generator or int
    init : Box, StartRegion or (M, 3) array, optional
        Initial belief (default: the workspace).
    episode_index : int
        Written to the ``episode_index`` column.
    params : ReconstructionParams, optional
        Settings; keyword ``overrides`` replace single fields.

    Returns
    -------
    DataFrame with :data:`TRIPLE_COLUMNS`, one row per valid frame.
    """
    p = params or ReconstructionParams()
    if overrides:
        p = ReconstructionParams(**{**p.as_dict(), **overrides})
    missing = [c for c in ("t", "x", "y", "z") if c not in frames]
    if missing:
        raise BadInput(f"frames lack columns {missing}", where=f"episode {episode_index}")
    valid = frames["valid"].to_numpy(bool) if "valid" in frames else np.ones(len(frames), bool)
    frame_index = (frames["frame_index"].to_numpy(np.int64) if "frame_index" in frames
                   else np.arange(len(frames), dtype=np.int64))
    pos_all = frames[["x", "y", "z"]].to_numpy(float)
    t_all = frames["t"].to_numpy(float)
    bad = valid & ~np.all(np.isfinite(pos_all), axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise BadInput("non-finite position on a valid frame",
                       where=f"episode {episode_index}, frame {int(frame_index[i])}")
    pos, t, fidx = pos_all[valid], t_all[valid], frame_index[valid]
    n = len(pos)
    cols: dict[str, np.ndarray] = {c: np.full(n, np.nan) for c in TRIPLE_COLUMNS}
    if n == 0:
        return _frame(cols, 0)
    if np.any(np.diff(t) <= 0):
        raise BadInput("timestamps must increase", where=f"episode {episode_index}")
    sens = scene.sensation(pos)
    u, moving = _directions(pos, t, p.direction_window, p.still_speed)
    tracker = BeliefTracker(
        scene, p.n_particles, rng, init=init,
        motion=MotionModel(p.motion_diffusion, p.motion_fraction),
        bandwidth=p.bandwidth, covariance_floor=p.covariance_floor, gmm={"kernel": p.kernel},
        likelihood_floor=p.likelihood_floor, jitter_cap=p.jitter_cap, n_moves=p.n_moves,
        uniform_fraction=p.uniform_fraction, resample_threshold=p.resample_threshold,
        resampler=p.resampler, settle_steps=p.settle_steps, filter=p.filter,
        cell=p.grid_cell)
    out = np.empty((n, 10))
    flags = np.zeros((n, 2), dtype=bool)
    nmodes = np.zeros(n, dtype=np.int64)
    for i in range(n):
        if i == 0:
            s = tracker.step(np.zeros(3), sens[0], noise_std=0.0)
        else:
            tracker.dt = float(t[i] - t[i - 1])
            s = tracker.step(pos[i] - pos[i - 1], sens[i])
        out[i, 0:3] = s.x_hat
        out[i, 3:7] = (s.U, s.H_lower, s.H_upper, s.sigma_max)
        out[i, 7] = s.ess
        flags[i] = (s.resampled, s.reinit)
        nmodes[i] = s.n_modes
    cols.update({
        "episode_index": np.full(n, episode_index, dtype=np.int64), "frame_index": fidx,
        "t": t, "dx": u[:, 0], "dy": u[:, 1], "dz": u[:, 2],
        "bx": out[:, 0], "by": out[:, 1], "bz": out[:, 2], "U": out[:, 3],
        "H_lower": out[:, 4], "H_upper": out[:, 5], "sigma_max": out[:, 6],
        "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2],
        "err": np.linalg.norm(out[:, 0:3] - pos, axis=1), "ess": out[:, 7],
        "n_modes": nmodes, "resampled": flags[:, 0], "reinit": flags[:, 1],
        "s_corner": sens[:, 0], "s_edge": sens[:, 1], "s_surface": sens[:, 2],
        "s_air": sens[:, 3], "moving": moving,
    })
    return _frame(cols, n)


def _frame(cols: dict[str, np.ndarray], n: int) -> pd.DataFrame:
    df = pd.DataFrame({c: cols[c] for c in TRIPLE_COLUMNS})
    for c in ("episode_index", "frame_index", "n_modes"):
        df[c] = df[c].astype(np.int64)
    for c in ("resampled", "reinit", "moving"):
        df[c] = df[c].astype(bool)
    return df


def _episode_init(scene: Scene, region: str | None, mode: str) -> StartRegion | None:
    if mode == "workspace" or not region:
        return None
    for r in scene.start_regions:
        if r.name == region:
            return r
    return None


def _episode_task(dataset_path: str, index: int, entropy: int, spawn_key: tuple[int, ...],
                  params: dict[str, Any]) -> tuple[pd.DataFrame, float]:
    from blindsearch.ingest.dataset import read_dataset

    t0 = time.process_time()
    ds = read_dataset(dataset_path)
    frames = ds.episode(index)
    meta = ds.meta(index)
    p = ReconstructionParams(**params)
    init = _episode_init(ds.scene, meta.get("start_region"), p.init)
    rng = np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=spawn_key))
    df = reconstruct_episode(frames, ds.scene, rng, init=init,
                             episode_index=int(meta["episode_index"]), params=p)
    return df, time.process_time() - t0


def reconstruct_dataset(dataset_path: str | Path, out_path: str | Path, *,
                        n_particles: int = 1000, seed: int = 0, workers: int | None = 1,
                        show_progress: bool | None = None, **params: Any) -> pd.DataFrame:
    """Reconstruct the belief of every episode of a dataset and write the triples file.

    Episodes run as independent tasks (:func:`blindsearch.parallel.map_tasks`), each with
    its own random stream spawned from ``seed`` (``SeedSequence(seed).spawn``), so the
    output does not depend on ``workers``. Writes ``out_path`` (Parquet, atomically) and
    ``out_path.config.json`` (the resolved settings, per-episode timing summary).

    Returns the triples DataFrame.
    """
    from blindsearch.ingest.dataset import read_dataset
    from blindsearch.inputs import file_sha256
    from blindsearch.outputs import atomic_path, write_config
    from blindsearch.parallel import map_tasks, resolve_workers

    if not 2 <= n_particles <= MAX_PARTICLES:
        raise BadInput(f"--particles must be 2 to {MAX_PARTICLES:,} (got {n_particles})")
    ds = read_dataset(dataset_path)
    try:
        p = ReconstructionParams(n_particles=int(n_particles), **params)
    except TypeError as e:
        raise BadInput(f"unknown reconstruction setting ({e})") from None
    if p.init not in ("region", "workspace"):
        raise BadInput(f"init must be 'region' or 'workspace' (got {p.init!r})")
    for name in ("bandwidth", "covariance_floor"):
        v = getattr(p, name)
        try:
            ok = bool(np.isfinite(float(v)) and float(v) > 0)
        except (TypeError, ValueError):
            ok = False
        if not ok:  # the belief GMM needs both (fit_belief_mixture); say so, no traceback
            raise BadInput(f"{name} must be a positive number (got {v!r})")
    out_path = Path(out_path)
    root = np.random.SeedSequence(int(seed))
    children = root.spawn(len(ds))
    tasks = [(str(ds.path), i, root.entropy, tuple(c.spawn_key), p.as_dict())
             for i, c in enumerate(children)]
    t0 = time.perf_counter()
    results = map_tasks(_episode_task, tasks, workers=workers, desc="belief",
                        show_progress=show_progress)
    wall = time.perf_counter() - t0
    frames = [r[0] for r in results]
    df = pd.concat(frames, ignore_index=True) if frames else _frame(
        {c: np.zeros(0) for c in TRIPLE_COLUMNS}, 0)
    with atomic_path(out_path) as tmp:
        df.to_parquet(tmp, index=False)
        digest = file_sha256(tmp)
    cpu = float(sum(r[1] for r in results))
    # Two files, two renames: a run killed between them leaves new triples beside the
    # previous run's config, which the digest exposes (read_triples_config checks it).
    write_config(out_path, {
        "command": "belief",
        "dataset": str(ds.path),
        "output": str(out_path),
        "output_sha256": digest,
        "seed": int(seed),
        "workers": resolve_workers(workers),
        "scene": ds.scene.to_dict(),
        "params": p.as_dict(),
        "columns": list(TRIPLE_COLUMNS),
        "column_docs": COLUMN_DOCS,
        "stats": {
            "episodes": len(ds), "rows": len(df), "triples": int(df["moving"].sum()),
            "wall_s": wall, "cpu_s": cpu,
            "cpu_ms_per_step": 1e3 * cpu / max(len(df), 1),
            "median_err_m": float(np.median(df["err"])) if len(df) else None,
            "reinit": int(df["reinit"].sum()), "resampled": int(df["resampled"].sum()),
        },
    })
    return df
