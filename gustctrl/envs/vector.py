"""The gust lift-regulation task for ``num_envs`` plates at once, as a gymnasium VectorEnv.

`GustLiftVectorEnv` is what ``gymnasium.make_vec("gustctrl/GustLift-v0", num_envs=N,
vectorization_mode="vector_entry_point", ...)`` builds. Every sub-environment is the task
of `gustctrl.envs.single.GustLiftEnv` (same observation window, action scaling, reward,
termination, truncation and info keys: both step through `gustctrl.envs.task.TaskSlot`); on
the IBPM plant the N plates are marched by one `gustctrl.plant.ibpm.BatchedIBPMPlant`,
so one control step of the whole vector is one batched solver call (optionally float32,
optionally on a GPU through ``plant_kwargs={"dtype": "float32", "device": "cuda"}``).
Other plant kinds are stepped one after another (`gustctrl.plant.base.PlantList`).

Seeding and autoreset follow gymnasium's `SyncVectorEnv` over `GustLiftEnv`, so that
sub-environment i of this vector and a single environment seeded alike see the same
gusts and return the same observations and rewards (tested step for step):

- ``reset(seed=s)`` seeds sub-environment i with ``s + i`` (an int) or ``s[i]`` (a list);
  without a seed each keeps its generator (or draws a fresh one the first time);
- autoreset is NEXT_STEP: the step after an episode ends resets that sub-environment
  with gusts from its own generator, ignores its action and returns its first
  observation with reward 0.

`as_vector_env` gives code written for a vector environment a single one as a vector of
one (`OneSlotVectorEnv`), as pretraining's episode loop takes it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding

from gustctrl.envs.single import GustLiftEnv
from gustctrl.envs.task import (
    TaskSlot,
    check_task,
    default_episode_steps,
    reward_config,
)
from gustctrl.gusts import GustSequence, sample_gusts
from gustctrl.plant.base import PlantList
from gustctrl.plant.factory import make_plant_batch, plant_record
from gustctrl.plant.observation import check_observation_extras, plant_meta
from gustctrl.reward import RewardConfig

__all__ = ["GustLiftVectorEnv", "OneSlotVectorEnv", "as_vector_env"]


class GustLiftVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` copies of the gust task on one batched plant (see the module docstring).

    Parameters
    ----------
    num_envs : int
        Number of sub-environments.
    pivot, n_gusts, episode_steps, plant, plant_kwargs, window, sensor_positions, reward,
    cl_ref, render_mode, observation_extras
        As for `gustctrl.envs.single.GustLiftEnv`; the default plant here is ``"ibpm"``.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": [], "autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, pivot: str | float = "mid", n_gusts: int = 1,
                 episode_steps: int | None = None, plant: str = "ibpm",
                 plant_kwargs: Mapping[str, Any] | None = None, window: int = 20,
                 sensor_positions: Sequence[float] | None = None,
                 reward: RewardConfig | Mapping[str, float] | None = None,
                 cl_ref: float | None = None, render_mode: str | None = None,
                 observation_extras: Sequence[str] | None = None) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) \
                or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        check_task(pivot, n_gusts, episode_steps, window, render_mode)
        self.observation_extras = check_observation_extras(observation_extras)
        if not isinstance(plant, str):
            raise TypeError(f"plant must be a kind string, got {plant!r}")
        self.num_envs = int(num_envs)
        self.pivot, self.n_gusts = pivot, int(n_gusts)
        self.reward_config = reward_config(reward, cl_ref)
        self.render_mode = render_mode
        self.plants = make_plant_batch(plant, pivot, self.num_envs,
                                       sensor_positions=sensor_positions,
                                       **dict(plant_kwargs or {}))
        p = self.plants
        self.episode_steps = int(episode_steps or default_episode_steps(self.n_gusts,
                                                                        p.dt_control))
        lo, hi = (float(v) for v in p.action_limits)
        self._action_mid, self._action_half = 0.5 * (hi + lo), 0.5 * (hi - lo)
        self._slots = [TaskSlot(window, p.observation_size + len(self.observation_extras),
                                self.observation_extras, self.episode_steps,
                                self.reward_config, p.dt_control)
                       for _ in range(self.num_envs)]
        shape = self._slots[0].window.shape
        self.single_observation_space = gym.spaces.Box(
            -np.inf, np.inf, shape=shape, dtype=np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(
            self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._obs = np.zeros((self.num_envs, *shape), dtype=np.float32)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._started = False

    # -- what the trainer reads -----------------------------------------------------------
    @property
    def plant_meta(self) -> dict[str, Any]:
        """What a trained policy must know about the plant (`GustLiftEnv.plant_meta`)."""
        return plant_meta(self.plants, self._slots[0].window.shape[0], self.observation_extras,
                          plant_record(self.plants))

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """The attribute ``name`` of every sub-environment (they share it)."""
        return (getattr(self, name),) * self.num_envs

    def to_physical(self, action: np.ndarray) -> np.ndarray:
        """Physical pitch accelerations of normalised actions (clipped to [-1, 1] first)."""
        return self._action_mid + self._action_half * np.clip(action, -1.0, 1.0)

    def to_normalised(self, alpha_ddot: float) -> float:
        """Normalised action of a physical pitch acceleration (not clipped), as
        `gustctrl.envs.single.GustLiftEnv.to_normalised`."""
        return (float(alpha_ddot) - self._action_mid) / self._action_half

    @property
    def measurements(self) -> tuple[Any, ...]:
        """The latest `Measurement` of every sub-environment (what a classical controller
        would be given there; None before the first reset)."""
        return tuple(slot.measurement for slot in self._slots)

    # -- gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: Mapping[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode in every sub-environment, or in those of ``options["reset_mask"]``.

        Options, following gymnasium's vector conventions:

        - ``"gusts": [g_0, ..., g_{N-1}]`` fixes the gusts per sub-environment, as
          ``reset(options={"gusts": ...})`` of `GustLiftEnv` does for one: each entry a
          `GustSequence`, a list of gust dicts, or None to sample from that slot's generator;
        - ``"reset_mask"``: a bool array of shape ``(num_envs,)``, as for gymnasium's
          `SyncVectorEnv`: only the sub-environments it marks start anew (with their
          ``seed`` and ``gusts`` entries); the others keep their episode, their
          observations are returned unchanged and their infos left out.
        """
        options = dict(options or {})
        unknown = set(options) - {"gusts", "reset_mask"}
        if unknown:
            raise ValueError(f"reset options: unknown key(s) {sorted(unknown)}; valid: "
                             "['gusts', 'reset_mask']")
        idx = self._reset_indices(options.get("reset_mask"))
        fixed = options.get("gusts")
        if fixed is not None:
            if isinstance(fixed, GustSequence) or len(fixed) != self.num_envs:
                raise ValueError(f"reset options: 'gusts' must list one entry (or None) per "
                                 f"sub-environment ({self.num_envs})")
            fixed = [g if g is None or isinstance(g, GustSequence) else
                     GustSequence.from_list(g) for g in fixed]
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int | np.integer):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"give one seed per sub-environment ({self.num_envs}), "
                                 f"got {len(seeds)}")
        for i in idx:
            if seeds[i] is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
        infos = self._start(idx, fixed=fixed)
        self._autoreset[idx] = False
        self._started = True
        return self._obs.copy(), infos

    def _reset_indices(self, mask: Any) -> list[int]:
        """The sub-environments a reset addresses: all, or those of ``options["reset_mask"]``
        (checked as gymnasium's `SyncVectorEnv` checks it)."""
        if mask is None:
            return list(range(self.num_envs))
        if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ \
                or mask.shape != (self.num_envs,):
            raise ValueError(f"reset options: 'reset_mask' must be a numpy bool array of shape "
                             f"({self.num_envs},), got {mask!r}")
        if not mask.any():
            raise ValueError("reset options: 'reset_mask' marks no sub-environment")
        if not self._started and not mask.all():
            raise ValueError("reset options: the first reset must start every "
                             "sub-environment ('reset_mask' all True or absent)")
        return np.flatnonzero(mask).tolist()

    def step(self, actions: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions, dtype=float)
        if a.size != self.num_envs:
            raise ValueError(f"actions must hold one value per sub-environment "
                             f"({self.num_envs}), got shape {np.shape(actions)}")
        a = a.reshape(self.num_envs)
        stepping = ~self._autoreset
        bad = np.flatnonzero(stepping & ~np.isfinite(a))
        if len(bad):
            raise ValueError(f"actions must be finite (sub-environments {bad.tolist()}); "
                             "the environment is unchanged")
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {}
        restart = np.flatnonzero(self._autoreset).tolist()
        commanded = self.to_physical(np.where(stepping, a, 0.0))
        res = self.plants.step(commanded, active=stepping)
        if res.diverged:
            i, exc = min(res.diverged.items())
            raise RuntimeError(f"sub-environment {i}: {exc}; the plants that diverged are back "
                               "at their state before this step, reset the environment")
        for i, m in sorted(res.measurements.items()):
            self._obs[i], rewards[i], terminated[i], truncated[i], info = \
                self._slots[i].advance(m, bool(res.cut[i]), commanded[i])
            infos = self._add_info(infos, info, i)
        if restart:
            infos = self._start(restart, infos)
        self._autoreset = terminated | truncated
        return self._obs.copy(), rewards, terminated, truncated, infos

    # -- helpers ------------------------------------------------------------------------------
    def _start(self, idx: list[int], infos: dict[str, Any] | None = None,
               fixed: Sequence[GustSequence | None] | None = None) -> dict[str, Any]:
        """New episodes in sub-environments ``idx`` (gusts from ``fixed[i]`` where given,
        else from each one's generator); their reset infos are added to ``infos``."""
        gusts = [fixed[i] if fixed is not None and fixed[i] is not None
                 else sample_gusts(self.n_gusts, self._rngs[i]) for i in idx]
        infos = {} if infos is None else infos
        for i, g, m in zip(idx, gusts, self.plants.reset(gusts, idx), strict=True):
            self._obs[i], info = self._slots[i].start(m, g)
            infos = self._add_info(infos, info, i)
        return infos

    def close_extras(self, **kwargs: Any) -> None:
        pass

    def __repr__(self) -> str:
        return (f"GustLiftVectorEnv(num_envs={self.num_envs}, pivot={self.pivot!r}, "
                f"n_gusts={self.n_gusts}, plant={type(self.plants).__name__})")


