"""The one slide through the solids (``blindsearch.solids``) against a plain-Python slab
sweep of one point at a time (the point probe's own, before it was vectorised), bit for
bit, on random moves and on the edge cases: touching a face, moving along it, corners,
zero motion, several slides in one move."""

from __future__ import annotations

import numpy as np

from blindsearch.scene import Scene
from blindsearch.solids import slab_entry, sweep

SCENE = Scene.default()
R = 0.004  # the probe's radius: the boxes inflated as the probe sees them
LO = np.array([b.lo - R for b in SCENE.boxes])
HI = np.array([b.hi + R for b in SCENE.boxes])


def _reference(p, d, lo, hi, max_slides=4):
    """One point, scalar arithmetic: the slab method, first entry, slide on."""
    p = np.array(p, dtype=float)
    d = np.array(d, dtype=float)
    hits = 0
    for _ in range(max_slides):
        if not np.any(d):
            break
        t_hit, axis, face = 1.0, -1, 0.0
        for b in range(lo.shape[0]):
            t_enter, t_exit, enter_axis, miss = -np.inf, np.inf, -1, False
            for a in range(3):
                if abs(d[a]) < 1e-12:
                    if p[a] <= lo[b, a] or p[a] >= hi[b, a]:
                        miss = True
                        break
                    continue
                t1, t2 = (lo[b, a] - p[a]) / d[a], (hi[b, a] - p[a]) / d[a]
                if t1 > t2:
                    t1, t2 = t2, t1
                if t1 > t_enter:
                    t_enter, enter_axis = t1, a
                t_exit = min(t_exit, t2)
            if miss or enter_axis < 0 or t_enter > t_exit or t_exit <= 0.0:
                continue
            if -1e-9 <= t_enter < t_hit:
                t_hit, axis = max(t_enter, 0.0), enter_axis
                face = lo[b, axis] if d[axis] > 0 else hi[b, axis]
        if axis < 0:
            p += d
            break
        p += d * t_hit
        p[axis] = face
        d *= 1.0 - t_hit
        d[axis] = 0.0
        hits += 1
    return p, hits


def _cases(rng):
    top, (x0, y0), (x1, y1) = HI[0, 2], LO[0, :2], HI[0, :2]
    pts, moves = [], []
    # random moves from feasible points anywhere in the workspace
    ws_lo, ws_hi = SCENE.workspace.lo, SCENE.workspace.hi
    p = ws_lo + rng.random((3000, 3)) * (ws_hi - ws_lo)
    inside = np.any(np.all((p[:, None] > LO) & (p[:, None] < HI), axis=2), axis=1)
    p = p[~inside][:1500]
    pts += list(p)
    moves += list(rng.normal(0.0, 0.05, p.shape))
    # on the top pressing down and sideways; along the top; off the rim; zero motion
    for _ in range(200):
        q = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), top])
        pts += [q, q, q, q]
        moves += [np.r_[rng.normal(0, 0.02, 2), -0.01], np.r_[rng.normal(0, 0.02, 2), 0.0],
                  np.r_[x1 - q[0] + 0.01, 0.0, -0.02], np.zeros(3)]
    # at a corner of the top, pushed into both side faces' directions and down
    corner = np.array([x1, y1, top])
    for _ in range(100):
        pts.append(corner + np.r_[rng.uniform(0, 0.01, 2), rng.uniform(0, 0.01)])
        moves.append(np.r_[-rng.uniform(0, 0.03, 2), -rng.uniform(0, 0.03)])
    # against a side face below the rim, pushed in and along it (several slides)
    for _ in range(100):
        q = np.array([x0, rng.uniform(y0, y1), top - rng.uniform(0.001, 0.02)])
        pts.append(q)
        moves.append(np.r_[rng.uniform(0.0, 0.03), rng.normal(0, 0.05), rng.uniform(0, 0.03)])
    return np.array(pts), np.array(moves)


def test_sweep_is_the_scalar_slab_sweep_bit_for_bit():
    p, d = _cases(np.random.default_rng(0))
    ends, hits = sweep(p, d, LO, HI)
    ref = [_reference(p[i], d[i], LO, HI) for i in range(len(p))]
    np.testing.assert_array_equal(ends, np.array([e for e, _ in ref]))
    np.testing.assert_array_equal(hits, [h for _, h in ref])
    assert np.count_nonzero(hits >= 2) > 10  # several slides in one move were exercised
    for i in range(0, len(p), 97):  # one point at a time: the same
        one, n = sweep(p[i], d[i], LO, HI)
        np.testing.assert_array_equal(one, ends[i])
        assert n == hits[i]


def test_pushed_down_through_the_top_ends_on_it_with_the_horizontal_motion_kept():
    rng = np.random.default_rng(4)
    lo = np.array([b.lo for b in SCENE.boxes])
    hi = np.array([b.hi for b in SCENE.boxes])
    q = np.column_stack([rng.uniform(-0.2, 0.1, 200), rng.uniform(-0.3, 0.0, 200),
                         rng.uniform(0.03, 0.1, 200)])  # above the top, away from its rim
    down = np.array([0.02, 0.01, -0.05])
    ends, hits = sweep(q, down, lo, hi)
    hit = q[:, 2] + down[2] < SCENE.table_top
    assert 0 < hit.sum() < len(q)
    np.testing.assert_allclose(ends[hit, 2], SCENE.table_top)
    np.testing.assert_allclose(ends[hit, :2], q[hit, :2] + down[:2])
    np.testing.assert_allclose(ends[~hit], q[~hit] + down)
    assert np.all(hits[hit] == 1) and np.all(hits[~hit] == 0)


def test_slab_entry_closed_forms():
    lo, hi = np.zeros(3), np.ones(3)
    p = np.array([[-1.0, 0.5, 0.5], [0.5, 0.5, 2.0], [0.5, 0.5, 0.5], [0.0, 0.5, 0.5],
                  [-1.0, 0.5, 0.5]])
    d = np.array([[2.0, 0.0, 0.0], [0.0, 0.0, -4.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0],
                  [0.0, 0.0, 0.0]])
    t_enter, axis, t_exit, miss = slab_entry(p, d, lo, hi)
    np.testing.assert_allclose(t_enter[:2], [0.5, 0.25])  # through x = 0; through z = 1
    np.testing.assert_array_equal(axis[:2], [0, 2])
    np.testing.assert_allclose(t_exit[:2], [1.0, 0.5])
    assert t_enter[2] < 0 and not miss[2]  # starts inside
    assert miss[3] and miss[4]  # along the face x = 0 (open box); not moving
