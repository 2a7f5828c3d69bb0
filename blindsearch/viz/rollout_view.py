"""The rollout view: a closed-loop run of the arm, the paper's Figures 8 and 9.

Reads a rollout directory (``DIR/run_000/trajectory.parquet``, ``summary.json``,
optionally ``particles.npz``; ``DIR/config.json``) or one run directory. Entity paths (all
time-varying ones on the ``frame`` (control step) and ``time`` (seconds) timelines):

=============================  ===========================================================
``world/scene/*``              the map (static)
``world/runs``                 every run's tip path (static; green reached, red not)
``world/trajectory``           this run's true tip path (static, white)
``world/belief_path``          this run's believed positions x̂ (static, blue points)
``world/tip``                  the true fingertip, the paper's white ball
``world/belief/x_hat``         the believed position, the blue ball
``world/belief/error``         segment x̂ -> tip
``world/belief/particles``     recorded particles, coloured by weight
``world/policy/modes``         the policy's active modes (weight >= ``min_weight``) as
                               arrows from x̂, coloured by weight (viridis, 0 to 1)
``world/policy/command``       the commanded velocity, from the tip
``world/arm/<body>``           the WAM's link poses (forward kinematics of q), with geoms
``world/events/teleport``      where the tip was and where it was moved (Figure 9)
``plots/belief/entropy/*``     U, H_lower (+ ``teleport`` marker on the U curve)
``plots/belief/error/*``       |x̂ - x|, sigma_max
``plots/contact/force``        contact force (N)
``plots/sensation/<feature>``  the fingertip's sensation
``plots/policy/speed``         commanded speed
``log/events``                 teleport, re-initialisations, goal reached
=============================  ===========================================================

Mode directions are not stored in the trajectory (only their weights, ``mode_weights``):
they are the policy mixture's conditional means at (x̂, U), recomputed from the model
(``--model``, or the copy ``blindsearch rollout`` keeps in ``DIR/model``, which its
``config.json`` names as ``model_relative``). Without a model only the commanded velocity
is drawn.

What the directory's own files name is not trusted: a path read from ``config.json``
(``model_relative``, ``model``, a ``scene`` path) is followed only when it resolves inside
the rollout directory (``blindsearch rollout`` keeps a copy of its model there, in
``model/``); one that leads outside is refused with :class:`~blindsearch.errors.BadInput`
(pass the model explicitly instead). Runs, trajectories, summaries and particle files that
are links to outside the directory are refused too. Sizes are checked before reading: a
trajectory of at most :data:`MAX_TRAJECTORY_ROWS` rows (from the Parquet footer), JSON files
of at most :data:`MAX_JSON_BYTES`, particle arrays of at most :data:`MAX_PARTICLES_BYTES` in
all (from their ``.npy`` headers, object arrays refused).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from blindsearch.control.recorder import TRAJECTORY_COLUMNS
from blindsearch.errors import BadInput
from blindsearch.inputs import lies_inside, read_json_object
from blindsearch.scene import FEATURES, Scene
from blindsearch.viz.dataset_view import (
    log_particles,
    log_points_track,
    log_scalars,
)
from blindsearch.viz.recording import time_indexes
from blindsearch.viz.scene import BELIEF_RGB, TRUE_RGB, log_scene, log_sensation_styles
from blindsearch.viz.shapes import PackedParticles, decimate_indices

MODE_ARROW_LENGTH = 0.04
COMMAND_SCALE = 0.5  # arrow length per m/s of commanded velocity (s)
#: Limits on what a rollout directory's files may claim (see the module docstring).
MAX_TRAJECTORY_ROWS = 10_000_000
MAX_PARTICLES_BYTES = 2 * 2**30


@dataclass
class RolloutRun:
    """One run of a rollout directory, as stored."""

    name: str
    path: Path
    trajectory: pd.DataFrame
    summary: dict[str, Any]
    particles: dict[str, np.ndarray] | None


def is_rollout_dir(path: str | Path) -> bool:
    """A rollout directory (``run_*/trajectory.parquet``) or a single run directory."""
    p = Path(path)
    return (p / "trajectory.parquet").is_file() or any(p.glob("run_*/trajectory.parquet"))


def read_rollouts(path: str | Path, load_particles: bool = True
                  ) -> tuple[list[RolloutRun], dict[str, Any]]:
    """The runs of the rollout directory at ``path`` (sorted by name) and its config."""
    p = Path(path)
    if not p.is_dir():
        raise BadInput("not a rollout directory", p)
    run_dirs = [p] if (p / "trajectory.parquet").is_file() else \
        sorted(d.parent for d in p.glob("run_*/trajectory.parquet"))
    if not run_dirs:
        raise BadInput("not a rollout directory (no run_*/trajectory.parquet)", p)
    cfg_path = _config_path(p)
    if cfg_path.is_file():
        _check_inside(cfg_path, cfg_path.parent)
    config = read_json_object(cfg_path) if cfg_path.is_file() else {}
    runs = []
    for d in run_dirs:
        tp = d / "trajectory.parquet"
        for f in (d, tp, d / "summary.json", d / "particles.npz"):
            _check_inside(f, p)
        try:
            n_rows = pq.read_metadata(tp).num_rows
        except Exception as e:  # noqa: BLE001 - any unreadable file is bad input
            raise BadInput(f"cannot read trajectory ({e})", tp) from None
        if n_rows > MAX_TRAJECTORY_ROWS:
            raise BadInput(f"{n_rows} rows, more than the {MAX_TRAJECTORY_ROWS} allowed", tp)
        try:
            table = pq.read_table(tp)
            table.validate(full=True)  # text that is not UTF-8 fails here, not later
            traj = table.to_pandas()
        except Exception as e:  # noqa: BLE001 - any unreadable file is bad input
            raise BadInput(f"cannot read trajectory ({e})", tp) from None
        missing = [c for c in ("t", "x", "y", "z") if c not in traj]
        if missing:
            raise BadInput(f"missing columns {missing}", tp)
        if traj.empty:
            raise BadInput("no rows (an empty trajectory)", tp)
        for c in traj.columns:
            # The columns a rollout writes are numbers but 'mode' (text) and
            # 'mode_weights' (lists); any extra column is the user's and not looked at.
            if c not in TRAJECTORY_COLUMNS or c in ("mode", "mode_weights"):
                continue
            if not (
                    pd.api.types.is_numeric_dtype(traj[c]) or pd.api.types.is_bool_dtype(traj[c])):
                raise BadInput(f"must be numbers, got {traj[c].dtype}", tp, f"column '{c}'")
        summary = read_json_object(d / "summary.json") if (d / "summary.json").is_file() \
            else {}
        parts = None
        pp = d / "particles.npz"
        if load_particles and pp.is_file():
            _check_particles_headers(pp)
            try:
                with np.load(pp, allow_pickle=False) as z:
                    parts = {k: z[k] for k in z.files}
            except Exception as e:  # noqa: BLE001
                raise BadInput(f"cannot read particles ({e})", pp) from None
            for k in ("t", "particles"):
                if k not in parts:
                    raise BadInput(f"missing array '{k}'", pp)
        runs.append(RolloutRun(d.name, d, traj, summary, parts))
    return runs, config


def _config_path(p: Path) -> Path:
    """The rollout's ``config.json``: in ``p``, or beside it when ``p`` is one run."""
    return (p / "config.json") if (p / "config.json").is_file() else (p.parent / "config.json")


