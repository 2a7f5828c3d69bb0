"""blindsearch.env: the table search as a Gymnasium environment.

Importing this package registers ``blindsearch/TableSearch-v0``::

    import gymnasium as gym
    import blindsearch.env  # noqa: F401  (registers the environment)

    env = gym.make("blindsearch/TableSearch-v0", arm="point")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

:class:`TableSearchEnv` is the POMDP (touch, odometry and contact force in, a velocity
out); :class:`BeliefObservation` adds the robot's own belief (x̂, U, heading, particles).
See :mod:`blindsearch.env.table_search`.
"""

from __future__ import annotations

import gymnasium as gym

from blindsearch.env.table_search import BeliefObservation, TableSearchEnv

ENV_ID = "blindsearch/TableSearch-v0"
"""The registered id of :class:`TableSearchEnv`."""

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="blindsearch.env.table_search:TableSearchEnv")

__all__ = ["ENV_ID", "BeliefObservation", "TableSearchEnv"]
