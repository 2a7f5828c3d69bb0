"""C3D motion capture files (Vicon, Qualisys, Motion Analysis, ...): reader and writer.

Read with the ``c3d`` package (py-c3d: pure Python on numpy; reads and writes). Chosen over
``ezc3d``: on 100 randomly damaged files (truncated, or with a few bytes overwritten)
``c3d`` read or raised on every one, where ``ezc3d`` 1.7.2 hung on 6 and crashed the
interpreter on 8; neither can be turned into a clean error (``benchmarks/RESULTS.md``
at e6f6009, "C3D readers").

What is read:

* the points (``POINT:LABELS``, continued in ``LABELS2``, ``LABELS3`` ... past 255
  points) at ``POINT:RATE`` (stored as float32: read back to 7 significant digits, so
  59.94 Hz stays 59.94), in ``POINT:UNITS`` (mm, cm or m; anything else is refused), as
  floats or as scaled integers (``POINT:SCALE``);
* the body: a point by its label, or a **segment**, the centroid of the markers labelled
  ``NAME:...`` (Vicon's ``Subject:Marker`` naming), which moves like a rigid body; valid
  where all its markers are. Without ``body`` the file must hold one point;
* occlusions: a sample with a negative residual is invalid (C3D's convention); the
  dataset's gap policy (:func:`blindsearch.ingest.track.regularise`, as for Motive) fills
  short gaps and leaves long ones invalid;
* the up axis from ``POINT:Y_SCREEN`` (``+Y``: Y-up, remapped to Z-up; ``+Z`` or absent:
  Z-up, C3D's usual frame); any other value is refused unless ``up`` is given, which
  overrides the file;
* time: frame ``k`` is at ``(k - first) / rate`` with ``first`` the first frame
  (``TRIAL:ACTUAL_START_FIELD``, two 16-bit words, else the header's), and the first
  frame's time on the file's clock, ``start_time``, is ``(first - 1) / rate``, or the
  exact ``BLINDSEARCH:START_TIME`` of a blindsearch export. Fewer frames than the file's
  frame range is a truncated file.

:func:`write_c3d` writes one point per episode (mm, floats) from frame 1, invalid samples
with residual -1, and the episode's start time in ``BLINDSEARCH:START_TIME`` (a frame
number cannot hold a clock time such as a recording's Unix stamp); orientations have no
place in C3D points and are not written.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from blindsearch.errors import BadInput
from blindsearch.ingest.track import Track, remap_up, z_up_to
from blindsearch.outputs import atomic_path

UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


def _string(reader: Any, key: str) -> str | None:
    p = reader.get(key)
    if p is None:
        return None
    try:
        return p.string_value.strip()
    except (ValueError, UnicodeDecodeError, IndexError):
        return None


def read_c3d(path: str | Path, body: str | None = None, up: str | None = None) -> Track:
    """Read one body's trajectory from a C3D file (see the module docstring).

    Parameters
    ----------
    path : path
        The ``.c3d`` file.
    body : str, optional
        A point label, or a segment name (the markers labelled ``NAME:...``). Default: the
        only point.
    up : {"y", "z"}, optional
        The file's up axis (default: from ``POINT:Y_SCREEN``, else ``"z"``).

    Returns
    -------
    Track
        Metres, Z-up capture frame, ``t`` from the first frame.
    """
    import c3d

    path = Path(path)
    try:
        handle = path.open("rb")
    except FileNotFoundError:
        raise BadInput("no such file", path) from None
    with handle, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no analog data" and the like
        try:
            reader = c3d.Reader(handle)
            labels = _labels(reader)
            rate = float(f"{float(reader.point_rate):.7g}")
            first, last = _frame_range(reader)
            frames = [p[:, :4].astype(np.float64) for _, p, _ in reader.read_frames()]
        except Exception as e:  # a damaged file: struct.error, ValueError, AssertionError...
            why = str(e).splitlines()[0] if str(e) else "damaged"
            raise BadInput(f"not a readable C3D file ({type(e).__name__}: {why})", path) \
                from None
        units = _string(reader, "POINT:UNITS")
        y_screen = _string(reader, "POINT:Y_SCREEN")
        stamp = _string(reader, "BLINDSEARCH:START_TIME")
    n = last - first + 1
    if not frames or n < 1:
        raise BadInput("no frames (truncated?)", path, "data section")
    if len(frames) < n:
        raise BadInput(f"truncated: the file's frames are {first} to {last}, it holds "
                       f"{len(frames)}", path, f"data section, frame {first + len(frames)}")
    frames = frames[:n]
    if not (np.isfinite(rate) and rate > 0):
        raise BadInput(f"the point rate must be positive, got {rate}", path, "POINT:RATE")
    if units is None or units.lower() not in UNITS:
        raise BadInput(f"unknown length unit {units!r} (mm, cm or m)", path, "POINT:UNITS")
    if len(labels) < frames[0].shape[0]:
        raise BadInput(f"{len(labels)} labels for {frames[0].shape[0]} points", path,
                       "POINT:LABELS")
    labels = labels[:frames[0].shape[0]]
    if up is None:
        if y_screen not in (None, "", "+Y", "+Z"):
            raise BadInput(f"up axis {y_screen!r} not understood (+Y or +Z): give --up", path,
                           "POINT:Y_SCREEN")
        up = "y" if y_screen == "+Y" else "z"
    try:
        start_time = float(stamp) if stamp else (first - 1) / rate
    except ValueError:
        raise BadInput(f"not a number: {stamp!r}", path, "BLINDSEARCH:START_TIME") from None
    index, name, kind = _choose(labels, body, path)
    data = np.stack(frames)  # (n, points, 4): x, y, z, residual
    sel = data[:, index, :]
    valid = np.all((sel[:, :, 3] >= 0) & np.all(np.isfinite(sel[:, :, :3]), axis=2), axis=1)
    pos = sel[:, :, :3].mean(axis=1) * UNITS[units.lower()]
    pos[~valid] = np.nan
    out = pd.DataFrame({"t": np.arange(n) / rate, "x": pos[:, 0], "y": pos[:, 1],
                        "z": pos[:, 2], "valid": valid})
    out = remap_up(out, up)
    return Track(frames=out, source=str(path), fps=rate, n_frames=n, start_time=start_time,
                 meta={},
                 info={"format": "c3d", "body": name, "body_type": kind, "units": units,
                       "up": up, "markers": [labels[i] for i in index]})


def _labels(reader: Any) -> list[str]:
    """``POINT:LABELS`` and its continuations ``LABELS2``, ``LABELS3``, ... (255 a group)."""
    out = [str(s).strip() for s in reader.get("POINT:LABELS").string_array]
    k = 2
    while (more := reader.get(f"POINT:LABELS{k}")) is not None:
        out += [str(s).strip() for s in more.string_array]
        k += 1
    return out


def _frame_range(reader: Any) -> tuple[int, int]:
    """The first and last frame numbers. ``TRIAL:ACTUAL_START_FIELD`` is two 16-bit words,
    low first (the ``c3d`` package weighs the high word by 65535, not 65536)."""
    param = reader.get("TRIAL:ACTUAL_START_FIELD")
    if param is not None:
        words = param.uint16_array
        first = int(words[0]) + int(words[1]) * 65536
    else:
        first = int(reader.header.first_frame)
    return first, int(reader.last_frame)


def _choose(labels: list[str], body: str | None, path: Path) -> tuple[list[int], str, str]:
    """Indices of the point(s) making the body, its name and kind ("marker" / "segment")."""
    if body is None:
        if len(labels) == 1:
            return [0], labels[0], "marker"
        raise BadInput(f"{len(labels)} points ({_listing(labels)}): choose one, or a segment "
                       "NAME for the markers NAME:..., with --body", path, "POINT:LABELS")
    if body in labels:
        if labels.count(body) > 1:
            raise BadInput(f"the label {body!r} appears {labels.count(body)} times", path,
                           "POINT:LABELS")
        return [labels.index(body)], body, "marker"
    members = [i for i, s in enumerate(labels) if s.startswith(body + ":")]
    if members:
        return members, body, "segment"
    raise BadInput(f"no point or segment named {body!r} (present: {_listing(labels)})", path,
                   "POINT:LABELS")


def _listing(labels: list[str], most: int = 12) -> str:
    shown = ", ".join(labels[:most])
    return shown + (f", ... ({len(labels)} in all)" if len(labels) > most else "") or "none"


def write_c3d(path: str | Path, frames: pd.DataFrame, fps: float, *, body: str = "hand",
              up: str = "z", start_time: float = 0.0) -> Path:
    """Write an episode's frames (``t, x, y, z, valid``, metres, table frame Z-up) as a C3D
    file with one point ``body`` in millimetres (atomically); see the module docstring."""
    import c3d

    pos = z_up_to(frames, up)[["x", "y", "z"]].to_numpy(dtype=float) * 1e3
    valid = frames["valid"].to_numpy(dtype=bool)
    w = c3d.Writer(point_rate=float(fps), point_units="mm  ")
    w.set_point_labels([body])
    rows = []
    empty = np.zeros((0, 0), np.float32)
    for p, ok in zip(pos, valid, strict=True):
        pt = np.zeros((1, 5), np.float32)
        if ok:
            pt[0, :3] = p
        else:
            pt[0, 3] = -1.0
        rows.append((pt, empty))
    w.add_frames(rows)
    w.set_screen_axis("+X", "+Z" if up == "z" else "+Y")
    stamp = repr(float(start_time))
    w.add_group(100, "BLINDSEARCH", "blindsearch export").add_str(
        "START_TIME", "time of the first frame (s)", stamp, len(stamp))
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as f, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        w.write(f)
    return path