def _check_inside(path: Path, root: Path, source: Path | None = None,
                  field: str | None = None) -> None:
    """BadInput unless ``path`` (links followed) lies inside the directory ``root``.

    ``source`` and ``field``: the file and the field that named ``path``, for the message.
    """
    if lies_inside(path, root):
        return
    if source is None:
        raise BadInput(f"a link to outside the rollout directory {str(root)!r}", path)
    raise BadInput(f"{str(path)!r} is outside the rollout directory (paths read from its "
                   "files are only followed inside it; give the file explicitly, e.g. "
                   "--model)", source, f"field '{field}'")


def _check_particles_headers(pp: Path) -> None:
    """The particle arrays' dtypes and sizes from their ``.npy`` headers, before reading."""
    from blindsearch.models.files import npz_array_headers

    total = 0
    for k, (shape, dtype) in npz_array_headers(pp, pp).items():
        if dtype.hasobject:
            raise BadInput("object arrays are not allowed", pp, f"field '{k}'")
        total += int(np.prod(shape, dtype=object)) * dtype.itemsize
        if total > MAX_PARTICLES_BYTES:
            raise BadInput(f"the arrays claim more than the {MAX_PARTICLES_BYTES} bytes "
                           "allowed", pp, f"field '{k}'")


@dataclass(frozen=True)
class ModeArrows:
    """Per-step policy modes: ``origins``/``vectors`` (M, 3), ``weights`` (M,), ``lengths`` (n,)."""

    origins: np.ndarray
    vectors: np.ndarray
    weights: np.ndarray
    lengths: np.ndarray


