"""Motion through the scene's solid boxes: the slab test and the slide.

A point moving by ``d`` from ``p`` may not enter an axis-aligned box. :func:`slab_entry` is
the slab test (where the segment ``p + t d`` enters a box: the last slab it enters, and
when); :func:`sweep` is the slide built on it: the motion stops on the face it meets, the
normal part of what is left is dropped and the rest slides on. The point probe moves its
fingertip with :func:`sweep` (boxes inflated by the tip's radius), the information-gain
planner its belief hypotheses, and the synthetic demonstrator's hand
(:func:`blindsearch.synth.world.slide`) its end point with the slab test. Everything is
vectorised over rows; it imports nothing else of blindsearch.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-12


def slab_entry(p: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The slab test of segments ``p + t d`` against one box ``[lo, hi]``.

    Parameters
    ----------
    p, d : ndarray (N, 3)
        Starts and displacements.
    lo, hi : ndarray (3,)
        The box's corners.

    Returns
    -------
    t_enter : ndarray (N,)
        Where the segment enters the last of the three slabs (in units of ``d``; negative
        when it was already inside them all).
    axis : ndarray (N,) of int
        The axis of that slab: the face it enters the box through (the first of equal
        entries).
    t_exit : ndarray (N,)
        Where it leaves the first slab.
    parallel_miss : ndarray (N,) of bool
        Moving parallel to a slab it is not strictly inside (touching a face while moving
        along it is not a collision: the box is open), or not moving: it never enters.
    """
    parallel = np.abs(d) < _EPS
    miss = np.any(parallel & ((p <= lo) | (p >= hi)), axis=1) | np.all(parallel, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - p) / d
        t2 = (hi - p) / d
    t_in = np.where(parallel, -np.inf, np.minimum(t1, t2))
    t_out = np.where(parallel, np.inf, np.maximum(t1, t2))
    axis = np.argmax(t_in, axis=1)
    return t_in[np.arange(len(p)), axis], axis, t_out.min(axis=1), miss


def sweep(p: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray,
          max_slides: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Move points from ``p`` by ``d`` through axis-aligned boxes they may not enter.

    Slab method on each segment ``p + t d``; at the first entry the motion stops on the
    face, the normal component of what is left is dropped, and the rest slides on (at
    most ``max_slides`` times).

    Parameters
    ----------
    p : ndarray (3,) or (N, 3)
        Start points.
    d : ndarray (3,) or (N, 3)
        Wanted displacements (broadcast against ``p``).
    lo, hi : ndarray (B, 3)
        Lower and upper corners of the (already inflated) boxes.
    max_slides : int
        How many faces a motion may hit in one call.

    Returns
    -------
    end : ndarray, the shape of ``p``
        Where each point ends.
    n_hits : ndarray (N,) of int, or int for a single point
        How many faces each motion hit (0 in free motion).
    """
    single = np.ndim(p) == 1
    p = np.array(p, dtype=float, ndmin=2)
    d = np.array(np.broadcast_to(d, p.shape), dtype=float)
    n_hits = np.zeros(len(p), dtype=int)
    active = np.ones(len(p), dtype=bool)
    for _ in range(max_slides):
        active &= np.any(d != 0.0, axis=1)
        if not active.any():
            break
        ia = np.flatnonzero(active)
        pa, da = p[ia], d[ia]
        t_hit = np.ones(len(ia))
        axis = np.full(len(ia), -1)
        face = np.zeros(len(ia))
        for b in range(lo.shape[0]):
            t_enter, enter_axis, t_exit, miss = slab_entry(pa, da, lo[b], hi[b])
            hit = (~miss & (t_enter <= t_exit) & (t_exit > 0.0) & (t_enter >= -1e-9)
                   & (t_enter < t_hit))
            t_hit = np.where(hit, np.maximum(t_enter, 0.0), t_hit)
            axis = np.where(hit, enter_axis, axis)
            entered = da[np.arange(len(ia)), enter_axis] > 0
            face = np.where(hit, np.where(entered, lo[b, enter_axis], hi[b, enter_axis]), face)
        free = axis < 0
        p[ia[free]] += da[free]
        active[ia[free]] = False
        h = ~free
        if not h.any():
            break
        ih, ah = ia[h], axis[h]
        th = t_hit[h][:, None]
        p[ih] += da[h] * th
        p[ih, ah] = face[h]  # exactly on the face, so the next pass sees it as touching
        d[ih] *= 1.0 - th
        d[ih, ah] = 0.0
        n_hits[ih] += 1
    if single:
        return p[0], int(n_hits[0])
    return p, n_hits