class OneSlotVectorEnv(gym.vector.VectorEnv):
    """A `gustctrl.envs.single.GustLiftEnv` seen as a vector environment of one sub-environment,
    so that code written for `GustLiftVectorEnv` drives a single environment too (as
    Stable-Baselines3 wraps one in ``DummyVecEnv``). Its reset and step are the single
    environment's, their results given one leading axis of size one; it does not
    autoreset (step after an episode ends raises, as the single environment does).
    """

    def __init__(self, env: GustLiftEnv) -> None:
        self.env = env
        self.num_envs = 1
        self.plants = PlantList([env.plant])
        self.single_observation_space = env.observation_space
        self.single_action_space = env.action_space
        self.observation_space = gym.vector.utils.batch_space(env.observation_space, 1)
        self.action_space = gym.vector.utils.batch_space(env.action_space, 1)

    @property
    def plant_meta(self) -> dict[str, Any]:
        return self.env.plant_meta

    @property
    def measurements(self) -> tuple[Any, ...]:
        return (self.env.measurement,)

    def to_normalised(self, alpha_ddot: float) -> float:
        return self.env.to_normalised(alpha_ddot)

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: Mapping[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """``seed`` an int or a list of one; ``options={"gusts": [g]}`` and
        ``"reset_mask"`` as for `GustLiftVectorEnv.reset` (a mask must mark the one slot)."""
        if seed is not None and not isinstance(seed, int | np.integer):
            (seed,) = seed
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is not None and not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_
                                     and mask.shape == (1,) and mask[0]):
            raise ValueError(f"reset options: 'reset_mask' must be np.array([True]) for a "
                             f"vector of one, got {mask!r}")
        if options.get("gusts") is not None:
            (options["gusts"],) = options["gusts"]
        obs, info = self.env.reset(seed=seed, options=options or None)
        return obs[None], self._add_info({}, info, 0)

    def step(self, actions: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        obs, r, terminated, truncated, info = self.env.step(np.asarray(actions).reshape(1))
        return (obs[None], np.array([r]), np.array([terminated]), np.array([truncated]),
                self._add_info({}, info, 0))


def as_vector_env(env: GustLiftEnv | gym.vector.VectorEnv) -> gym.vector.VectorEnv:
    """``env`` itself if it is a vector environment, else its `OneSlotVectorEnv`: the one
    place where a single environment becomes a batch of one."""
    return env if isinstance(env, gym.vector.VectorEnv) else OneSlotVectorEnv(env)