@dataclass(frozen=True)
class RolloutData:
    """What the rollout view shows of one run: plain arrays shared by Rerun and the PNG."""

    name: str
    scene: Scene
    frames: np.ndarray
    t: np.ndarray
    tip: np.ndarray
    x_hat: np.ndarray
    columns: dict[str, np.ndarray]
    sensation: np.ndarray | None
    command: np.ndarray | None
    q: np.ndarray | None
    teleport_frames: np.ndarray
    reached: bool
    summary: dict[str, Any]
    modes: ModeArrows | None = None
    particles: PackedParticles | None = None
    overview: list[tuple[np.ndarray, bool]] = field(default_factory=list)
    probe_length: float = 0.15


def _stack_weights(col: pd.Series) -> list[np.ndarray]:
    return [np.asarray(w if w is not None else [], dtype=float) for w in col]


def policy_modes(model: Any, x_hat: np.ndarray, u_scaled: np.ndarray,
                 weights: list[np.ndarray] | None, min_weight: float = 0.05
                 ) -> ModeArrows:
    """The active modes at each step: the policy mixture conditioned on (x̂, U).

    ``weights``: the controller's logged component weights per step (direction-consistent
    reweighting included); where a step has none, or not K of them, the conditional
    weights are used. Modes below ``min_weight`` are dropped.
    """
    gmm = model.gmm
    K = gmm.n_components
    n = len(x_hat)
    X = np.column_stack([x_hat, u_scaled])
    ok = np.all(np.isfinite(X), axis=1)
    W = np.zeros((n, K))
    D = np.zeros((n, K, 3))
    if ok.any():
        w, m = gmm.conditioner((3, 4, 5, 6)).evaluate(X[ok])
        W[ok], D[ok] = w, m
    if weights is not None:
        for i, wi in enumerate(weights):
            if len(wi) == K and np.all(np.isfinite(wi)):
                W[i] = wi
    W[~ok] = 0.0
    norm = np.linalg.norm(D, axis=2, keepdims=True)
    D = np.divide(D, norm, out=np.zeros_like(D), where=norm > 1e-12)
    keep = W >= min_weight
    si, ki = np.nonzero(keep)
    return ModeArrows(x_hat[si], MODE_ARROW_LENGTH * D[si, ki], W[si, ki],
                      keep.sum(axis=1).astype(np.int64))


def _particles(run: RolloutRun, t: np.ndarray, frames: np.ndarray, every: int,
               max_particles: int | None) -> PackedParticles | None:
    p = run.particles
    if p is None or len(p["t"]) == 0 or max_particles == 0:
        return None
    pt = np.asarray(p["t"], float)
    X = np.asarray(p["particles"])
    W = np.asarray(p["weights"]) if "weights" in p else np.full(X.shape[:2], 1.0 / X.shape[1])
    sel = np.arange(0, len(pt), max(1, int(every)))
    idx = decimate_indices(X.shape[1], max_particles)
    # The step each recorded cloud belongs to: the trajectory row with the same time.
    row = np.clip(np.searchsorted(t, pt[sel] - 1e-9), 0, len(t) - 1)
    pos = np.ascontiguousarray(X[sel][:, idx], dtype=np.float32).reshape(-1, 3)
    w = np.asarray(W[sel][:, idx], float)
    w = w / np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
    return PackedParticles(frames[row], t[row], np.full(len(sel), len(idx), np.int64),
                           pos, w.reshape(-1))


