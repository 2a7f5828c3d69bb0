"""The Gymnasium environment: the API checker, seeding, vector environments, rewards,
reflexes and teleports, and the learned policy through it giving the rollout's trajectory."""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import blindsearch.env
from blindsearch.control import make_controller, run_episode
from blindsearch.env import ENV_ID, BeliefObservation, TableSearchEnv
from blindsearch.models import load
from blindsearch.scene import Scene

SCENE = Scene.default()
MODEL = Path(__file__).resolve().parents[1] / "data" / "policy_model"


def _quiet_check(env):
    with warnings.catch_warnings():
        # U and the force bound are honest infinities / caps; the checker warns about them.
        warnings.simplefilter("ignore")
        check_env(env)


def test_registered_and_passes_the_api_checker():
    assert ENV_ID in gym.registry
    env = gym.make(ENV_ID, arm="point", n_particles=200, time_budget=3.0)
    assert isinstance(env.unwrapped, TableSearchEnv)
    _quiet_check(env.unwrapped)
    _quiet_check(BeliefObservation(TableSearchEnv(arm="point", n_particles=200,
                                                  time_budget=3.0), particles=16))
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and set(obs) == {"sensation", "odometry",
                                                                "contact_force"}
    assert env.action_space.shape == (3,) and env.action_space.high[0] == pytest.approx(0.1)
    for key in ("tip", "x_hat", "U", "heading", "time", "command", "mode"):
        assert key in info


def _run(env, actions, seed):
    obs, info = env.reset(seed=seed)
    tips = [info["tip"]]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        tips.append(info["tip"])
        if term or trunc:
            break
    return np.array(tips)


def test_reset_seed_reproduces_an_episode_and_seeds_differ():
    env = TableSearchEnv(arm="point", n_particles=200, time_budget=2.0)
    actions = np.random.default_rng(5).uniform(-0.1, 0.1, (100, 3))
    a, b = _run(env, actions, 7), _run(env, actions, 7)
    np.testing.assert_array_equal(a, b)
    c = _run(env, actions, 8)
    assert not np.array_equal(a[0], c[0])  # another start


def test_four_environments_under_async_vector_env_match_single_ones():
    fns = [lambda: gym.make(ENV_ID, arm="point", n_particles=200, time_budget=1.0)
           for _ in range(4)]
    venv = gym.vector.AsyncVectorEnv(fns)
    try:
        obs, info = venv.reset(seed=[10, 11, 12, 13])
        assert obs["sensation"].shape == (4, 4) and obs["odometry"].shape == (4, 3)
        actions = np.random.default_rng(0).uniform(-0.1, 0.1, (20, 4, 3))
        tips = [info["tip"]]
        for a in actions:
            obs, reward, term, trunc, info = venv.step(a)
            assert reward.shape == (4,) and np.all(np.isfinite(reward))
            tips.append(info["tip"])
    finally:
        venv.close()
    tips = np.stack(tips, axis=1)  # (4, 21, 3)
    single = TableSearchEnv(arm="point", n_particles=200, time_budget=1.0)
    for i in range(4):
        np.testing.assert_array_equal(tips[i], _run(single, actions[:, i], 10 + i))


def _learned_through_the_env(arm, seed, budget):
    model = load(MODEL)
    ref = run_episode(make_controller("gmr", model=model, scene=SCENE, reflexes=None), SCENE,
                      "front", np.random.default_rng(seed), arm=arm, time_budget=budget)
    env = TableSearchEnv(arm=arm, start_region="front", time_budget=budget)
    obs, info = env.reset(seed=seed)
    policy = make_controller("gmr", model=model, scene=SCENE, reflexes=None)
    policy.reset(env.controller_rng())
    tips, commands, beliefs = [info["tip"]], [], []
    while True:
        beliefs.append(info["x_hat"])
        a = policy.velocity(env.belief, env.heading)
        obs, reward, term, trunc, info = env.step(a)
        tips.append(info["tip"])
        commands.append(info["command"])
        if term or trunc:
            break
    return ref, np.array(tips), np.array(commands), np.array(beliefs), term


@pytest.mark.parametrize(("arm", "budget"), [("point", 8.0), ("wam", 4.0)])
def test_the_learned_policy_through_the_env_is_the_rollout(arm, budget):
    """The same seed, the learned policy as the agent (acting on the env's belief and
    heading, on the controller stream the env hands out): the true tip at every step, the
    belief every decision saw and every command equal the rollout's, bit for bit."""
    if arm == "wam":
        pytest.importorskip("mujoco")
    ref, tips, commands, beliefs, terminated = _learned_through_the_env(arm, 3, budget)
    tr = ref.trajectory
    pos = tr[["x", "y", "z"]].to_numpy()
    # Step j ends at period 2j (the last step at the episode's last period).
    np.testing.assert_array_equal(tips[:-1], pos[0::2][:len(tips) - 1])
    np.testing.assert_array_equal(tips[-1], pos[-1])
    np.testing.assert_array_equal(commands, tr[["vx", "vy", "vz"]].to_numpy()[1::2])
    np.testing.assert_array_equal(beliefs, tr[["bx", "by", "bz"]].to_numpy()[1::2])
    assert terminated == ref.reached


