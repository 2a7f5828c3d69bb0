"""The dataset view: one demonstration over time, optionally with its reconstructed belief.

Entity paths (all time-varying ones on the ``frame`` and ``time`` timelines):

==============================  ==========================================================
``world/scene/*``               the map (static, :mod:`blindsearch.viz.scene`)
``world/episodes``              every episode's path, thin grey (static overview)
``world/trajectory``            this episode's whole path (static)
``world/hand``                  the tracked hand, the paper's "white ball" (one row per valid frame)
``world/demonstrator_belief``   a synthetic demonstrator's own belief (when the dataset has it)
``world/belief/x_hat``          believed position x̂, the "blue ball" (one row per filtered frame)
``world/belief/error``          the segment from x̂ to the hand
``world/belief/particles``      particles coloured by weight (viridis; every K-th frame)
``world/belief/gmm``            belief GMM components as 1-sigma ellipsoids, opacity by weight
``plots/sensation/<feature>``   real sensation of the hand (corner, edge, surface, air)
``plots/hand/speed``            hand speed (m/s)
``plots/belief/entropy/U``      U (= H_upper), and ``.../H_lower`` (nats)
``plots/belief/ess/ess``        effective sample size
``plots/belief/error/err``      |x̂ - x| and ``.../sigma_max`` (m)
``log/strategy``, ``log/belief`` strategy changes (synthetic data); filter re-initialisations
==============================  ==========================================================

The per-step summaries come from the triples file (:mod:`blindsearch.belief.reconstruct`).
Particles and belief mixtures are not stored there; they come from re-running the belief
tracker on the episode (:func:`blindsearch.viz.belief_replay.replay_episode`), when asked for.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from blindsearch.errors import BadInput
from blindsearch.scene import FEATURES, Scene
from blindsearch.viz.recording import time_indexes
from blindsearch.viz.scene import BELIEF_RGB, TRUE_RGB, log_scene, log_sensation_styles
from blindsearch.viz.shapes import (
    PackedMixtures,
    PackedParticles,
    covariance_ellipsoids,
    packed_weight_colors,
)

SENSATION_COLUMNS = tuple(f"s_{f}" for f in FEATURES)
TRIPLES_REQUIRED = ("episode_index", "frame_index", "t", "bx", "by", "bz", "U")
DEMO_BELIEF_RGB = (170, 60, 200)
OVERVIEW_MAX_EPISODES = 200


@dataclass(frozen=True)
class BeliefTrack:
    """Per-step belief of one episode (from the triples file, plus an optional replay)."""

    frames: np.ndarray
    t: np.ndarray
    x_hat: np.ndarray
    U: np.ndarray
    columns: dict[str, np.ndarray]  # any of H_lower, H_upper, ess, err, sigma_max, ...
    particles: PackedParticles | None = None
    mixtures: PackedMixtures | None = None
    replay_deviation: float | None = None  # max |x̂ replayed - x̂ triples| (m)


def _replay_deviation(b: BeliefTrack, frames: np.ndarray, x_rep: np.ndarray) -> float:
    common, ib, ir = np.intersect1d(b.frames, frames, return_indices=True)
    if len(common) != len(b.frames) or len(common) != len(frames):
        return float("inf")
    return float(np.max(np.abs(b.x_hat[ib] - x_rep[ir]), initial=0.0))


@dataclass(frozen=True)
class EpisodeData:
    """What the dataset view shows of one episode: plain arrays, shared by Rerun and PNG."""

    episode: int
    scene: Scene
    frames: np.ndarray
    t: np.ndarray
    positions: np.ndarray
    valid: np.ndarray
    sensation: np.ndarray
    meta: dict[str, Any]
    demo_belief: np.ndarray | None = None
    strategy: np.ndarray | None = None
    belief: BeliefTrack | None = None
    overview: list[np.ndarray] = field(default_factory=list)


def read_triples_episode(triples: str | Path, episode: int) -> pd.DataFrame:
    """Rows of ``episode`` from a triples file (``blindsearch belief``), ordered by frame."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(triples)
    if not path.is_file():
        raise BadInput("no such triples file", path)
    try:
        table = pq.read_table(path, filters=[("episode_index", "==", int(episode))])
        table.validate(full=True)
        df = table.to_pandas()
    except (OSError, ValueError, KeyError, pa.ArrowException) as e:  # a text episode_index too
        msg = str(e).splitlines()[0] if str(e) else ""
        raise BadInput(f"cannot read triples ({type(e).__name__}: {msg})", path) from None
    missing = [c for c in TRIPLES_REQUIRED if c not in df]
    if missing:
        raise BadInput(f"missing columns {missing}", path)
    for c in (*TRIPLES_REQUIRED, "H_lower", "H_upper", "ess", "err", "sigma_max", "n_modes"):
        if c in df and not (pd.api.types.is_numeric_dtype(df[c])
                            or pd.api.types.is_bool_dtype(df[c])):
            raise BadInput(f"must be numbers, got {df[c].dtype}", path, f"column '{c}'")
    if df.empty:
        raise BadInput(f"no rows for episode {episode}", path)
    return df.sort_values("frame_index").reset_index(drop=True)