def rollout_data(run: RolloutRun, scene: Scene, *, model: Any = None,
                 particles_every: int = 1, max_particles: int | None = 1000,
                 min_weight: float = 0.05, others: list[RolloutRun] | None = None,
                 probe_length: float = 0.15) -> RolloutData:
    """The :class:`RolloutData` of ``run`` (see :func:`record_rollout` for the options)."""
    tr = run.trajectory
    n = len(tr)
    frames = np.arange(n, dtype=np.int64)
    t = tr["t"].to_numpy(float)
    tip = tr[["x", "y", "z"]].to_numpy(float)
    x_hat = tr[["bx", "by", "bz"]].to_numpy(float) if {"bx", "by", "bz"} <= set(tr) \
        else np.full((n, 3), np.nan)
    cols = {c: tr[c].to_numpy(float) for c in
            ("U", "H_lower", "sigma_max", "err", "ess", "contact_force", "speed", "u_scaled")
            if c in tr}
    for c in ("reinit", "goal_touched"):
        if c in tr:
            cols[c] = tr[c].to_numpy(bool)
    sens_cols = [f"s_{f}" for f in FEATURES]
    sens = tr[sens_cols].to_numpy(float) if set(sens_cols) <= set(tr) else None
    cmd = tr[["vx", "vy", "vz"]].to_numpy(float) if {"vx", "vy", "vz"} <= set(tr) else None
    qc = [f"q{i}" for i in range(7)]
    q = tr[qc].to_numpy(float) if set(qc) <= set(tr) else None
    if q is not None and not np.all(np.isfinite(q)):
        q = None  # the point probe has no joints
    tel = np.flatnonzero(tr["teleported"].to_numpy(bool)) if "teleported" in tr else \
        np.zeros(0, np.int64)
    reached = bool(run.summary.get("reached", bool(cols.get("goal_touched", [False])[-1])
                                   if "goal_touched" in cols else False))
    modes = None
    if model is not None and np.isfinite(x_hat).any():
        u = cols.get("u_scaled")
        if u is None or not np.isfinite(u).any():
            raw = tr[model.u_feature].to_numpy(float) if model.u_feature in tr else cols["U"]
            u = np.asarray(model.scale_u(raw), float)
        weights = _stack_weights(tr["mode_weights"]) if "mode_weights" in tr else None
        modes = policy_modes(model, x_hat, u, weights, min_weight)
    overview = [(r.trajectory[["x", "y", "z"]].to_numpy(float),
                 bool(r.summary.get("reached", False))) for r in (others or [run])]
    return RolloutData(run.name, scene, frames, t, tip, x_hat, cols, sens, cmd, q, tel,
                       reached, run.summary, modes,
                       _particles(run, t, frames, particles_every, max_particles), overview,
                       probe_length)