def test_reward_termination_and_truncation():
    """Straight at the goal from a perfect belief: terminated on the block with the goal
    reward minus one per second of the steps; standing still: truncated at the budget,
    every step costing its duration."""
    env = TableSearchEnv(arm="point", start=[0.05, 0.0, 0.06], init="perfect",
                         n_particles=200, time_budget=20.0)
    obs, info = env.reset(seed=0)
    total, steps = 0.0, 0
    while True:
        a = 0.05 * (SCENE.goal_center - info["x_hat"]) / np.linalg.norm(
            SCENE.goal_center - info["x_hat"])
        obs, r, term, trunc, info = env.step(a)
        total += r
        steps += 1
        if term or trunc:
            break
    assert term and not trunc
    # every step costs its duration (period 0, reset's, is nobody's action)
    assert total == pytest.approx(100.0 - (info["time"] - 0.01), abs=1e-9)
    still = TableSearchEnv(arm="point", n_particles=200, time_budget=1.0)
    still.reset(seed=1)
    rewards, done = [], False
    while not done:
        obs, r, term, trunc, info = still.step(np.zeros(3))
        rewards.append(r)
        done = term or trunc
    # 1 s of budget: period 0 at reset, 49 steps of two periods, a last step of one
    assert trunc and not term and len(rewards) == 50
    np.testing.assert_allclose(rewards, [-0.02] * 49 + [-0.01])


def test_reflexes_override_the_agent_and_teleports_fire():
    """An agent pushing straight at the goal from beside the near side face, below the rim:
    with the lift reflex the env lifts it over (mode "lift", counted); a teleport once
    localised moves the tip and the observation's odometry does not see the jump."""
    start = [SCENE.table.lo[0] - 0.02, 0.0, 0.0]
    env = TableSearchEnv(arm="point", start=start, init="perfect", n_particles=200,
                         time_budget=6.0, reflexes=["lift"])
    obs, info = env.reset(seed=0)
    modes = []
    for _ in range(300):
        a = 0.05 * (SCENE.goal_center - info["x_hat"]) / np.linalg.norm(
            SCENE.goal_center - info["x_hat"])
        obs, r, term, trunc, info = env.step(a)
        modes.append(info["mode"])
        if term or trunc:
            break
    assert "lift" in modes and info["reflexes"]["lift"]["activations"] >= 1
    assert set(modes) <= {"agent", "lift"}
    target = (0.0, -0.2, 0.1)
    tel = TableSearchEnv(arm="point", start=[-0.2, 0.2, 0.1], init="perfect",
                         n_particles=200, time_budget=3.0,
                         teleport={"target": target, "below": 0.01, "min_time": 1.0})
    obs, info = tel.reset(seed=2)
    while not info["teleported"]:
        obs, r, term, trunc, info = tel.step(np.zeros(3))
        assert not trunc
    np.testing.assert_allclose(info["tip"], target, atol=1e-9)
    assert np.linalg.norm(obs["odometry"]) < 1e-9  # the jump is not odometry
    assert np.linalg.norm(info["x_hat"] - info["tip"]) > 0.3  # nor in the belief
    # on the last period of a step (the second of two): info has the tip after the jump
    late = TableSearchEnv(arm="point", start=[-0.2, 0.2, 0.1], init="perfect",
                          n_particles=200, time_budget=1.0,
                          teleport={"target": target, "at_time": 0.025})
    late.reset(seed=2)
    obs, r, term, trunc, info = late.step(np.zeros(3))
    assert info["teleported"] and info["time"] == pytest.approx(0.03)
    np.testing.assert_allclose(info["tip"], target, atol=1e-9)


def test_belief_observation_is_the_envs_own_belief():
    env = BeliefObservation(TableSearchEnv(arm="point", n_particles=300, time_budget=1.0),
                            particles=32)
    obs, info = env.reset(seed=4)
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs["x_hat"], info["x_hat"])
    assert obs["U"][0] == info["U"]
    assert obs["particles"].shape == (32, 3) and obs["weights"].sum() == pytest.approx(1.0)
    parts, _ = env.unwrapped.belief_particles()
    np.testing.assert_array_equal(obs["particles"][0], parts[0])
    with pytest.raises(TypeError):
        BeliefObservation(gym.make("CartPole-v1"))
    assert blindsearch.env.ENV_ID == ENV_ID
