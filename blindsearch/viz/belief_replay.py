"""Re-run the belief reconstruction of one episode to get what the triples file leaves out.

The triples file (:mod:`blindsearch.belief.reconstruct`) holds per-step summaries only (x̂,
U, ESS, ...). The dataset view also wants the particles and the belief GMM of every step,
which would make the file a thousand times larger; instead the filter is re-run for the
one episode shown, exactly as ``blindsearch belief`` ran it (``blindsearch.belief.reconstruct``):

* the settings are the ``params`` recorded in ``TRIPLES.parquet.config.json``;
* the random stream is the episode's own, ``SeedSequence(seed).spawn(n)[episode]``
  (= ``SeedSequence(seed, spawn_key=(episode,))``), so the replay is the same run, not a
  similar one: its x̂ equals the triples' x̂ (tested; the view logs a warning if not);
* the initial belief is the episode's start region (``init = "region"``), else the
  workspace; motion = the tracked displacement between consecutive valid frames, the
  first frame an update without motion; sensation = the map's at the tracked position.

The configuration is a file, so what it claims is checked before anything is allocated:
``params.n_particles`` from 1 to :data:`MAX_REPLAY_PARTICLES` (1,000,000), ``seed`` a
whole number from 0 to 2**128.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from blindsearch.belief.reconstruct import MAX_PARTICLES
from blindsearch.errors import BadInput
from blindsearch.inputs import file_sha256, read_json_object
from blindsearch.scene import Scene, StartRegion
from blindsearch.viz.shapes import PackedMixtures, PackedParticles, decimate_indices

#: Most particles a replay allocates (``params.n_particles`` of the triples' config): as
#: many as ``belief`` accepts.
MAX_REPLAY_PARTICLES = MAX_PARTICLES


def read_triples_config(triples: str | Path) -> dict[str, Any]:
    """The resolved configuration written beside a triples file (``.config.json``)."""
    path = Path(str(triples) + ".config.json")
    if not path.is_file():
        raise BadInput("no configuration beside the triples file (needed to re-run the "
                       "filter; use --no-particles for the summaries only)", path)
    cfg = read_json_object(path)
    want = cfg.get("output_sha256")
    if isinstance(want, str) and Path(triples).is_file() and file_sha256(triples) != want:
        raise BadInput("is not the configuration of these triples (their SHA-256 differs: a "
                       "belief run interrupted between its two files?)", path,
                       "field 'output_sha256'")
    if "seed" not in cfg or not isinstance(cfg.get("params", {}), dict):
        raise BadInput("missing 'seed' or 'params'", path)
    return cfg


def _init(scene: Scene, region: Any, mode: str) -> StartRegion | None:
    if mode == "workspace" or not isinstance(region, str) or not region:
        return None
    return next((r for r in scene.start_regions if r.name == region), None)


def replay_episode(frames: pd.DataFrame, scene: Scene, triples: str | Path, episode: int, *,
                   meta: dict[str, Any] | None = None, particles_every: int = 1,
                   max_particles: int | None = 1000
                   ) -> tuple[PackedParticles | None, PackedMixtures, np.ndarray]:
    """Particles and belief GMMs per filtered frame of ``episode``, and the replayed x̂.

    Parameters
    ----------
    frames : DataFrame
        The episode's frames (``Dataset.episode``).
    scene : Scene
        The dataset's map.
    triples : path
        The triples file; its ``.config.json`` gives seed and settings.
    episode : int
        The episode's index in the dataset (its random stream).
    meta : dict, optional
        The episode's metadata (``start_region``), for the initial belief.
    particles_every, max_particles : int
        Keep the particles of every K-th filtered frame, at most M of them (even stride);
        ``max_particles=0`` keeps none. The GMM is kept on every frame (it is small).

    Returns
    -------
    particles : PackedParticles or None
    mixtures : PackedMixtures
    x_hat : (n, 3) array, one row per filtered (valid) frame
    """
    from blindsearch.belief.models import MotionModel
    from blindsearch.belief.reconstruct import ReconstructionParams
    from blindsearch.belief.tracker import BeliefTracker

    cfg = read_triples_config(triples)
    p = ReconstructionParams.from_dict(cfg.get("params", {}), str(triples) + ".config.json")
    # Sizes from a file are checked before the tracker allocates its particles.
    for name, v, lo, hi in (("params.n_particles", p.n_particles, 1, MAX_REPLAY_PARTICLES),
                            ("seed", cfg["seed"], 0, 2**128)):
        if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
            raise BadInput(f"must be a whole number from {lo} to {hi}, got {v!r}",
                           str(triples) + ".config.json", f"field '{name}'")
    if p.filter != "particles":
        raise BadInput(f"the triples were reconstructed with the {p.filter} filter; only "
                       "particle-filter reconstructions are replayed",
                       str(triples) + ".config.json", "field 'params.filter'")
    rng = np.random.default_rng(np.random.SeedSequence(int(cfg["seed"]),
                                                       spawn_key=(int(episode),)))
    valid = frames["valid"].to_numpy(bool) if "valid" in frames else np.ones(len(frames), bool)
    pos = frames[["x", "y", "z"]].to_numpy(float)[valid]
    t = frames["t"].to_numpy(float)[valid]
    fidx = frames["frame_index"].to_numpy(np.int64)[valid] if "frame_index" in frames \
        else np.flatnonzero(valid)
    sens = scene.sensation(pos) if len(pos) else np.zeros((0, 4))
    try:
        tracker = BeliefTracker(
            scene, p.n_particles, rng,
            init=_init(scene, (meta or {}).get("start_region"), p.init),
            motion=MotionModel(p.motion_diffusion, p.motion_fraction),
            bandwidth=p.bandwidth, covariance_floor=p.covariance_floor,
            likelihood_floor=p.likelihood_floor, jitter_cap=p.jitter_cap, n_moves=p.n_moves,
            uniform_fraction=p.uniform_fraction, resample_threshold=p.resample_threshold,
            resampler=p.resampler)
    except ValueError as e:  # settings of the right type the filter refuses (a negative floor)
        raise BadInput(f"settings the filter refuses ({e})", str(triples) + ".config.json",
                       "field 'params'") from None
    n = len(pos)
    keep_parts = max_particles != 0
    sel = decimate_indices(p.n_particles, max_particles)
    every = max(1, int(particles_every))
    x_hat = np.empty((n, 3))
    gw, gm, gc, glen = [], [], [], np.zeros(n, np.int64)
    pp, pw, pf = [], [], []
    from blindsearch.progress import progress

    for i in progress(range(n), total=n, desc=f"belief replay, episode {episode}"):
        # The same sequence of calls as blindsearch.belief.reconstruct.reconstruct_episode.
        if i == 0:
            s = tracker.step(np.zeros(3), sens[0], noise_std=0.0)
        else:
            tracker.dt = float(t[i] - t[i - 1])
            s = tracker.step(pos[i] - pos[i - 1], sens[i])
        x_hat[i] = s.x_hat
        # The mode components only (the outlier components are specks of 0.1 % mass).
        k = s.n_modes
        gw.append(np.asarray(s.weights[:k], float))
        gm.append(np.asarray(s.means[:k], float))
        gc.append(np.asarray(s.covariances[:k], float))
        glen[i] = len(gw[-1])
        if keep_parts and i % every == 0:
            w = np.asarray(tracker.weights, float)[sel]
            pp.append(np.asarray(tracker.particles, np.float32)[sel])
            # float32 halves the memory of a long episode; colours need no more.
            pw.append((w / max(w.sum(), 1e-300)).astype(np.float32))
            pf.append(i)
    mixes = PackedMixtures(fidx, t, glen,
                           np.concatenate(gw) if n else np.zeros(0),
                           np.concatenate(gm) if n else np.zeros((0, 3)),
                           np.concatenate(gc) if n else np.zeros((0, 3, 3)))
    parts = None
    if pf:
        pf_a = np.asarray(pf)
        parts = PackedParticles(fidx[pf_a], t[pf_a], np.full(len(pf), len(sel), np.int64),
                                np.concatenate(pp), np.concatenate(pw))
    return parts, mixes, x_hat
