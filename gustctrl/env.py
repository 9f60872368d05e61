"""The gust lift-regulation task as a gymnasium environment (paper Sec. II.B).

`GustLiftEnv` wraps any `gustctrl.plant.base.Plant`: each episode starts the plate at
alpha = 0 in the undisturbed flow with ``n_gusts`` gusts drawn from Table I, and the agent
commands the pitch acceleration once per control step.

Observation
    A float32 array of shape ``(window, n_sensors + 2 + len(observation_extras))``: the
    last ``window`` observation vectors [C_dp(1..n), C_L, alpha] (the paper's), oldest
    first, newest last, each followed by the `gustctrl.plant.base.OBSERVATION_EXTRAS`
    asked for (beyond the paper: ``"alpha_dot"``, ``"action"``, the applied pitch
    acceleration of the step that ended). At reset the window is filled by repeating the
    first observation.
Action
    A float32 array of shape ``(1,)`` in the *normalised* range [-1, 1], mapped linearly
    onto the plant's input limits (alpha_ddot in [-10, 10] for the paper's plants). Actions
    outside [-1, 1] (a Gaussian policy samples them) are clipped, exactly as the plant's
    saturation would; NaN or infinite actions are refused without touching the state.
Reward
    `gustctrl.reward.step_reward` of the lift in the measurement that the step returns and
    of the *applied* pitch accelerations of this and the previous step (a_{-1} = 0).
Termination and truncation
    ``terminated`` when |alpha| exceeds the plant's pitch limit (that step's reward carries
    the -100); ``truncated`` when the episode reaches ``episode_steps`` control steps.
Info
    The full measurement (`Measurement.to_dict`, C_dp as an array), the step index, the
    commanded and applied physical actions, the `critic_state` (what a privileged critic
    may know: the episode's progress and its gusts); at reset also the episode's gusts.

The task's bookkeeping of an episode after each plant reset and step (window, reward,
termination, truncation, info) is `TaskSlot`, the one step function of this environment
and of every sub-environment of `gustctrl.vector_env.GustLiftVectorEnv`.

``import gustctrl`` registers the environment as ``"gustctrl/GustLift-v0"`` (by import
path, without loading this module; importing this module imports gustctrl first), so
``gymnasium.make("gustctrl/GustLift-v0", pivot="quarter")`` or `make_env` builds it;
``gymnasium.make_vec(..., num_envs=24, vectorization_mode="vector_entry_point")`` builds
`gustctrl.vector_env.GustLiftVectorEnv`, which marches all IBPM plates in one batched
solver.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import fields
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from gustctrl.controllers.base import DT_CONTROL
from gustctrl.controllers.window import ObservationWindow
from gustctrl.gusts import PAPER_GUST_STRENGTH, TABLE_I, GustSequence, sample_gusts
from gustctrl.plant.base import Measurement, Plant, check_observation_extras, pivot_offset
from gustctrl.plant.factory import make_plant, plant_record
from gustctrl.reward import RewardConfig, step_reward
from gustctrl.sim import resolve_steps

__all__ = [
    "CRITIC_GUST_SLOTS",
    "CRITIC_STATE_SIZE",
    "ENV_ID",
    "GustLiftEnv",
    "ObservationWindow",
    "TaskSlot",
    "check_task",
    "critic_state",
    "default_episode_steps",
    "make_env",
    "make_plant",
    "plant_meta",
    "step_info",
]

ENV_ID = "gustctrl/GustLift-v0"

PlantFactory = Callable[..., Plant]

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
    carry the unpredictable size of the next gust (`gustctrl.rl`, ``network.critic_state``).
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


def plant_meta(plant: Any, window: int, extras: tuple[str, ...] = ()) -> dict[str, Any]:
    """What a policy trained on ``plant`` with observation ``window`` and observation
    ``extras`` must know about it to be deployed on another one (a plant or a batch of
    plants). ``observation_size`` is the length of one observation vector the policy
    reads: the plant's [C_dp, C_L, alpha] and the extras; ``plant`` is the plant itself,
    a `gustctrl.plant.factory.PlantSpec` dict with its typed settings in full
    (`plant_record`; absent for a plant without typed settings)."""
    record = plant_record(plant)
    return {
        "dt_control": float(plant.dt_control),
        "action_limits": [float(v) for v in plant.action_limits],
        "pivot": float(plant.pivot),
        "sensor_positions": [float(v) for v in plant.sensor_positions],
        "observation_size": int(plant.observation_size) + len(extras),
        "observation_extras": list(extras),
        "window": int(window),
        "alpha_limit": float(plant.alpha_limit),
        **({} if record is None else {"plant": record}),
    }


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


def _reward_config(reward: RewardConfig | Mapping[str, float] | None,
                   cl_ref: float | None) -> RewardConfig:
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
    `gustctrl.vector_env.GustLiftVectorEnv` keep it: the observation window, the step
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


class GustLiftEnv(gym.Env):
    """Lift regulation of a pitching plate in random vortex gusts (see the module docstring).

    Parameters
    ----------
    pivot : {"mid", "quarter"} or float
        Pitch axis (offset from mid-chord, positive downstream).
    n_gusts : int
        Gusts per episode, drawn with `gustctrl.gusts.sample_gusts` from ``self.np_random``.
    episode_steps : int, optional
        Control steps before truncation; default `default_episode_steps` (100 up to three
        gusts, 200 for eight).
    plant : str or callable
        ``"linear"``, ``"ibpm"``, ``"module:factory"``, or a factory (see `make_plant`).
    plant_kwargs : dict, optional
        Extra constructor arguments for the plant.
    window : int
        Observation window length N (the paper uses 20).
    sensor_positions : sequence of float, optional
        Pressure-sensor chord positions passed to the plant (its default otherwise).
    reward : RewardConfig or dict, optional
        Reward scales; default the paper's.
    cl_ref : float, optional
        Reference lift (overrides ``reward.cl_ref``).
    observation_extras : sequence of str, optional
        `gustctrl.plant.base.OBSERVATION_EXTRAS` appended to each observation vector
        (beyond the paper; default none).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"],
                                          "render_fps": round(1 / DT_CONTROL)}

    def __init__(self, pivot: str | float = "mid", n_gusts: int = 1,
                 episode_steps: int | None = None, plant: str | PlantFactory = "ibpm",
                 plant_kwargs: Mapping[str, Any] | None = None, window: int = 20,
                 sensor_positions: Sequence[float] | None = None,
                 reward: RewardConfig | Mapping[str, float] | None = None,
                 cl_ref: float | None = None, render_mode: str | None = None,
                 observation_extras: Sequence[str] | None = None) -> None:
        check_task(pivot, n_gusts, episode_steps, window, render_mode)
        self.observation_extras = check_observation_extras(observation_extras)
        self.pivot = pivot
        self.n_gusts = int(n_gusts)
        self.reward_config = _reward_config(reward, cl_ref)
        self.render_mode = render_mode
        self.plant = make_plant(plant, pivot, sensor_positions=sensor_positions,
                                **dict(plant_kwargs or {}))
        self.episode_steps = int(episode_steps or default_episode_steps(self.n_gusts,
                                                                        self.plant.dt_control))

        lo, hi = (float(v) for v in self.plant.action_limits)
        self._action_mid, self._action_half = 0.5 * (hi + lo), 0.5 * (hi - lo)
        self._slot = TaskSlot(window, self.plant.observation_size + len(self.observation_extras),
                              self.observation_extras, self.episode_steps, self.reward_config,
                              self.plant.dt_control)
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, shape=self._slot.window.shape, dtype=np.float32
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._done = True
        # (t, C_L, applied alpha_ddot) of the episode so far, kept only for `render`
        self._history: list[tuple[float, float, float]] = []

    # -- conversions --------------------------------------------------------------------
    def to_physical(self, action: float | np.ndarray) -> float:
        """Physical pitch acceleration of a normalised action (clipped to [-1, 1] first)."""
        a = float(np.clip(np.asarray(action, dtype=float).reshape(-1)[0], -1.0, 1.0))
        return self._action_mid + self._action_half * a

    def to_normalised(self, alpha_ddot: float) -> float:
        """Normalised action of a physical pitch acceleration (not clipped)."""
        return (float(alpha_ddot) - self._action_mid) / self._action_half

    # -- introspection --------------------------------------------------------------------
    @property
    def measurement(self) -> Measurement | None:
        """The latest measurement (what a classical controller would be given)."""
        return self._slot.measurement

    @property
    def gusts(self) -> GustSequence | None:
        return self._slot.gusts

    @property
    def plant_meta(self) -> dict[str, Any]:
        """What a trained policy must know about the plant to be deployed on another one."""
        return plant_meta(self.plant, self._slot.window.shape[0], self.observation_extras)

    # -- gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None,
              options: Mapping[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options={"gusts": GustSequence | list of dicts}`` fixes the gusts."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"gusts"}
        if unknown:
            raise ValueError(f"reset options: unknown key(s) {sorted(unknown)}; valid: ['gusts']")
        gusts = options.get("gusts")
        if gusts is None:
            gusts = sample_gusts(self.n_gusts, self.np_random)
        elif not isinstance(gusts, GustSequence):
            gusts = GustSequence.from_list(gusts)
        m = self.plant.reset(gusts)
        self._done = False
        self._history = [(m.t, m.cl, 0.0)] if self.render_mode is not None else []
        return self._slot.start(m, gusts)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._done:
            raise RuntimeError("the episode is over (terminated or truncated); call reset() first")
        try:
            # dtype=float alone would turn None into nan and "0.5" into 0.5
            if action is None or isinstance(action, str | bytes):
                raise TypeError
            a = np.asarray(action, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise TypeError(f"action must be a number or an array of one number, got "
                            f"{action!r}; the environment is unchanged") from None
        if a.shape != (1,):
            raise ValueError(f"action must hold exactly one value, got shape {np.shape(action)}")
        if not math.isfinite(a[0]):
            raise ValueError(f"action must be finite, got {float(a[0])}; the environment is "
                             "unchanged")
        commanded = self.to_physical(a)
        m, cut = self.plant.step(commanded)
        if self.render_mode is not None:
            self._history.append((m.t, m.cl, float(m.action)))
        obs, reward, terminated, truncated, info = self._slot.advance(m, cut, commanded)
        self._done = terminated or truncated
        return obs, reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """With ``render_mode="rgb_array"``: C_L(t) and the applied alpha_ddot(t) of the
        episode so far, as a ``(H, W, 3)`` uint8 image; None without a render mode."""
        if self.render_mode is None:
            return None
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        t, cl, a = (np.asarray(c) for c in zip(*self._history, strict=True)) \
            if self._history else (np.zeros(1),) * 3
        fig = Figure(figsize=(4.0, 3.0), dpi=80, layout="constrained")
        ax_cl, ax_a = fig.subplots(2, 1, sharex=True)
        ax_cl.plot(t, cl, color="#1f4fd6")
        ax_cl.axhline(0.0, color="k", lw=0.6)
        ax_a.step(t, a, where="pre", color="#1f4fd6")
        ax_cl.set_ylabel("$C_L$")
        ax_a.set_ylabel(r"$\ddot\alpha$")
        ax_a.set_xlabel("$t^*$")
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def make_env(**kwargs: Any) -> gym.Env:
    """``gymnasium.make("gustctrl/GustLift-v0", **kwargs)``: a `GustLiftEnv` with
    gymnasium's standard wrappers (order enforcing, passive environment checker).

    The keyword arguments are those of `GustLiftEnv` (``pivot``, ``n_gusts``, ``plant``, ...)
    and of `gymnasium.make` (``max_episode_steps``, ...).
    """
    return gym.make(ENV_ID, **kwargs)
