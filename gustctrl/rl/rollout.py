"""Rollouts of the gust task on this machine: the vector environments PPO trains on, one
iteration of experience from them, and the local collector that hands it to the Trainer.

`make_vector_env` builds ``num_envs`` environments (one batched IBPM plant, or a sync or
async gymnasium vector environment), `collect_rollout` runs them for one iteration with a
policy, and `LocalCollector` wraps the two behind the collector interface that
`gustctrl.rl.distributed.RayRolloutCollector` shares. Both `gustctrl.rl.ppo` (which picks a
collector) and `gustctrl.rl.distributed` (whose Ray actors collect the same way) build on
this module, so neither imports the other's internals in a cycle. The conventions of a
rollout (NEXT_STEP autoreset, invalid steps, bootstrap values) are in `gustctrl.rl.ppo`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from gustctrl.envs.single import GustLiftEnv
from gustctrl.envs.vector import GustLiftVectorEnv
from gustctrl.rl.config import EnvConfig
from gustctrl.rl.networks import ActorCritic

__all__ = [
    "LocalCollector",
    "Rollout",
    "collect_rollout",
    "draw_noise",
    "make_vector_env",
    "previous_steps",
]


def make_vector_env(env_config: EnvConfig, num_envs: int,
                    mode: str | None = None) -> gym.vector.VectorEnv:
    """``num_envs`` copies of the environment: ``"batched"`` (one batched plant, the
    default for the IBPM plant), ``"sync"`` (one after another in this process, the
    default otherwise) or ``"async"`` (one process each)."""
    mode = mode or ("batched" if env_config.plant == "ibpm" else "sync")
    if mode == "batched":
        return GustLiftVectorEnv(num_envs, **env_config.env_kwargs())
    fns = [functools.partial(GustLiftEnv, **env_config.env_kwargs()) for _ in range(num_envs)]
    autoreset = gym.vector.AutoresetMode.NEXT_STEP
    if mode == "sync":
        return gym.vector.SyncVectorEnv(fns, autoreset_mode=autoreset)
    if mode == "async":
        # spawned, not forked: the plants run torch, whose OpenMP pool does not survive
        # a fork of a process that has used it (the child hangs on its first operation);
        # one thread each, as there is one process per environment
        fns = [functools.partial(_one_thread_env, env_config.env_kwargs())
               for _ in range(num_envs)]
        return gym.vector.AsyncVectorEnv(fns, autoreset_mode=autoreset, context="spawn")
    raise ValueError(f"vector mode must be 'batched', 'sync' or 'async', got {mode!r}")


def _one_thread_env(kwargs: dict[str, Any]) -> GustLiftEnv:
    torch.set_num_threads(1)
    return GustLiftEnv(**kwargs)


@dataclass
class Rollout:
    """One iteration of experience, arrays shaped ``(num_steps, num_envs, ...)``.

    ``valid`` is False for autoreset steps (see the module docstring). ``next_value`` is
    the value of the observation after the last step. ``episode_returns`` and
    ``episode_cut`` describe the first episode of every environment (NaN / False if it
    did not finish within the rollout). ``critic_states`` are the environments' critic
    states (`gustctrl.envs.task.critic_state`) beside ``obs``, ``(num_steps, num_envs, K)``.
    ``noise_offsets`` and ``noise_scales`` give the distribution each action was drawn
    from, N(mean + offset, (scale * std)^2): 0 and 1 for white exploration noise, and
    for correlated noise the part carried over from the previous step and the share of
    fresh noise (the ``exploration`` variant, `Variants.noise_conditional`).
    """

    obs: torch.Tensor
    actions: torch.Tensor
    logprobs: torch.Tensor
    values: torch.Tensor
    rewards: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    valid: torch.Tensor
    next_value: torch.Tensor
    episode_returns: np.ndarray
    episode_lengths: np.ndarray
    episode_cut: np.ndarray
    critic_states: torch.Tensor
    noise_offsets: torch.Tensor
    noise_scales: torch.Tensor

    @property
    def n_valid(self) -> int:
        return int(self.valid.sum())


def draw_noise(generator: torch.Generator | None, num_steps: int, num_envs: int) -> torch.Tensor:
    """The action noise `collect_rollout` would draw from ``generator``, ``(steps, envs, 1)``.

    One ``(num_envs, 1)`` draw per step, as the rollout makes them, so a rollout given this
    noise (or any env block of it) acts exactly as one given the generator.
    """
    return torch.stack([torch.randn((num_envs, 1), generator=generator)
                        for _ in range(num_steps)])


@torch.no_grad()
def collect_rollout(envs: gym.vector.VectorEnv, policy: ActorCritic, num_steps: int,
                    seeds: list[int], generator: torch.Generator | None = None,
                    noise: torch.Tensor | None = None) -> Rollout:
    """Reset ``envs`` with ``seeds`` and run ``policy`` (sampling) for ``num_steps`` steps.

    The action noise comes from ``generator``, or from ``noise`` (``(num_steps, num_envs,
    1)``, see `draw_noise`) when given; under the policy's ``exploration`` variant these
    standard normal draws are the innovations of the correlated noise.
    """
    n = envs.num_envs
    next_obs, info = envs.reset(seed=seeds)
    next_obs, next_state = torch.as_tensor(next_obs), _critic_states(info, n)
    obs = torch.zeros((num_steps, *next_obs.shape))
    states = torch.zeros((num_steps, *next_state.shape))
    actions = torch.zeros((num_steps, n, 1))
    logprobs, values, rewards = (torch.zeros((num_steps, n)) for _ in range(3))
    terminated, truncated, valid = (torch.zeros((num_steps, n), dtype=torch.bool) for _ in range(3))
    autoreset = np.zeros(n, dtype=bool)
    running = np.zeros(n)
    lengths = np.zeros(n, dtype=int)
    first_return = np.full(n, np.nan)
    first_length = np.zeros(n, dtype=int)
    first_cut = np.zeros(n, dtype=bool)
    offsets, scales = torch.zeros((num_steps, n)), torch.ones((num_steps, n))
    previous = torch.zeros((n, 1))   # last step's exploration noise, normalised units
    fresh = torch.ones((n, 1), dtype=torch.bool)

    for t in range(num_steps):
        obs[t], states[t] = next_obs, next_state
        valid[t] = torch.as_tensor(~autoreset)
        # One (n, 1) draw per step, as get_action_and_value would make it itself.
        xi = torch.randn((n, 1), generator=generator) if noise is None else noise[t]
        # this step's exploration given the last step's noise (None, None: white)
        offset, scale = policy.variants.noise_conditional(previous, fresh)
        if offset is not None:
            offsets[t], scales[t] = offset[:, 0], scale[:, 0]
        action, logprob, _, value = policy.get_action_and_value(
            next_obs, noise=xi, state=policy.critic_input(next_state, offset),
            noise_offset=offset, noise_scale=scale)
        actions[t], logprobs[t], values[t] = action, logprob, value
        if offset is not None:
            previous = offset + scale * policy.action_std() * xi
            # An autoreset step's action is ignored; the step after it starts an episode.
            fresh = ~valid[t].reshape(n, 1)
        o, r, term, trunc, info = envs.step(action.numpy())
        rewards[t] = torch.as_tensor(r, dtype=torch.float32)
        terminated[t], truncated[t] = torch.as_tensor(term), torch.as_tensor(trunc)
        running += np.where(autoreset, 0.0, r)
        lengths += ~autoreset
        done = term | trunc
        first = done & np.isnan(first_return)
        first_return[first], first_length[first], first_cut[first] = (
            running[first], lengths[first], term[first])
        running[done], lengths[done] = 0.0, 0
        autoreset = done
        next_obs, next_state = torch.as_tensor(o), _critic_states(info, n)

    offset = policy.variants.noise_conditional(previous, fresh)[0]
    next_value = policy.get_value(next_obs, policy.critic_input(next_state, offset))
    return Rollout(obs, actions, logprobs, values, rewards, terminated, truncated, valid,
                   next_value, first_return, first_length, first_cut, states, offsets,
                   scales)


def previous_steps(rollout: Rollout) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Each step's predecessor in its environment: its window ``(steps, envs, N, F)``,
    its action ``(steps, envs, 1)``, and ``fresh`` ``(steps, envs)``, True where there is
    none (the rollout's first step, and the first step after an autoreset), as
    `collect_rollout` decides where correlated exploration starts afresh
    (`gustctrl.rl.variants.exploration.exogenous_offsets` reads them)."""
    prev_obs = torch.cat([rollout.obs[:1], rollout.obs[:-1]])
    prev_actions = torch.cat([rollout.actions[:1], rollout.actions[:-1]])
    fresh = torch.cat([torch.ones_like(rollout.valid[:1]), ~rollout.valid[:-1]])
    return prev_obs, prev_actions, fresh


def _critic_states(info: dict[str, Any], n: int) -> torch.Tensor:
    """The ``(n, K)`` critic states of a vector step's info (every sub-environment
    reports one at each step, autoreset steps included)."""
    if "critic_state" not in info or not np.all(info.get("_critic_state", True)):
        raise ValueError("the environments report no critic_state in their infos; "
                         "a gustctrl rollout needs GustLiftEnv or GustLiftVectorEnv")
    return torch.as_tensor(np.asarray(info["critic_state"], dtype=np.float32).reshape(n, -1))


class LocalCollector:
    """Rollouts of a vector environment in this process tree (`make_vector_env`)."""

    def __init__(self, env_config: EnvConfig, num_envs: int, mode: str = "sync") -> None:
        self.envs = make_vector_env(env_config, num_envs, mode)

    def env_attr(self, name: str) -> list[Any]:
        """Attribute ``name`` of every environment, in env order."""
        return list(self.envs.get_attr(name))

    def collect(self, policy: ActorCritic, num_steps: int, seeds: list[int],
                generator: torch.Generator | None = None) -> Rollout:
        return collect_rollout(self.envs, policy, num_steps, seeds, generator)

    def close(self) -> None:
        self.envs.close()
