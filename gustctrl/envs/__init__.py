"""The gust lift-regulation task as gymnasium environments, and its registration.

- `gustctrl.envs.task`: `TaskSlot`, the task's bookkeeping of one episode after each
  plant reset and step (window, reward, termination, truncation, info), and its checks;
- `gustctrl.envs.single`: `GustLiftEnv`, one plate (a `gymnasium.Env`);
- `gustctrl.envs.vector`: `GustLiftVectorEnv`, ``num_envs`` plates on one batched plant
  (a `gymnasium.vector.VectorEnv`), and `as_vector_env`, a single environment as a vector
  of one.

Importing this package (``import gustctrl`` does) registers ``"gustctrl/GustLift-v0"``
with `gymnasium.register`, as gymnasium documents for third-party environments::

    import gymnasium as gym
    import gustctrl

    gym.register_envs(gustctrl)  # a no-op that tells readers (and linters) why gustctrl is imported
    env = gym.make("gustctrl/GustLift-v0", pivot="quarter", plant="linear")
    venv = gym.make_vec("gustctrl/GustLift-v0", num_envs=24,
                        vectorization_mode="vector_entry_point")

The entry points are import paths, so registering loads neither the environments, the
plants nor torch (``gustctrl.GustLiftEnv`` and ``gustctrl.make_env`` load theirs on first
access).
"""

from __future__ import annotations

import gymnasium

__all__ = ["ENV_ID"]

ENV_ID = "gustctrl/GustLift-v0"

gymnasium.register(id=ENV_ID, entry_point="gustctrl.envs.single:GustLiftEnv",
                   vector_entry_point="gustctrl.envs.vector:GustLiftVectorEnv")
