"""The blind constraint of the synthetic demonstrator: its actions depend on what it senses
(touch, its own odometry, goal felt), never on where the hand really is."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from blindsearch.scene import Scene
from blindsearch.synth.demonstrator import STRATEGIES, Demonstrator
from blindsearch.synth.population import draw_trial_style
from blindsearch.synth.protocol import ProtocolParams, episode_rngs, plan_protocol, run_episode
from blindsearch.synth.world import Observation, OdometryNoise, World, slide

SCENE = Scene.default()
DT = 0.1


class ReplayWorld(World):
    """A true hand somewhere else that reports another world's observations.

    Its own position moves under the commands (``slide``), so the true trajectory differs
    from the recorded one, while every sensation and odometry reading the demonstrator
    receives is the recorded one, bit for bit.
    """

    def __init__(self, scene: Scene, start: np.ndarray, observations: list[Observation]):
        super().__init__(scene, start, np.random.default_rng(0), DT)
        self._replay = list(observations)
        self._k = 0

    def observe(self) -> Observation:
        self._k = 1
        return self._replay[0]

    def step(self, velocity: np.ndarray) -> Observation:
        super().step(velocity)  # the true hand moves (and is never shown)
        obs = self._replay[self._k]
        self._k += 1
        return obs


def _episode(index: int, start_shift: np.ndarray | None = None, time_limit: float = 12.0):
    """Episode ``index`` of the default protocol (seed 3); optionally a shifted world
    replaying the first run's observations."""
    plan = plan_protocol(SCENE, ProtocolParams(), seed=3)[index]
    r_style, r_start, r_world, _ = episode_rngs(3, plan.index)
    style = draw_trial_style(plan.subject, r_style)
    start = plan.region.sample(1, r_start)[0]
    world = World(SCENE, start, r_world, DT, style.odometry)

    def demo() -> Demonstrator:
        # A fresh demonstrator with the same random stream each time.
        return Demonstrator(SCENE, style, plan.region.box, episode_rngs(3, plan.index)[3], DT)

    obs, acts, pos = run_episode(SCENE, style, world, demo(), time_limit)
    return plan, style, start, obs, acts, pos, demo


@pytest.mark.parametrize("index", [1, 3])  # starts: left, above
def test_actions_unchanged_when_true_position_moves_but_senses_do_not(index):
    plan, style, start, obs, acts, pos, demo = _episode(index)
    assert len(obs) > 30
    # Shift the true start by 7 cm along y (a feasible start in the air, so the shifted
    # true trajectory goes somewhere else entirely).
    shifted = start + np.array([0.0, 0.07, 0.01])
    assert SCENE.feasible(shifted[None])[0]
    world2 = ReplayWorld(SCENE, shifted, obs)
    obs2, acts2, pos2 = run_episode(SCENE, style, world2, demo(), 12.0)
    assert len(acts2) == len(acts)
    # The perturbation is real: the true positions differ ...
    assert np.max(np.linalg.norm(pos2 - pos, axis=1)) > 0.05
    # ... and the actions (velocity, label, belief acted on) are identical, bit for bit.
    for a, b in zip(acts, acts2, strict=True):
        np.testing.assert_array_equal(a.velocity, b.velocity)
        np.testing.assert_array_equal(a.x_hat, b.x_hat)
        assert a.strategy == b.strategy and a.confidence == b.confidence


def test_a_changed_sensation_does_change_the_actions():
    """Negative control: the replay test above could not pass by ignoring its input."""
    plan, style, start, obs, acts, pos, demo = _episode(4)
    k = next(i for i, o in enumerate(obs) if o.sensation[3] < 0.5)  # first contact
    bad = list(obs)
    bad[k] = dataclasses.replace(obs[k], sensation=np.array([0.0, 0.0, 0.0, 1.0]))
    for j in range(k + 1, min(k + 5, len(bad))):
        bad[j] = dataclasses.replace(obs[j], odometry=obs[j].odometry + 0.01)
    _, acts2, _ = run_episode(SCENE, style, ReplayWorld(SCENE, start, bad), demo(), 12.0)
    n = min(len(acts), len(acts2))
    diff = [not np.array_equal(a.velocity, b.velocity)
            for a, b in zip(acts[:n], acts2[:n], strict=True)]
    assert not any(diff[:k]) and any(diff[k:])


def test_demonstrator_holds_no_world():
    """Nothing reachable from the demonstrator is a World or a true position."""
    plan = plan_protocol(SCENE, ProtocolParams(), seed=0)[0]
    d = Demonstrator(SCENE, plan.subject.style, plan.region.box, np.random.default_rng(0), DT)
    seen: set[int] = set()

    def walk(o, depth=0):
        if id(o) in seen or depth > 4:
            return
        seen.add(id(o))
        assert not isinstance(o, World)
        for v in (vars(o).values() if hasattr(o, "__dict__") else ()):
            walk(v, depth + 1)

    walk(d)


def test_world_slides_on_the_table_and_never_enters_it():
    rng = np.random.default_rng(1)
    top = SCENE.table_top
    # Pushing down and sideways from just above the top: lands on the top, keeps the slide.
    q = slide(SCENE, np.array([0.0, 0.0, top + 0.004]), np.array([0.02, 0.01, top - 0.03]))
    np.testing.assert_allclose(q, [0.02, 0.01, top])
    # Random pushes from feasible points never end inside a solid.
    p = SCENE.workspace.lo + rng.random((400, 3)) * (SCENE.workspace.hi - SCENE.workspace.lo)
    p = p[SCENE.feasible(p)][:200]
    for a in p:
        b = slide(SCENE, a, a + rng.normal(0, 0.05, 3))
        assert SCENE.feasible(b[None])[0]


def test_odometry_model_matches_its_formula():
    noise = OdometryNoise(scale=0.05, yaw=0.1)
    w = World(SCENE, np.array([0.0, 0.0, 0.15]), np.random.default_rng(0), DT, noise)
    o = w.step(np.array([0.1, 0.0, 0.0]))
    c, s = np.cos(0.1), np.sin(0.1)
    np.testing.assert_allclose(o.odometry, 1.05 * np.array([c * 0.01, s * 0.01, 0.0]),
                               atol=1e-12)
    np.testing.assert_allclose(w.position, [0.01, 0.0, 0.15], atol=1e-12)
    np.testing.assert_array_equal(o.sensation, SCENE.sensation(w.position[None])[0])


def test_strategy_labels_are_the_documented_ones():
    assert len(set(STRATEGIES)) == len(STRATEGIES) == 9
