"""Recordings in, dataset out: ``blindsearch ingest``.

Each input file becomes one episode. For each file, in order:

1. read it by its format: ``.csv`` whose first line starts with ``Format Version`` is a
   Motive export, any other ``.csv`` / ``.parquet`` a plain (t, x, y, z) table, ``.mcap``
   an MCAP recording, ``.c3d`` a C3D file (:mod:`~blindsearch.ingest.motive`,
   :mod:`~blindsearch.ingest.table`, :mod:`~blindsearch.ingest.mcap_io`,
   :mod:`~blindsearch.ingest.c3d_io`);
2. make the capture frame Z-up (``up``: Motive exports default to ``"y"``, C3D files to
   what their ``POINT:Y_SCREEN`` says, the others to ``"z"``);
3. apply the calibration transform (capture frame -> table frame), when given;
4. put it on the dataset's grid of ``fps`` Hz and fill gaps up to ``max_gap`` s
   (:func:`~blindsearch.ingest.track.regularise`).

Episode metadata, highest precedence first: the options (``subject``, ``trial``,
``start_region``), a JSON sidecar ``FILE.meta.json`` next to the file (any keys; ``subject``,
``trial``, ``start_region`` are the known ones, others are kept as extra episode fields),
metadata inside the file (a blindsearch MCAP export carries it), and finally defaults:
``subject`` empty, ``trial`` counting up from 1 per subject in the order given, and
``start_region`` the scene's start region that contains the first valid position (empty
when none does).

Nothing is written until every file has been read and checked; the dataset directory then
appears atomically, with the resolved configuration in ``DATASET/config.json``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from blindsearch.errors import BadInput
from blindsearch.ingest.dataset import EpisodeRecord, write_dataset
from blindsearch.ingest.track import (
    DEFAULT_GRID_TOL,
    DEFAULT_MAX_GAP,
    QUATERNION,
    Track,
    apply_rigid,
    estimate_fps,
    regularise,
    remap_up,
)
from blindsearch.ingest.transform import RigidTransform, load_transform
from blindsearch.scene import Scene

SIDECAR_SUFFIX = ".meta.json"
COLUMN_DOCS = {
    "interpolated": {"dtype": "bool", "unit": "",
                     "description": "position filled by interpolation across a short gap"},
}


def detect_format(path: Path) -> str:
    """``"motive-csv"``, ``"csv"``, ``"parquet"``, ``"mcap"`` or ``"c3d"``, from the name and
    first bytes."""
    suffix = path.suffix.lower()
    if suffix == ".mcap":
        return "mcap"
    if suffix == ".c3d":
        return "c3d"
    if suffix == ".parquet":
        return "parquet"
    if suffix == ".csv":
        try:
            with path.open("rb") as f:
                head = f.read(64).decode("utf-8-sig", "replace")
        except FileNotFoundError:
            raise BadInput("no such file", path) from None
        except IsADirectoryError:
            raise BadInput("is a directory, expected a recording", path) from None
        return "motive-csv" if head.lstrip().startswith("Format Version") else "csv"
    raise BadInput(f"unknown file type {suffix or '(none)'!r} (expected .csv, .parquet, "
                   ".mcap or .c3d)", path)


def read_recording(path: str | Path, body: str | None = None, topic: str | None = None,
                   up: str | None = None) -> Track:
    """Read any supported recording into a Z-up :class:`Track` (steps 1 and 2 above)."""
    path = Path(path)
    fmt = detect_format(path)
    if fmt == "motive-csv":
        from blindsearch.ingest.motive import read_motive_csv

        return read_motive_csv(path, body=body, up=up or "y")
    if fmt == "c3d":
        from blindsearch.ingest.c3d_io import read_c3d

        return read_c3d(path, body=body, up=up)
    if fmt == "mcap":
        from blindsearch.ingest.mcap_io import read_mcap

        track = read_mcap(path, topic=topic)
    else:
        from blindsearch.ingest.table import read_table

        track = read_table(path)
    if up not in (None, "z"):
        track.frames = remap_up(track.frames, up)
    return track


def read_sidecar(path: Path) -> dict[str, Any]:
    """The episode metadata sidecar ``FILE.meta.json`` of ``path`` ({} when there is none)."""
    from blindsearch.inputs import read_json_object

    side = path.with_name(path.name + SIDECAR_SUFFIX)
    if not side.is_file():
        return {}
    return read_json_object(side)


def _check_out(out: Path, marker: str, what: str) -> None:
    """Refuse to replace anything but an empty directory or a previous output of ours."""
    if not out.exists():
        return
    if out.is_dir() and (not any(out.iterdir()) or (out / marker).is_file()):
        return
    raise BadInput(f"exists and is not {what}: refusing to replace it", out, "option --out")


def _start_region(scene: Scene, frames: Any) -> str:
    ok = frames["valid"].to_numpy(dtype=bool)
    if not ok.any():
        return ""
    p = frames.loc[ok, ["x", "y", "z"]].to_numpy(dtype=float)[0]
    for r in scene.start_regions:
        if bool(r.contains(p)[0]):
            return r.name
    return ""


def ingest_files(paths: Sequence[str | Path], out: str | Path,
                 scene: Scene | str | Path | None = None,
                 transform: RigidTransform | str | Path | None = None, *,
                 body: str | None = None, topic: str | None = None, fps: float | None = None,
                 max_gap: float = DEFAULT_MAX_GAP, up: str | None = None,
                 subject: str | None = None, trial: int | None = None,
                 start_region: str | None = None, grid_tol: float = DEFAULT_GRID_TOL) -> Path:
    """Read recordings, one episode each, and write them as a dataset at ``out``.

    Parameters
    ----------
    paths : sequence of path
        Motive CSV, plain CSV / Parquet, MCAP or C3D files (see the module docstring).
    out : path
        The dataset directory. An existing one is replaced (atomically); any other
        existing non-empty directory or file is refused.
    scene : Scene or path, optional
        The map (default :meth:`Scene.default`).
    transform : RigidTransform or path, optional
        Capture frame -> table frame (TOML sidecar, see :mod:`~blindsearch.ingest.transform`).
    body, topic : str, optional
        Motive body, C3D point or segment / MCAP topic to read (defaults: the only one).
    fps : float, optional
        Dataset frame rate. Default: the recordings' own rate, when they all agree.
    max_gap : float
        Longest gap (s) filled by interpolation; 0 fills none.
    up : {"y", "z"}, optional
        Up axis of the capture frame (default: "y" for Motive exports, the file's own for
        C3D, "z" otherwise).
    subject, trial, start_region : optional
        Episode metadata for every file (``trial`` is that of the first file, counting up).
    grid_tol : float
        Sample-time tolerance (in periods) for keeping a recording's own timestamps.

    Returns
    -------
    Path
        ``out``.
    """
    paths = [Path(p) for p in paths]
    out = Path(out)
    if not paths:
        raise BadInput("no input files")
    if up not in (None, "y", "z"):
        raise BadInput(f"unknown up axis {up!r} (use y or z)", where="option --up")
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise BadInput(f"must be a positive number, got {fps}", where="option --fps")
    if not (np.isfinite(max_gap) and max_gap >= 0):
        raise BadInput(f"must be >= 0 seconds, got {max_gap}", where="option --max-gap")
    _check_out(out, "meta/info.json", "a blindsearch dataset")
    scene_source = "default"
    if scene is None:
        scene = Scene.default()
    elif not isinstance(scene, Scene):
        scene_source = str(scene)
        scene = Scene.load(scene)
    transform_source = None
    if transform is not None and not isinstance(transform, RigidTransform):
        transform_source = str(transform)
        transform = load_transform(transform)
    if start_region is not None:
        scene.start_region(start_region)  # BadInput when unknown

    tracks: list[Track] = []
    for p in paths:
        track = read_recording(p, body=body, topic=topic, up=up)
        if transform is not None:
            track.frames = apply_rigid(track.frames, transform.R, transform.t)
        tracks.append(track)

    if fps is None:
        rates = []
        for tr in tracks:
            r = tr.fps or estimate_fps(tr.frames["t"].to_numpy())
            if r is None:
                raise BadInput("cannot tell the frame rate (fewer than 2 samples): give --fps",
                               tr.source)
            rates.append(r)
        if max(rates) - min(rates) > 1e-6 * max(rates):
            detail = ", ".join(f"{Path(tr.source).name} {r:g} Hz"
                               for tr, r in zip(tracks, rates, strict=True))
            raise BadInput(f"recordings have different frame rates ({detail}): choose one",
                           where="option --fps")
        fps = float(rates[0])

    with_q = all(tr.has_orientation for tr in tracks)
    episodes: list[EpisodeRecord] = []
    trials: dict[str, int] = {}
    extra_cols = None
    for i, tr in enumerate(tracks):
        frames = regularise(tr, fps, max_gap=max_gap, grid_tol=grid_tol)
        if not with_q:
            frames = frames.drop(columns=[c for c in QUATERNION if c in frames])
        extras = [c for c in frames.columns if c not in ("t", "x", "y", "z", "valid",
                                                         "interpolated", *QUATERNION)]
        if extra_cols is None:
            extra_cols = extras
        elif extras != extra_cols:
            raise BadInput(f"extra columns {extras} differ from the first file's {extra_cols}",
                           tr.source)
        src = Path(tr.source)
        meta: dict[str, Any] = {}
        meta.update({k: v for k, v in tr.meta.items()
                     if isinstance(v, str | int | float | bool)})
        side = read_sidecar(src)
        for k, v in side.items():
            if not isinstance(v, str | int | float | bool):
                raise BadInput("episode fields must be strings, numbers or booleans",
                               src.with_name(src.name + SIDECAR_SUFFIX), f"field '{k}'")
        meta.update(side)
        for reserved in ("episode_index", "length", "duration", "data_file", "row_group"):
            meta.pop(reserved, None)
        if subject is not None:
            meta["subject"] = subject
        meta["subject"] = str(meta.get("subject", ""))
        if trial is not None:
            meta["trial"] = trial + i
        if "trial" in meta:
            try:
                meta["trial"] = int(meta["trial"])
            except (TypeError, ValueError, OverflowError):
                raise BadInput(f"trial must be an integer, got {meta['trial']!r}",
                               src.with_name(src.name + SIDECAR_SUFFIX), "field 'trial'") from None
        else:
            meta["trial"] = trials.get(meta["subject"], 0) + 1
        trials[meta["subject"]] = max(trials.get(meta["subject"], 0), meta["trial"])
        if start_region is not None:
            meta["start_region"] = start_region
        if meta.get("start_region"):
            try:
                scene.start_region(str(meta["start_region"]))
            except BadInput as e:
                raise BadInput(e.message, src, "field 'start_region'") from None
        else:
            meta["start_region"] = _start_region(scene, frames)
        meta["source_file"] = str(src)
        meta["source_format"] = str(tr.info.get("format", ""))
        meta["source_channel"] = str(tr.info.get("body", tr.info.get("topic", "")))
        meta["start_time"] = float(tr.start_time)
        episodes.append(EpisodeRecord(frames, meta))

    config = {
        "command": "ingest",
        "inputs": [str(p) for p in paths],
        "out": str(out),
        "scene": scene_source,
        "transform": transform_source,
        "transform_matrix": None if transform is None else transform.matrix.tolist(),
        "body": body, "topic": topic, "fps": fps, "max_gap": max_gap, "up": up,
        "subject": subject, "trial": trial, "start_region": start_region,
        "grid_tol": grid_tol,
    }
    from blindsearch.outputs import to_jsonable
    from blindsearch.provenance import stamp

    config_text = json.dumps(to_jsonable(stamp(config)),
                             indent=2) + "\n"
    return write_dataset(out, episodes, fps=fps, scene=scene,
                         extra_info={"ingest": config}, column_docs=COLUMN_DOCS,
                         extra_files={"config.json": config_text})
