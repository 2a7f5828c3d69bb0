"""A tracked hand trajectory as read from a recording, and putting it on the dataset's grid.

Every reader (Motive CSV, MCAP, plain tables) returns a :class:`Track`: the samples as the
recording holds them (metres, Z-up capture frame, times in seconds from the recording's
start) with a validity mask. :func:`regularise` then puts a track on the dataset's frame
grid:

* **Same rate, on the grid** (every sample time within ``grid_tol`` periods of a multiple of
  ``1/fps``): the samples are kept as they are, measured timestamps included, so that a
  round trip through a format is exact. Grid frames with no sample (a dropped message) are
  missing, i.e. invalid.
* **Otherwise** (another rate, jittered or irregular clock): positions are interpolated
  linearly onto the uniform grid ``k / fps``; quaternions by normalised linear
  interpolation (nlerp, hemisphere-aligned; indistinguishable from slerp over one frame);
  extra columns take the value of the nearest sample.

**Gaps.** A gap is the time between the last valid sample before it and the first valid
sample after it. Gaps up to ``max_gap`` seconds are filled by linear interpolation (those
frames get ``valid = True`` and ``interpolated = True``); longer gaps, and invalid frames
at either end of the recording, stay invalid (NaN position). ``max_gap = 0`` fills nothing.
Linear interpolation over ~0.1 s of a slow searching hand (~5 cm/s) errs by well under a
millimetre, while a longer gap can hide a contact event, which is why the default is 0.1 s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from blindsearch.errors import BadInput

POSITION = ("x", "y", "z")
QUATERNION = ("qx", "qy", "qz", "qw")
DEFAULT_MAX_GAP = 0.1
DEFAULT_GRID_TOL = 0.1
#: The most frames one episode may have (2.8 h at 1 kHz): refused before allocation.
#: The dataset reader checks stored episodes against the same limit.
MAX_EPISODE_FRAMES = 10_000_000

# Motive's default frame is Y-up; the table frame is Z-up. A +90 degree rotation about X
# maps Y (up) onto Z and keeps the frame right-handed: (x, y, z) -> (x, -z, y).
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@dataclass
class Track:
    """Samples of one tracked body, as a recording holds them.

    Attributes
    ----------
    frames : pandas.DataFrame
        ``t`` (s, from ``start_time``), ``x, y, z`` (m), optionally ``qx, qy, qz, qw``
        (scalar last), ``valid`` (bool), and any extra columns of the source.
    source : str
        The file it came from.
    fps : float or None
        The recording's nominal frame rate, when the format states one.
    n_frames : int or None
        How many frames the recording spans on its grid, when known (a blindsearch MCAP
        export records it, so that invalid frames at either end survive a round trip).
    start_time : float
        Time (s) of ``t = 0`` on the recording's own clock.
    meta : dict
        Episode metadata found in the file (subject, trial, start_region, ...).
    info : dict
        How it was read (format, body, units, ...), for the provenance record.
    """

    frames: pd.DataFrame
    source: str
    fps: float | None = None
    n_frames: int | None = None
    start_time: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def has_orientation(self) -> bool:
        return all(c in self.frames for c in QUATERNION)


def estimate_fps(t: np.ndarray) -> float | None:
    """Nominal rate from sample times: 1 / median interval, snapped to an integer within 0.1 %."""
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return None
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        return None
    fps = 1.0 / dt
    if abs(fps - round(fps)) <= 1e-3 * fps:
        fps = float(round(fps))
    return fps


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (N, 4) scalar-last quaternions."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ], axis=-1)


def rotation_to_quat(R: np.ndarray) -> np.ndarray:
    """Scalar-last quaternion of a 3x3 rotation matrix."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat(canonical=True)


def apply_rigid(frames: pd.DataFrame, R: np.ndarray, p: np.ndarray) -> pd.DataFrame:
    """Positions ``R x + p`` and orientations ``R * q`` (frame change of the capture frame).

    The body's own axes are kept: the orientation of the body in the new frame is the
    rotation ``R`` composed with its orientation in the old one.
    """
    out = frames.copy()
    pos = out[list(POSITION)].to_numpy(dtype=float)
    out[list(POSITION)] = pos @ np.asarray(R).T + np.asarray(p)
    if all(c in out for c in QUATERNION):
        q = out[list(QUATERNION)].to_numpy(dtype=float)
        qr = np.broadcast_to(rotation_to_quat(R), q.shape)
        out[list(QUATERNION)] = _quat_mul(qr, q)
    return out