def belief_from_triples(df: pd.DataFrame) -> BeliefTrack:
    """A :class:`BeliefTrack` of the per-step summaries in triples rows ``df``."""
    cols = {c: df[c].to_numpy(dtype=float) for c in
            ("H_lower", "H_upper", "ess", "err", "sigma_max", "n_modes") if c in df}
    for c in ("resampled", "reinit"):
        if c in df:
            cols[c] = df[c].to_numpy(dtype=bool)
    return BeliefTrack(df["frame_index"].to_numpy(np.int64), df["t"].to_numpy(float),
                       df[["bx", "by", "bz"]].to_numpy(float), df["U"].to_numpy(float), cols)


def load_episode(dataset: str | Path, episode: int = 0, triples: str | Path | None = None,
                 *, particles: bool = True, particles_every: int = 1,
                 max_particles: int | None = 1000, overview: bool = True) -> EpisodeData:
    """Read what the dataset view of ``episode`` shows.

    Parameters
    ----------
    dataset : path
        A dataset directory (``meta/info.json``).
    episode : int
        Episode index.
    triples : path, optional
        The triples file of this dataset (``blindsearch belief``): adds the belief overlay.
    particles : bool
        With ``triples``: also re-run the belief tracker on the episode with the seed and
        parameters recorded beside the triples, for the particles and belief GMMs per step.
    particles_every, max_particles : int
        Decimation of the replayed particles: every K-th frame, at most M per frame.
    overview : bool
        Also read every episode's path (at most 200) for a static overview.
    """
    from blindsearch.ingest import dataset as ds_mod

    ds = ds_mod.read_dataset(dataset)
    n_ep = len(ds)
    if not 0 <= episode < n_ep:
        raise BadInput(f"episode {episode} out of range (the dataset has {n_ep})", dataset,
                       "--episode")
    df = ds.episode(episode)
    scene = ds.scene
    pos = df[["x", "y", "z"]].to_numpy(float)
    valid = df["valid"].to_numpy(bool) & np.all(np.isfinite(pos), axis=1)
    frames = df["frame_index"].to_numpy(np.int64)
    t = df["t"].to_numpy(float)
    sens = np.full((len(df), 4), np.nan)
    if valid.any():
        sens[valid] = scene.sensation(pos[valid])
    demo_belief = None
    if all(c in df for c in ("belief_x", "belief_y", "belief_z")):
        demo_belief = df[["belief_x", "belief_y", "belief_z"]].to_numpy(float)
    strategy = df["strategy"].astype(str).to_numpy() if "strategy" in df else None
    belief = None
    if triples is not None:
        tdf = read_triples_episode(triples, episode)
        belief = belief_from_triples(tdf)
        if particles:
            from blindsearch.viz.belief_replay import replay_episode

            parts, mixes, x_rep = replay_episode(df, scene, triples, episode,
                                                 meta=ds.meta(episode),
                                                 particles_every=particles_every,
                                                 max_particles=max_particles)
            # The replay is the same run as the triples' (same seed, same settings); if
            # the belief code changed since the file was written, say so in the recording.
            dev = _replay_deviation(belief, mixes.frames, x_rep)
            belief = BeliefTrack(belief.frames, belief.t, belief.x_hat, belief.U,
                                 belief.columns, parts, mixes, dev)
    paths = []
    if overview:
        for i in range(min(n_ep, OVERVIEW_MAX_EPISODES)):
            e = df if i == episode else ds.episode(i)
            p = e[["x", "y", "z"]].to_numpy(float)
            paths.append(p[e["valid"].to_numpy(bool) & np.all(np.isfinite(p), axis=1)])
    return EpisodeData(episode, scene, frames, t, pos, valid, sens, ds.meta(episode), demo_belief,
                       strategy, belief, paths)


