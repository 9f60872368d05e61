"""The gust lift-regulation task as a gymnasium environment (paper Sec. II.B).

`GustLiftEnv` wraps any `gustctrl.plant.base.Plant`: each episode starts the plate at
alpha = 0 in the undisturbed flow with ``n_gusts`` gusts drawn from Table I, and the agent
commands the pitch acceleration once per control step.

Observation
    A float32 array of shape ``(window, n_sensors + 2 + len(observation_extras))``: the
    last ``window`` observation vectors [C_dp(1..n), C_L, alpha] (the paper's), oldest
    first, newest last, each followed by the `gustctrl.plant.observation.OBSERVATION_EXTRAS`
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

Its bookkeeping of an episode after each plant reset and step (window, reward,
termination, truncation, info) is `gustctrl.envs.task.TaskSlot`, the one step function of
this environment and of every sub-environment of `gustctrl.envs.vector.GustLiftVectorEnv`.

Importing `gustctrl` (hence `gustctrl.envs`) registers it with gymnasium as
``"gustctrl/GustLift-v0"`` (`gustctrl.envs.ENV_ID`), so
``gymnasium.make("gustctrl/GustLift-v0", pivot="quarter")`` or `make_env` builds it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from gustctrl.controllers.base import DT_CONTROL
from gustctrl.envs import ENV_ID
from gustctrl.envs.task import (
    TaskSlot,
    check_task,
    default_episode_steps,
    reward_config,
)
from gustctrl.gusts import GustSequence, sample_gusts
from gustctrl.plant.base import Measurement, Plant
from gustctrl.plant.factory import make_plant, plant_record
from gustctrl.plant.observation import check_observation_extras, plant_meta
from gustctrl.reward import RewardConfig

__all__ = ["GustLiftEnv", "make_env"]

PlantFactory = Callable[..., Plant]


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
        `gustctrl.plant.observation.OBSERVATION_EXTRAS` appended to each observation vector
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
        self.reward_config = reward_config(reward, cl_ref)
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
        return plant_meta(self.plant, self._slot.window.shape[0], self.observation_extras,
                          plant_record(self.plant))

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