def remap_up(frames: pd.DataFrame, up: str) -> pd.DataFrame:
    """Express a ``up``-up capture frame (``"y"`` or ``"z"``) as Z-up."""
    if up == "z":
        return frames
    if up == "y":
        return apply_rigid(frames, Y_UP_TO_Z_UP, np.zeros(3))
    raise BadInput(f"unknown up axis {up!r} (use 'y' or 'z')", where="option --up")


def z_up_to(frames: pd.DataFrame, up: str) -> pd.DataFrame:
    """Inverse of :func:`remap_up`: express Z-up positions in a ``up``-up frame."""
    if up == "z":
        return frames
    if up == "y":
        return apply_rigid(frames, Y_UP_TO_Z_UP.T, np.zeros(3))
    raise BadInput(f"unknown up axis {up!r} (use 'y' or 'z')", where="option --up")


def _valid_mask(frames: pd.DataFrame) -> np.ndarray:
    valid = frames["valid"].to_numpy(dtype=bool).copy()
    valid &= np.all(np.isfinite(frames[list(POSITION)].to_numpy(dtype=float)), axis=1)
    return valid


def _on_grid(t: np.ndarray, fps: float, tol: float) -> np.ndarray | None:
    """Grid indices of the sample times when they sit on the ``1/fps`` grid, else None."""
    k = np.rint(t * fps).astype(np.int64)
    if np.any(np.abs(t * fps - k) > tol) or np.any(np.diff(k) <= 0) or (len(k) and k[0] < 0):
        return None
    return k


def _interp_quat(q: np.ndarray, a: np.ndarray, w: np.ndarray) -> np.ndarray:
    """nlerp between q[a] and q[a + 1] at fractions w, the shorter way round."""
    qa = q[a]
    qb = q[np.minimum(a + 1, len(q) - 1)]
    sign = np.where(np.sum(qa * qb, axis=1) < 0, -1.0, 1.0)
    out = (1.0 - w)[:, None] * qa + w[:, None] * sign[:, None] * qb
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return out / np.where(norm > 0, norm, 1.0)


def _check_frames(n_out: int, track: Track, fps: float, n_samples: int) -> None:
    # Before anything of that size is allocated: a span in the wrong time unit (µs read
    # as s) or a claimed frame count would otherwise ask for gigabytes.
    if n_out > MAX_EPISODE_FRAMES:
        raise BadInput(f"{n_samples} samples would make more than {MAX_EPISODE_FRAMES:,} "
                       f"frames at {fps:g} Hz (the time column in another unit? a frame "
                       f"count of {track.n_frames}?)", track.source, "time")