def _split_runs(points: np.ndarray, ok: np.ndarray) -> list[np.ndarray]:
    """Contiguous runs of ``points`` where ``ok`` (occlusions break a drawn path)."""
    runs, start = [], None
    for i, good in enumerate(np.append(ok, False)):
        if good and start is None:
            start = i
        elif not good and start is not None:
            if i - start >= 2:
                runs.append(points[start:i])
            start = None
    return runs


def log_mixtures(rec: Any, entity: str, mixes: PackedMixtures, n_std: float = 1.0,
                 rgb: tuple[int, int, int] = BELIEF_RGB) -> None:
    """Belief GMMs per step as ellipsoids; opacity proportional to weight / max weight."""
    import rerun as rr

    half, quat = covariance_ellipsoids(mixes.covariances, n_std)
    w = np.asarray(mixes.weights, float)
    top = np.repeat(_per_step_max(w, mixes.lengths), mixes.lengths)
    alpha = np.clip(40 + 200 * np.divide(w, top, out=np.zeros_like(w), where=top > 0), 0, 255)
    colors = np.empty((len(w), 4), np.uint8)
    colors[:, :3] = rgb
    colors[:, 3] = alpha.astype(np.uint8)
    rec.log(entity, rr.Ellipsoids3D.from_fields(fill_mode="solid"), static=True)
    rec.send_columns(entity, indexes=time_indexes(mixes.frames, mixes.t),
                     columns=rr.Ellipsoids3D.columns(centers=mixes.means, half_sizes=half,
                                                     quaternions=quat, colors=colors
                                                     ).partition(mixes.lengths))