def log_rollout(rec: Any, data: RolloutData) -> None:
    """Log the rollout view of one run (see the module docstring)."""
    import rerun as rr

    from blindsearch.viz.scene import weight_colors

    log_scene(rec, data.scene)
    fr, t = data.frames, data.t
    if data.overview:
        rec.log("world/runs", rr.LineStrips3D(
            [p for p, _ in data.overview],
            colors=[(60, 200, 90, 120) if ok else (220, 60, 60, 120) for _, ok in data.overview],
            radii=0.0007), static=True)
    rec.log("world/trajectory", rr.LineStrips3D([data.tip[np.all(np.isfinite(data.tip), 1)]],
                                                radii=0.0012, colors=[TRUE_RGB]), static=True)
    okb = np.all(np.isfinite(data.x_hat), axis=1)
    if okb.any():
        # Points, not a line: x̂ jumps between belief modes, and a line across the jumps
        # would draw paths nobody travelled.
        rec.log("world/belief_path", rr.Points3D(data.x_hat[okb], radii=0.0015,
                                                 colors=[(*BELIEF_RGB, 110)]), static=True)
    log_points_track(rec, "world/tip", fr, t, data.tip, TRUE_RGB, 0.008)
    if okb.any():
        log_points_track(rec, "world/belief/x_hat", fr, t, data.x_hat, BELIEF_RGB, 0.008)
        ok = okb & np.all(np.isfinite(data.tip), axis=1)
        rec.log("world/belief/error", rr.LineStrips3D.from_fields(radii=0.001,
                                                                 colors=[(250, 200, 60)]),
                static=True)
        rec.send_columns("world/belief/error", indexes=time_indexes(fr[ok], t[ok]),
                         columns=rr.LineStrips3D.columns(
                             strips=np.stack([data.x_hat[ok], data.tip[ok]], axis=1)
                         ).partition(np.ones(int(ok.sum()), np.int64)))
    if data.particles is not None:
        log_particles(rec, "world/belief/particles", data.particles)
    if data.modes is not None:
        m = data.modes
        colors = weight_colors(np.append(m.weights, 1.0))[:-1]
        rec.log("world/policy/modes", rr.Arrows3D.from_fields(radii=0.0012), static=True)
        rec.send_columns("world/policy/modes", indexes=time_indexes(fr, t),
                         columns=rr.Arrows3D.columns(origins=m.origins, vectors=m.vectors,
                                                     colors=colors).partition(m.lengths))
        log_scalars(rec, "plots/policy/active_modes", fr, t, m.lengths.astype(float),
                    (200, 200, 60), "active modes")
    if data.command is not None:
        rec.log("world/policy/command", rr.Arrows3D.from_fields(radii=0.0015,
                                                               colors=[(255, 255, 255)]),
                static=True)
        okc = np.all(np.isfinite(data.command), axis=1) & np.all(np.isfinite(data.tip), axis=1)
        rec.send_columns("world/policy/command", indexes=time_indexes(fr[okc], t[okc]),
                         columns=rr.Arrows3D.columns(origins=data.tip[okc],
                                                     vectors=COMMAND_SCALE * data.command[okc]
                                                     ).partition(np.ones(int(okc.sum()),
                                                                         np.int64)))
    if data.q is not None:
        from blindsearch.viz.arm import ArmKinematics

        arm = ArmKinematics(data.scene, data.probe_length)
        arm.log_geometry(rec)
        arm.log_motion(rec, fr, t, data.q)
    c = data.columns
    if "U" in c:
        log_scalars(rec, "plots/belief/entropy/U", fr, t, c["U"], BELIEF_RGB, "U")
    if "H_lower" in c:
        log_scalars(rec, "plots/belief/entropy/H_lower", fr, t, c["H_lower"], (140, 170, 240),
                    "H_lower")
    if "err" in c:
        log_scalars(rec, "plots/belief/error/err", fr, t, c["err"], (250, 200, 60), "|x̂ - x|")
    if "sigma_max" in c:
        log_scalars(rec, "plots/belief/error/sigma_max", fr, t, c["sigma_max"], BELIEF_RGB,
                    "sigma_max")
    if "contact_force" in c:
        log_scalars(rec, "plots/contact/force", fr, t, c["contact_force"], (230, 120, 40),
                    "contact force")
    if "speed" in c:
        log_scalars(rec, "plots/policy/speed", fr, t, c["speed"], (230, 230, 230), "speed")
    if data.sensation is not None:
        log_sensation_styles(rec, "plots/sensation")
        for j, f in enumerate(FEATURES):
            log_scalars(rec, f"plots/sensation/{f}", fr, t, data.sensation[:, j])
    _log_events(rec, data)


def _log_events(rec: Any, data: RolloutData) -> None:
    import rerun as rr

    fr, t = data.frames, data.t
    texts, at = [], []
    for k in data.teleport_frames:
        k = int(k)
        after = data.tip[min(k + 1, len(data.tip) - 1)]
        before = data.tip[k]
        texts.append(f"teleport: the true tip was moved from {np.round(before, 3).tolist()} "
                     f"to {np.round(after, 3).tolist()} (the filter was not told)")
        at.append(k)
        rec.set_time("frame", sequence=int(fr[k]))
        rec.set_time("time", duration=float(t[k]))
        rec.log("world/events/teleport",
                rr.Arrows3D(origins=[before], vectors=[after - before], radii=0.002,
                            colors=[(255, 60, 200)], labels=["teleport"]))
        if "U" in data.columns and np.isfinite(data.columns["U"][k]):
            rec.log("plots/belief/entropy/teleport", rr.SeriesPoints(
                colors=[(255, 60, 200)], names=["teleport"], markers=["cross"],
                marker_sizes=[6.0]), static=True)
            rec.log("plots/belief/entropy/teleport", rr.Scalars(data.columns["U"][k]))
    if "reinit" in data.columns:
        for k in np.flatnonzero(data.columns["reinit"]):
            texts.append("belief re-initialised (all particles died)")
            at.append(int(k))
    if data.reached:
        texts.append("goal reached")
        at.append(len(fr) - 1)
    if texts:
        order = np.argsort(at, kind="stable")
        at_a = np.asarray(at)[order]
        levels = ["WARN" if texts[i].startswith(("teleport", "belief")) else "INFO"
                  for i in order]
        rec.send_columns("log/events", indexes=time_indexes(fr[at_a], t[at_a]),
                         columns=rr.TextLog.columns(text=[texts[i] for i in order],
                                                    level=levels))


