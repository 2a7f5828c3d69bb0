"""The workspace walls as an observation: an arm held against one tells the belief where
it is along that axis (``StepInfo.at_bound`` -> ``BeliefTracker.step(bound=...)``).

The walls are real to the arm (its reference is clamped there); without telling the
belief, a belief in the air over the table, while the hand is held at the workspace floor
beside it, is never contradicted: the hand cannot move, so the particles do not (the
failure of 21 of 23 lost teleport runs, issue 16)."""

from __future__ import annotations

import numpy as np
import pytest

from blindsearch.belief import BeliefTracker, ParticleFilter
from blindsearch.belief.grid import GridFilter
from blindsearch.belief.models import wall_loglik, walls
from blindsearch.control.arm import wall_contact
from blindsearch.control.kinematic import PointProbe
from blindsearch.scene import Scene

SCENE = Scene.default()
AIR = np.array([0.0, 0.0, 0.0, 1.0])
FLOOR = [0.0, 0.0, -1.0]


def test_walls_and_their_likelihood():
    ws = SCENE.workspace
    assert walls(SCENE, None) == [] and walls(SCENE, [0, 0, 0]) == []
    assert walls(SCENE, [1, 0, -1]) == [(0, float(ws.hi[0])), (2, float(ws.lo[2]))]
    pts = np.array([[0.0, 0.0, ws.lo[2] + 0.005], [0.0, 0.0, ws.lo[2] + 0.05]])
    ll = wall_loglik(pts, walls(SCENE, FLOOR), 0.01, np.log(1e-3))
    np.testing.assert_allclose(ll, [0.0, np.log(1e-3)])
    with pytest.raises(ValueError, match="bound"):
        walls(SCENE, [np.nan, 0, 0])


def test_wall_contact_needs_the_reference_on_the_wall_and_a_push_outward():
    lo, hi = np.zeros(3), np.ones(3)
    np.testing.assert_array_equal(wall_contact(np.array([0.0, 0.5, 1.0]),
                                               np.array([-1.0, 0.0, 1.0]), lo, hi), [-1, 0, 1])
    np.testing.assert_array_equal(wall_contact(np.array([0.0, 0.5, 1.0]),
                                               np.array([1.0, 0.0, -1.0]), lo, hi), [0, 0, 0])
    np.testing.assert_array_equal(wall_contact(np.zeros(3), -np.ones(3), None, None), 0)


def test_the_point_probe_reports_the_floor_beside_the_table():
    arm = PointProbe(SCENE)
    arm.reset(np.array([0.05, 0.45, -0.06]))
    info = None
    for _ in range(100):  # 1 s down at 5 cm/s: onto the workspace floor
        info = arm.command(np.array([0.0, 0.0, -0.05]))
    np.testing.assert_array_equal(info.at_bound, [0, 0, -1])
    assert info.contact_force == 0.0 and info.sensation[3] > 0.99  # nothing felt
    np.testing.assert_array_equal(arm.command(np.array([0.0, 0.0, 0.05])).at_bound, 0)


@pytest.mark.parametrize("make", [
    lambda: ParticleFilter(SCENE, 2000, np.random.default_rng(0)),
    lambda: GridFilter(SCENE, 0.01, uniform_fraction=0.0),
])
def test_held_at_the_floor_the_belief_moves_to_the_floor(make):
    """From a belief uniform over the workspace, one step held at the floor with nothing
    felt puts the mass within the tolerance of the floor (on the grid: the exact
    posterior; the particles: within Monte Carlo error of it)."""
    f = make()
    f.update(AIR, FLOOR)
    if isinstance(f, GridFilter):
        z = f.axes[2] + f.offset[2]
        mass = f._p.sum(axis=(0, 1))
        near = float(mass[np.abs(z - SCENE.workspace.lo[2]) <= 0.01].sum())
    else:
        x, w = f.particles, f.weights
        near = float(w[np.abs(x[:, 2] - SCENE.workspace.lo[2]) <= 0.01].sum())
    assert near > 0.95


def test_the_tracker_refits_after_a_wall_observation():
    tr = BeliefTracker(SCENE, 500, 0, summary_hold=4)
    before = tr.summary()
    s = tr.step(np.zeros(3), AIR, bound=FLOOR)
    assert abs(s.x_hat[2] - SCENE.workspace.lo[2]) < 0.02 < abs(before.x_hat[2]
                                                                  - SCENE.workspace.lo[2])