def _per_step_max(w: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    lengths = np.asarray(lengths, np.int64)
    out = np.zeros(len(lengths))
    nz = lengths > 0
    if w.size:
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        out[nz] = np.maximum.reduceat(w, starts[nz])
    return out


def log_particles(rec: Any, entity: str, parts: PackedParticles, radius: float = 0.003
                  ) -> None:
    """Particle clouds per step, coloured by weight (each step scaled by its maximum)."""
    import rerun as rr

    colors = packed_weight_colors(parts.weights, parts.lengths)
    rec.log(entity, rr.Points3D.from_fields(radii=radius), static=True)
    rec.send_columns(entity, indexes=time_indexes(parts.frames, parts.t),
                     columns=rr.Points3D.columns(positions=parts.positions, colors=colors
                                                 ).partition(parts.lengths))


def log_scalars(rec: Any, entity: str, frames: np.ndarray, t: np.ndarray, values: np.ndarray,
                color: tuple[int, int, int] | None = None, name: str | None = None) -> None:
    """One scalar series (NaN rows dropped: a gap, not a zero)."""
    import rerun as rr

    v = np.asarray(values, float)
    ok = np.isfinite(v)
    style: dict[str, Any] = {}
    if color is not None:
        style["colors"] = [color]
    style["names"] = [name or entity.rsplit("/", 1)[-1]]
    rec.log(entity, rr.SeriesLines(**style), static=True)
    rec.send_columns(entity, indexes=time_indexes(np.asarray(frames)[ok], np.asarray(t)[ok]),
                     columns=rr.Scalars.columns(scalars=v[ok]))


def log_points_track(rec: Any, entity: str, frames: np.ndarray, t: np.ndarray,
                     positions: np.ndarray, rgb: tuple[int, int, int], radius: float,
                     label: str | None = None) -> None:
    """One point per row (the hand, x̂): rows with non-finite positions are skipped."""
    import rerun as rr

    ok = np.all(np.isfinite(positions), axis=1)
    fields: dict[str, Any] = {"radii": radius, "colors": [rgb]}
    if label:
        fields["labels"] = [label]
    rec.log(entity, rr.Points3D.from_fields(**fields), static=True)
    rec.send_columns(entity, indexes=time_indexes(np.asarray(frames)[ok], np.asarray(t)[ok]),
                     columns=rr.Points3D.columns(positions=positions[ok]).partition(
                         np.ones(int(ok.sum()), np.int64)))


def log_events(rec: Any, entity: str, frames: np.ndarray, t: np.ndarray, texts: list[str],
               level: str = "INFO") -> None:
    """Text log rows at the given frames."""
    import rerun as rr

    if len(texts) == 0:
        return
    rec.send_columns(entity, indexes=time_indexes(frames, t),
                     columns=rr.TextLog.columns(text=list(texts), level=[level] * len(texts)))


def log_episode(rec: Any, data: EpisodeData) -> None:
    """Log the dataset view of one episode to ``rec`` (see the module docstring)."""
    import rerun as rr

    log_scene(rec, data.scene)
    if data.overview:
        rec.log("world/episodes", rr.LineStrips3D([p for p in data.overview if len(p) >= 2],
                                                  radii=0.0006, colors=[(120, 120, 120, 90)]),
                static=True)
    runs = _split_runs(data.positions, data.valid)
    rec.log("world/trajectory", rr.LineStrips3D(runs, radii=0.0015, colors=[(230, 230, 230)]),
            static=True)
    v = data.valid
    fr, t = data.frames, data.t
    log_points_track(rec, "world/hand", fr[v], t[v], data.positions[v], TRUE_RGB, 0.008)
    # Sensation of the hand, one curve per feature (same colours as the 3-D features).
    log_sensation_styles(rec, "plots/sensation")
    for j, f in enumerate(FEATURES):
        rec.send_columns(f"plots/sensation/{f}", indexes=time_indexes(fr[v], t[v]),
                         columns=rr.Scalars.columns(scalars=data.sensation[v, j]))
    # Speed from central differences over valid frames (occlusions make no spike).
    if v.sum() >= 2:
        speed = np.linalg.norm(np.gradient(data.positions[v], t[v], axis=0), axis=1)
        log_scalars(rec, "plots/hand/speed", fr[v], t[v], speed, (230, 230, 230))
    if data.demo_belief is not None:
        log_points_track(rec, "world/demonstrator_belief", fr, t, data.demo_belief,
                         DEMO_BELIEF_RGB, 0.006)
    if data.strategy is not None and len(data.strategy):
        s = data.strategy
        change = np.flatnonzero(np.r_[True, s[1:] != s[:-1]])
        log_events(rec, "log/strategy", fr[change], t[change],
                   [f"strategy: {x}" for x in s[change]])
    meta = {k: v for k, v in data.meta.items() if isinstance(v, str | int | float | bool)}
    rec.log("log/episode", rr.TextDocument(
        "\n".join(f"{k}: {val}" for k, val in meta.items()), media_type="text/plain"),
        static=True)
    if data.belief is not None:
        _log_belief(rec, data.belief, data)


def _log_belief(rec: Any, b: BeliefTrack, data: EpisodeData) -> None:
    import rerun as rr

    log_points_track(rec, "world/belief/x_hat", b.frames, b.t, b.x_hat, BELIEF_RGB, 0.008)
    # Error segment x̂ -> true hand at the same frame.
    lookup = {int(f): i for i, f in enumerate(data.frames)}
    idx = np.array([lookup.get(int(f), -1) for f in b.frames])
    ok = (idx >= 0) & np.all(np.isfinite(b.x_hat), axis=1)
    ok[ok] &= data.valid[idx[ok]]
    segs = np.stack([b.x_hat[ok], data.positions[idx[ok]]], axis=1)
    rec.log("world/belief/error", rr.LineStrips3D.from_fields(radii=0.001,
                                                             colors=[(250, 200, 60)]),
            static=True)
    rec.send_columns("world/belief/error", indexes=time_indexes(b.frames[ok], b.t[ok]),
                     columns=rr.LineStrips3D.columns(strips=segs).partition(
                         np.ones(len(segs), np.int64)))
    log_scalars(rec, "plots/belief/entropy/U", b.frames, b.t, b.U, (40, 90, 230), "U")
    c = b.columns
    if "H_lower" in c:
        log_scalars(rec, "plots/belief/entropy/H_lower", b.frames, b.t, c["H_lower"],
                    (140, 170, 240), "H_lower")
    if "ess" in c:
        log_scalars(rec, "plots/belief/ess/ess", b.frames, b.t, c["ess"], (60, 180, 90), "ESS")
    if "err" in c:
        log_scalars(rec, "plots/belief/error/err", b.frames, b.t, c["err"], (250, 200, 60),
                    "|x̂ - x|")
    if "sigma_max" in c:
        log_scalars(rec, "plots/belief/error/sigma_max", b.frames, b.t, c["sigma_max"],
                    (40, 90, 230), "sigma_max")
    if "reinit" in c and c["reinit"].any():
        r = np.flatnonzero(c["reinit"])
        log_events(rec, "log/belief", b.frames[r], b.t[r],
                   ["belief re-initialised (all particles died)"] * len(r), "WARN")
    if b.replay_deviation is not None:
        ok_replay = b.replay_deviation <= 1e-9
        text = ("particles and belief GMMs: the filter re-run with the triples' seed and "
                "settings" + (" (identical x̂)" if ok_replay else
                              f"; WARNING: its x̂ differs from the triples' by up to "
                              f"{b.replay_deviation:.3g} m (the belief code changed since "
                              "the triples were written?)"))
        log_events(rec, "log/belief", b.frames[:1], b.t[:1], [text],
                   "INFO" if ok_replay else "WARN")
    if b.particles is not None and len(b.particles):
        log_particles(rec, "world/belief/particles", b.particles)
    if b.mixtures is not None and len(b.mixtures):
        log_mixtures(rec, "world/belief/gmm", b.mixtures)


def record_dataset(dataset: str | Path, out: str | Path, *, episode: int = 0,
                   triples: str | Path | None = None, particles: bool = True,
                   particles_every: int = 1, max_particles: int | None = 1000,
                   spawn: bool = False, png: str | Path | None = None) -> Path:
    """Write the dataset view of ``episode`` (with the belief overlay when ``triples``) to ``out``.

    Returns the ``.rrd`` path. See :func:`load_episode` for the parameters; ``png`` also
    writes the headless render of the same data (:func:`blindsearch.viz.render.render_dataset`).
    """
    from blindsearch.viz.blueprints import dataset_blueprint
    from blindsearch.viz.recording import open_recording

    data = load_episode(dataset, episode, triples, particles=particles,
                        particles_every=particles_every, max_particles=max_particles)
    with open_recording("blindsearch-dataset", out, dataset_blueprint(data.belief is not None),
                        spawn=spawn) as rec:
        log_episode(rec, data)
    if png is not None:
        from blindsearch.viz.render import render_dataset

        render_dataset(data, png)
    return Path(out)
