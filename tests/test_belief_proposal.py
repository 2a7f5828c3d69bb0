"""FeaturePool labels its cells by broadcasting separable per-axis arrays and evaluates the
sensation only within the contact distance; that is a second implementation of
``Scene.feasible`` and the sensation's argmax, so it is pinned to them cell by cell."""

import numpy as np
import pytest

from blindsearch.belief.proposal import AIR, FeaturePool
from blindsearch.scene import Scene


def _brute_force_labels(scene: Scene, pool: FeaturePool) -> np.ndarray:
    axes = [pool.lo[a] + (np.arange(pool.shape[a]) + 0.5) * pool.cell for a in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    label = np.full(len(centres), AIR, dtype=np.int8)
    feasible = scene.feasible(centres)
    label[feasible] = np.argmax(scene.sensation(centres[feasible]), axis=1)
    label[~feasible] = -1
    return label.reshape(pool.shape)


@pytest.mark.parametrize("cell", [0.005, 0.0035])
def test_the_pool_labels_every_cell_as_the_scene_does(cell):
    scene = Scene.default()
    pool = FeaturePool(scene, cell)
    expected = _brute_force_labels(scene, pool)
    np.testing.assert_array_equal(pool.label, expected)
    # every feature is present, and the solids' insides are ruled out
    assert all(len(c) > 0 for c in pool.cells)
    assert (pool.label == -1).any()