def regularise(track: Track, fps: float, max_gap: float = DEFAULT_MAX_GAP,
               grid_tol: float = DEFAULT_GRID_TOL) -> pd.DataFrame:
    """Put ``track`` on the grid of ``fps`` Hz and fill gaps up to ``max_gap`` s.

    Parameters
    ----------
    track : Track
        Samples in time order (``t`` strictly increasing).
    fps : float
        The dataset's frame rate (Hz).
    max_gap : float
        Longest gap (s, from the last valid sample before to the first after) that is
        filled by interpolation. 0 fills nothing.
    grid_tol : float
        How far (in periods) a sample time may be from the grid and still count as on it.

    Returns
    -------
    pandas.DataFrame
        ``t`` (s, first frame at the recording's ``t = 0``), ``x, y, z``, optional
        quaternion, ``valid``, ``interpolated`` and the extra columns. Invalid frames have
        NaN positions.
    """
    if not fps > 0:
        raise BadInput(f"frame rate must be positive, got {fps}", where="option --fps")
    if max_gap < 0:
        raise BadInput(f"max gap must be >= 0, got {max_gap}", where="option --max-gap")
    f = track.frames.reset_index(drop=True)
    t = f["t"].to_numpy(dtype=float)
    if len(t) == 0:
        raise BadInput("no samples", track.source)
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise BadInput("non-finite time", track.source, f"sample {i}")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if len(bad):
        raise BadInput(f"time does not increase ({t[bad[0]]:.6f} s then {t[bad[0] + 1]:.6f} s)",
                       track.source, f"sample {int(bad[0]) + 1}")
    valid = _valid_mask(f)
    has_q = track.has_orientation
    extra = [c for c in f.columns if c not in ("t", "valid", *POSITION, *QUATERNION)]
    cols = list(POSITION) + (list(QUATERNION) if has_q else [])
    values = f[cols].to_numpy(dtype=float)

    same_rate = track.fps is not None and abs(track.fps - fps) <= 1e-9 * fps
    k = _on_grid(t, fps, grid_tol) if (same_rate or track.fps is None) else None
    if k is not None and track.fps is None and len(t) > 1:
        # Without a stated rate, only call it "on the grid" when the samples are mostly
        # one period apart (dropped frames aside), i.e. the source really runs at fps.
        if np.median(np.diff(k)) != 1:
            k = None
    n_out = None
    if k is not None:
        n_out = int(k[-1]) + 1
        if track.n_frames is not None:
            n_out = max(n_out, int(track.n_frames))
        _check_frames(n_out, track, fps, len(t))
        t_out = np.arange(n_out) / fps
        t_out[k] = t  # keep measured timestamps
        vals = np.full((n_out, len(cols)), np.nan)
        vals[k] = values
        ok = np.zeros(n_out, dtype=bool)
        ok[k] = valid
        vals[~ok] = np.nan
        ext = f[extra].set_axis(k).reindex(np.arange(n_out)) if extra else None
        period = 1.0 / fps
        exact = ok.copy()
        src_t, src_v, src_ok = t_out, vals, ok
    else:
        span = t[-1]
        if track.n_frames is not None and track.fps:
            span = max(span, (track.n_frames - 1) / track.fps)
        n_out = int(min(np.floor(span * fps + 1e-9), MAX_EPISODE_FRAMES)) + 1
        _check_frames(n_out, track, fps, len(t))
        t_out = np.arange(n_out) / fps
        period = 1.0 / (track.fps or estimate_fps(t) or fps)
        exact = np.zeros(n_out, dtype=bool)
        src_t, src_v, src_ok = t, values.copy(), valid
        src_v[~valid] = np.nan
        ext = None
        if extra:
            nearest = np.clip(np.rint(np.interp(t_out, t, np.arange(len(t)))).astype(int),
                              0, len(t) - 1)
            ext = f[extra].iloc[nearest].reset_index(drop=True)

    # Interpolate every output time from the valid samples that bracket it.
    tv = src_t[src_ok]
    vv = src_v[src_ok]
    out_vals = np.full((n_out, len(cols)), np.nan)
    out_valid = np.zeros(n_out, dtype=bool)
    interpolated = np.zeros(n_out, dtype=bool)
    if len(tv):
        a = np.searchsorted(tv, t_out, side="right") - 1
        inside = (a >= 0) & (t_out <= tv[-1] + 1e-12)
        a_c = np.clip(a, 0, len(tv) - 1)
        b_c = np.minimum(a_c + 1, len(tv) - 1)
        hit = inside & (np.abs(tv[a_c] - t_out) <= 1e-12)
        span = tv[b_c] - tv[a_c]
        consecutive = span <= 1.5 * period + 1e-12
        bridged = inside & ~hit & (consecutive | (span <= max_gap + 1e-9))
        use = hit | bridged
        w = np.where(span > 0, (t_out - tv[a_c]) / np.where(span > 0, span, 1.0), 0.0)
        w = np.clip(w, 0.0, 1.0)
        pos = vv[a_c, :3] + w[:, None] * (vv[b_c, :3] - vv[a_c, :3])
        pos[hit] = vv[a_c[hit], :3]
        out_vals[use, :3] = pos[use]
        if has_q:
            q = _interp_quat(vv[:, 3:], a_c, np.where(hit, 0.0, w))
            out_vals[use, 3:] = q[use]
        out_valid = use
        interpolated = bridged & ~consecutive
        if k is not None:
            # On the grid the samples themselves are kept bit for bit.
            out_vals[exact] = src_v[exact]
            interpolated &= ~exact

    out = pd.DataFrame({"t": t_out})
    for j, c in enumerate(cols):
        out[c] = out_vals[:, j]
    out["valid"] = out_valid
    out["interpolated"] = interpolated
    if ext is not None:
        ext = ext.reset_index(drop=True)
        for c in extra:
            out[c] = ext[c].to_numpy()
    return out
