"""The gust task's bookkeeping of one episode, shared by the single and the vector environment.

`TaskSlot` is the task's reset and step after the plant's (observation window, reward,
termination, truncation, info): `gustctrl.envs.single.GustLiftEnv` keeps one, every
sub-environment of `gustctrl.envs.vector.GustLiftVectorEnv` keeps one, so the two forms
of the task cannot drift apart. Beside it: the checks of the task's arguments, the
episode length of the paper, the info dict of a step and `critic_state`, what a
privileged critic may know about the episode (paper Sec. II.B; the critic beyond it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

import numpy as np

from gustctrl.controllers.base import DT_CONTROL
from gustctrl.gusts import PAPER_GUST_STRENGTH, TABLE_I, GustSequence
from gustctrl.plant.base import Measurement, pivot_offset
from gustctrl.plant.observation import ObservationWindow
from gustctrl.reward import RewardConfig, step_reward
from gustctrl.sim import resolve_steps

__all__ = [
    "CRITIC_GUST_SLOTS",
    "CRITIC_STATE_SIZE",
    "RENDER_MODES",
    "TaskSlot",
    "check_task",
    "critic_state",
    "default_episode_steps",
    "reward_config",
    "step_info",
]

#: Gust slots of `critic_state` (the most gusts of any case set); later gusts are left out.
CRITIC_GUST_SLOTS = 8
_SLOT = 5
#: Length of `critic_state`: the progress, then five numbers per gust slot.
CRITIC_STATE_SIZE = 1 + _SLOT * CRITIC_GUST_SLOTS
# How far from a gust's peak its time feature saturates, in temporal spreads: the force
# is below 1e-10 of its peak there, so only "long before" and "long after" are left.
_TIME_SPREADS = 5.0


def critic_state(gusts: GustSequence, step: int, episode_steps: int,
                 dt_control: float) -> np.ndarray:
    """What a privileged critic may know at control step ``step``, float32 of length
    `CRITIC_STATE_SIZE`: the episode's progress ``step / episode_steps``, then per gust
    slot (by order of the sequence) whether it holds a gust, its vertical impulse Dy (times
    its strength relative to `PAPER_GUST_STRENGTH`), its height y0 and spread sigma_x
    (scaled to about [-1, 1] over Table I), and the time since its peak in temporal
    spreads, clipped to +-5 and divided by 5.

    The policy never sees this: it is for an asymmetric actor-critic, whose value
    function knows the gusts still to come, so that the advantages of a step no longer
    carry the unpredictable size of the next gust (`gustctrl.rl.variants.critic`,
    ``variants.critic.state``).
    """
    out = np.zeros(CRITIC_STATE_SIZE, dtype=np.float32)
    out[0] = step / episode_steps
    t = step * dt_control
    (s_lo, s_hi), y_hi = TABLE_I["sigma"], TABLE_I["y0"][1]
    for k, g in enumerate(list(gusts)[:CRITIC_GUST_SLOTS]):
        lag = np.clip((t - g.t0) / g.sigma_t, -_TIME_SPREADS, _TIME_SPREADS) / _TIME_SPREADS
        out[1 + _SLOT * k:1 + _SLOT * (k + 1)] = (
            1.0, g.Dy * g.strength / PAPER_GUST_STRENGTH, g.y0 / y_hi,
            (2.0 * g.sigma_x - s_lo - s_hi) / (s_hi - s_lo), lag)
    return out


def default_episode_steps(n_gusts: int, dt_control: float = DT_CONTROL) -> int:
    """Control steps of the paper's episode length (`gustctrl.sim.episode_duration`):
    100 steps (3 time units) up to three gusts, 200 (6 time units) for eight."""
    return resolve_steps(dt_control, int(n_gusts))


#: What ``render_mode`` may be: None, or "rgb_array" (the episode's lift and pitch
#: acceleration so far as an RGB image, e.g. for Stable-Baselines3's video recorders,
#: which ask for it by default).
RENDER_MODES = (None, "rgb_array")


def check_task(pivot: str | float, n_gusts: int, episode_steps: int | None, window: int,
               render_mode: str | None) -> None:
    """Refuse bad task arguments before a possibly expensive plant is built."""
    if not isinstance(n_gusts, int | np.integer) or n_gusts < 0:
        raise ValueError(f"n_gusts must be a non-negative integer, got {n_gusts!r}")
    if episode_steps is not None and (
            not isinstance(episode_steps, int | np.integer) or episode_steps < 1):
        raise ValueError(f"episode_steps must be a positive integer, got {episode_steps!r}")
    if not isinstance(window, int | np.integer) or window < 1:
        raise ValueError(f"window must be a positive integer, got {window!r}")
    if render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be one of {list(RENDER_MODES)}, got {render_mode!r}")
    pivot_offset(pivot)


def step_info(m: Measurement, step: int, commanded: float,
              critic: np.ndarray) -> dict[str, Any]:
    """The info dict of a step (or reset): the measurement (C_dp as an array), the step
    index, the commanded physical action and the `critic_state` ``critic`` (shared by the
    single and vector envs)."""
    info = m.to_dict()
    info["cdp"] = np.asarray(m.cdp, dtype=float).copy()
    info["step"] = int(step)
    info["commanded_action"] = float(commanded)
    info["critic_state"] = critic
    return info


def reward_config(reward: RewardConfig | Mapping[str, float] | None,
                  cl_ref: float | None) -> RewardConfig:
    """The task's `RewardConfig` from ``reward`` (None: the paper's; a mapping: its keys,
    unknown ones refused by name) with ``cl_ref`` overriding its reference lift; scales
    must be finite and positive, the reference and the truncation penalty finite."""
    if reward is None:
        reward = RewardConfig()
    elif isinstance(reward, Mapping):
        known = {f.name for f in fields(RewardConfig)}
        unknown = set(reward) - known
        if unknown:
            raise ValueError(
                f"reward: unknown key(s) {sorted(unknown)}; valid keys: {sorted(known)}")
        reward = RewardConfig(**{k: float(v) for k, v in reward.items()})
    elif not isinstance(reward, RewardConfig):
        raise TypeError(f"reward must be a RewardConfig or a mapping, got {type(reward).__name__}")
    if cl_ref is not None:
        reward = RewardConfig(**{**reward.to_dict(), "cl_ref": float(cl_ref)})
    for name in ("cl_scale", "action_scale"):
        value = getattr(reward, name)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"reward.{name} must be a finite number > 0, got {value!r}")
    for name in ("cl_ref", "truncation_penalty"):
        if not math.isfinite(getattr(reward, name)):
            raise ValueError(f"reward.{name} must be finite, got {getattr(reward, name)!r}")
    return reward


class TaskSlot:
    """One episode of the task as `GustLiftEnv` and every sub-environment of
    `gustctrl.envs.vector.GustLiftVectorEnv` keep it: the observation window, the step
    count, the previous applied action, the latest measurement and the gusts. `start` and
    `advance` are the task's reset and step after the plant's (one step function for the
    single and the vector environment).
    """

    def __init__(self, window: int, n_features: int, extras: tuple[str, ...],
                 episode_steps: int, reward: RewardConfig, dt_control: float) -> None:
        self.window = ObservationWindow(int(window), n_features)
        self.extras, self.episode_steps = extras, int(episode_steps)
        self.reward_config, self.dt_control = reward, float(dt_control)
        self.measurement: Measurement | None = None
        self.gusts: GustSequence | None = None
        self.steps = 0
        self.prev_applied = 0.0

    def start(self, m: Measurement, gusts: GustSequence) -> tuple[np.ndarray, dict[str, Any]]:
        """A new episode from the plant's first measurement ``m``: (observation, info)."""
        self.measurement, self.gusts = m, gusts
        self.steps, self.prev_applied = 0, 0.0
        obs = self.window.reset(m.observation(self.extras))
        info = step_info(m, 0, 0.0, self.critic_state())
        info["gusts"] = gusts.to_list()
        return obs, info

    def advance(self, m: Measurement, cut: bool, commanded: float
                ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """The plant stepped to ``m`` (``cut`` at the pitch limit) on the physical command
        ``commanded``: (observation, reward, terminated, truncated, info)."""
        self.steps += 1
        reward = step_reward(m.cl, m.action, self.prev_applied, bool(cut), self.reward_config,
                             step=self.steps, t=m.t)
        self.prev_applied = float(m.action)
        self.measurement = m
        terminated = bool(cut)
        truncated = not terminated and self.steps >= self.episode_steps
        obs = self.window.push(m.observation(self.extras))
        return (obs, float(reward), terminated, truncated,
                step_info(m, self.steps, commanded, self.critic_state()))

    def critic_state(self) -> np.ndarray:
        return critic_state(self.gusts, self.steps, self.episode_steps, self.dt_control)