def _model_from_config(config: dict[str, Any], base: Path, cfg_path: Path) -> Any:
    """The model ``config.json`` names, relative to its directory ``base`` and inside it.

    ``model_relative`` first (``blindsearch rollout`` keeps a copy of the model in
    ``base/model``), then ``model``. A path that does not exist is passed over (no modes
    drawn, as before); one that exists outside ``base`` is refused.
    """
    for key in ("model_relative", "model"):
        ref = config.get(key)
        if not isinstance(ref, str) or not ref or "\0" in ref:
            continue
        cand = base / ref  # an absolute path stays absolute, and is then outside
        if cand.exists():
            _check_inside(cand, base, cfg_path, key)
            return _load_model(cand)
    return None


def _load_model(path: str | Path) -> Any:
    try:
        from blindsearch.models import load
    except ImportError:
        from blindsearch.models.files import load
    return load(path)


def _scene_from_config(config: dict[str, Any], scene: Scene | None, cfg_path: Path) -> Scene:
    if scene is not None:
        return scene
    s = config.get("scene")
    if isinstance(s, dict) and "table" in s:
        return Scene.from_dict(s, source=str(cfg_path))
    if isinstance(s, str) and s and "\0" not in s and (cfg_path.parent / s).is_file():
        _check_inside(cfg_path.parent / s, cfg_path.parent, cfg_path, "scene")
        return Scene.load(cfg_path.parent / s)
    return Scene.default()


def record_rollout(rollout_dir: str | Path, out: str | Path, *, run: int = 0,
                   model: Any = None, scene: Scene | None = None, particles_every: int = 1,
                   max_particles: int | None = 1000, min_weight: float = 0.05,
                   spawn: bool = False, png: str | Path | None = None) -> Path:
    """Write the rollout view of run ``run`` of ``rollout_dir`` to ``out`` (.rrd).

    Parameters
    ----------
    rollout_dir : path
        A rollout directory (:mod:`blindsearch.control.rollout`) or one of its run directories.
    run : int
        Which run is animated (all runs' paths are drawn as a static overview).
    model : PolicyModel or path, optional
        The policy model, for the modes' directions; default the ``model_relative`` (else
        ``model``) of the rollout's ``config.json`` when that path exists, which must then
        be inside the rollout directory (:class:`BadInput` otherwise).
    scene : Scene, optional
        Default: the rollout config's ``scene``, else :meth:`Scene.default`.
    particles_every, max_particles : int
        Decimation: every K-th recorded particle cloud, at most M particles each.
    min_weight : float
        Modes lighter than this are not drawn.
    png : path, optional
        Also write the headless render of the same data.
    """
    from blindsearch.viz.blueprints import rollout_blueprint
    from blindsearch.viz.recording import open_recording

    runs, config = read_rollouts(rollout_dir)
    if not 0 <= run < len(runs):
        raise BadInput(f"run {run} out of range (the directory has {len(runs)})", rollout_dir,
                       "--episode")
    cfg_path = _config_path(Path(rollout_dir))
    if model is None:
        model = _model_from_config(config, cfg_path.parent, cfg_path)
    elif isinstance(model, str | Path):
        model = _load_model(model)
    scene = _scene_from_config(config, scene, cfg_path)
    probe = config.get("probe_length", (config.get("arm_params") or {}).get("probe_length"))
    data = rollout_data(runs[run], scene, model=model, particles_every=particles_every,
                        max_particles=max_particles, min_weight=min_weight, others=runs,
                        probe_length=float(probe) if isinstance(probe, int | float) else 0.15)
    with open_recording("blindsearch-rollout", out, rollout_blueprint(), spawn=spawn) as rec:
        log_rollout(rec, data)
    if png is not None:
        from blindsearch.viz.render import render_rollout

        render_rollout(data, png)
    return Path(out)
