"""Training configurations: plain dataclasses, loaded from JSON or TOML and validated.

A `TrainConfig` holds everything that defines a run: the environment (`EnvConfig`), the
network (`NetworkConfig`), PPO (`PPOConfig`), optional expert pretraining
(`PretrainConfig`), the initial policy for transfer (`InitConfig`), an optional cheaper
stage that trains first and hands its policy over (`WarmStartConfig`, multi-fidelity), for
``ppo.vector = "ray"`` where the rollouts run (`RayConfig`), and the training variants beyond
the paper (``variants``, `gustctrl.rl.variants`). The shipped
configurations of the paper's Table II are in ``configs/``. Unknown keys and out-of-range
values are refused with a message that names the key and its valid range.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, get_type_hints

from gustctrl.controllers.base import DT_CONTROL as _PAPER_DT
from gustctrl.envs.single import GustLiftEnv
from gustctrl.errors import file_problem
from gustctrl.limits import check_limit
from gustctrl.plant.base import pivot_offset
from gustctrl.plant.factory import PlantSpec
from gustctrl.plant.observation import check_observation_extras
from gustctrl.reward import RewardConfig
from gustctrl.rl.variants import Variants, translate_legacy
from gustctrl.rl.variants.base import in_range as _in_range
from gustctrl.rl.variants.base import require as _require
from gustctrl.sim import episode_duration

#: Vector environments `gustctrl.rl.rollout.make_vector_env` builds in one process tree; a
#: Ray rollout actor builds its own environments with one of these. Absent (None): the
#: batched plant for the IBPM plant, sync otherwise.
LOCAL_VECTOR_MODES = ("batched", "sync", "async")
#: Every value of ``ppo.vector``.
VECTOR_MODES = (*LOCAL_VECTOR_MODES, "ray")

__all__ = [
    "EnvConfig",
    "InitConfig",
    "NetworkConfig",
    "PPOConfig",
    "PretrainConfig",
    "RayConfig",
    "TrainConfig",
    "WarmStartConfig",
    "load_config",
    "recipe_dirs",
    "resolve_config",
    "warm_start_stage",
]


def _positive_int(section: str, name: str, value: Any) -> None:
    _require(isinstance(value, int) and not isinstance(value, bool) and value >= 1,
             f"{section}.{name} must be an integer >= 1, got {value!r}")


def _limited(section: str, name: str, value: Any, kind: str) -> None:
    """``section.name`` is at most the limit ``kind`` of `gustctrl.limits.LIMITS`."""
    check_limit(kind, value, f"{section}.{name}")


def _check_flags(section: str, part: Any) -> None:
    """Refuse a non-boolean value for a boolean option: JSON "false" or 0 would otherwise
    be read as a truth value ("false" as true) and silently change the run."""
    # The annotations are strings (postponed evaluation), so resolve them first.
    hints = get_type_hints(type(part))
    for f in fields(part):
        value = getattr(part, f.name)
        if hints[f.name] is bool and not isinstance(value, bool):
            raise ValueError(f"{section}.{f.name} must be true or false, got {value!r}")


@dataclass(frozen=True)
class EnvConfig:
    """Arguments of `gustctrl.envs.single.GustLiftEnv` (see there).

    ``plant`` (the kind), ``pivot``, ``sensor_positions`` and ``plant_kwargs`` describe
    the plant as one `gustctrl.plant.factory.PlantSpec` (`plant_spec`); ``plant_kwargs``
    is checked through the plant's typed settings (`gustctrl.plant.ibpm_config.IBPMConfig`
    for the IBPM plant: unknown or invalid keys are refused by name), which the trained
    policy's ``plant_meta`` then records in full.
    """

    pivot: str | float = "mid"
    n_gusts: int = 1
    episode_steps: int | None = None
    plant: str = "ibpm"
    plant_kwargs: dict[str, Any] = field(default_factory=dict)
    window: int = 20
    sensor_positions: list[float] | None = None
    reward: RewardConfig = field(default_factory=RewardConfig)
    observation_extras: list[str] = field(default_factory=list)

    def validate(self) -> None:
        pivot_offset(self.pivot)
        try:
            check_observation_extras(self.observation_extras)
        except ValueError as exc:
            raise ValueError(f"env.{exc}") from None
        _require(isinstance(self.n_gusts, int) and self.n_gusts >= 0,
                 f"env.n_gusts must be an integer >= 0, got {self.n_gusts!r}")
        _limited("env", "n_gusts", self.n_gusts, "gusts")
        if self.episode_steps is not None:
            _positive_int("env", "episode_steps", self.episode_steps)
            _limited("env", "episode_steps", self.episode_steps, "episode_steps")
        _positive_int("env", "window", self.window)
        _limited("env", "window", self.window, "window")
        _require(isinstance(self.plant, str), f"env.plant must be a string, got {self.plant!r}")
        _require(isinstance(self.plant_kwargs, dict),
                 f"env.plant_kwargs must be a table/object, got {self.plant_kwargs!r}")
        for key in ("pivot", "sensor_positions"):
            _require(key not in self.plant_kwargs,
                     f"env.plant_kwargs.{key}: set env.{key} instead")
        try:
            self.plant_spec().settings()
        except ValueError as exc:
            raise ValueError(f"env.plant_kwargs: {exc}") from None

    def plant_spec(self) -> PlantSpec:
        """The plant of this environment as a `PlantSpec`: calling it is the
        ``make_plant`` call the environment makes."""
        options = dict(self.plant_kwargs)
        if self.sensor_positions is not None:
            options["sensor_positions"] = list(self.sensor_positions)
        return PlantSpec(self.plant, self.pivot, options)

    def env_kwargs(self) -> dict[str, Any]:
        return {
            "pivot": self.pivot, "n_gusts": self.n_gusts, "episode_steps": self.episode_steps,
            "plant": self.plant, "plant_kwargs": dict(self.plant_kwargs), "window": self.window,
            "sensor_positions": self.sensor_positions, "reward": self.reward,
            "observation_extras": list(self.observation_extras),
        }

    def make(self) -> GustLiftEnv:
        return GustLiftEnv(**self.env_kwargs())


@dataclass(frozen=True)
class NetworkConfig:
    """Actor-critic architecture (defaults: the paper's transformer).

    ``encoder`` is ``"transformer"`` (linear embedding to ``d_model``, positional encoding,
    ``n_layers`` post-norm encoder layers with ``n_heads`` heads; the last token is the
    belief), ``"lstm"`` (``lstm_layers`` of ``lstm_hidden`` units; the last output) or
    ``"mlp"`` (the flattened window through ``mlp_hidden``). Policy and value heads have
    ``head_hidden`` ReLU layers; the policy is Gaussian with a state-independent log-std
    whose initial standard deviation is ``init_action_std`` in physical units of
    alpha_ddot (the paper's 1, i.e. 0.1 of the half-range [-10, 10] in the normalised
    action space the policy acts in).

    The research options beyond the paper that change the network (a residual base
    law, a privileged critic, correlated exploration) are variants
    (`gustctrl.rl.variants`, the configuration's ``variants`` table).
    """

    encoder: str = "transformer"
    d_model: int = 32
    n_layers: int = 2
    n_heads: int = 2
    dim_feedforward: int = 64
    positional: str = "sinusoidal"
    lstm_hidden: int = 32
    lstm_layers: int = 1
    mlp_hidden: tuple[int, ...] = (64, 32)
    head_hidden: tuple[int, ...] = (32, 32)
    shared_encoder: bool = True
    init_action_std: float = 1.0
    normalize_obs: bool = True
    obs_clip: float = 10.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "mlp_hidden", tuple(self.mlp_hidden))
        object.__setattr__(self, "head_hidden", tuple(self.head_hidden))

    def validate(self) -> None:
        encoders = ("transformer", "lstm", "mlp")
        _require(self.encoder in encoders,
                 f"network.encoder must be one of {list(encoders)}, got {self.encoder!r}")
        for name in ("d_model", "n_layers", "n_heads", "dim_feedforward", "lstm_hidden",
                     "lstm_layers"):
            _positive_int("network", name, getattr(self, name))
        _require(self.d_model % self.n_heads == 0,
                 f"network.d_model ({self.d_model}) must be divisible by n_heads ({self.n_heads})")
        _require(self.positional in ("sinusoidal", "learned"),
                 f"network.positional must be 'sinusoidal' or 'learned', got {self.positional!r}")
        for name in ("mlp_hidden", "head_hidden"):
            sizes = getattr(self, name)
            _require(len(sizes) >= 1 and all(isinstance(s, int) and s >= 1 for s in sizes),
                     f"network.{name} must be a non-empty list of integers >= 1, got {sizes!r}")
        _in_range("network", "init_action_std", self.init_action_std, 0.0, 1e3, lo_open=True)
        _in_range("network", "obs_clip", self.obs_clip, 0.0, 1e6, lo_open=True)


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters (defaults: Table II, pretrained single gust).

    One iteration runs every one of ``num_envs`` environments for ``num_steps`` control
    steps (default: one episode) from a fresh reset, then makes ``update_epochs`` passes
    over the batch in ``num_minibatches`` minibatches (the paper does not state the
    minibatch size). ``vector`` is where the environments run: ``"batched"`` (one batched
    plant in this process), ``"sync"`` (one after another in this process), ``"async"``
    (one spawned process each) or ``"ray"`` (Ray actors, see `RayConfig`); absent (None):
    ``"batched"`` on the IBPM plant, ``"sync"`` otherwise.

    ``clip_vloss`` (default on, as in CleanRL) clips each value prediction's change to
    ``clip_coef`` per iteration. CleanRL scales its rewards to returns of O(1); this
    task's returns are O(10-100), so a clip of 0.1 lets the value move by only 0.1 an
    iteration and the critic never catches up: turn it off for a run from a pretrained
    policy (docs/training.md, "The value clip"). From scratch, where the first returns are
    O(-1000), the unclipped value loss dominates the clipped gradient norm of a shared
    encoder and the policy stops learning, so the clip stays the default.
    The research options beyond the paper that change what an update does (critic
    warm-up, frozen observation statistics, reward scaling, the advantages' own lambda,
    exogenous exploration) are variants (`gustctrl.rl.variants`, the configuration's
    ``variants`` table).
    """

    iterations: int = 200
    num_envs: int = 24
    num_steps: int | None = None
    learning_rate: float = 1e-4
    anneal_lr: bool = False
    update_epochs: int = 8
    num_minibatches: int = 8
    clip_coef: float = 0.1
    clip_vloss: bool = True
    vf_coef: float = 0.5
    ent_coef: float = 0.005
    max_grad_norm: float = 0.5
    gamma: float = 0.99
    gae_lambda: float = 0.95
    norm_adv: bool = True
    target_kl: float | None = None
    vector: str | None = None

    def validate(self) -> None:
        for name in ("iterations", "num_envs", "update_epochs", "num_minibatches"):
            _positive_int("ppo", name, getattr(self, name))
        if self.num_steps is not None:
            _positive_int("ppo", "num_steps", self.num_steps)
            _limited("ppo", "num_steps", self.num_steps, "episode_steps")
        for name, kind in (("iterations", "iterations"), ("num_envs", "num_envs"),
                           ("update_epochs", "epochs"), ("num_minibatches", "rollout_samples")):
            _limited("ppo", name, getattr(self, name), kind)
        _in_range("ppo", "learning_rate", self.learning_rate, 0.0, 1.0, lo_open=True)
        _in_range("ppo", "clip_coef", self.clip_coef, 0.0, 1.0, lo_open=True)
        for name in ("vf_coef", "ent_coef"):
            _in_range("ppo", name, getattr(self, name), 0.0, 1e3)
        _in_range("ppo", "max_grad_norm", self.max_grad_norm, 0.0, 1e6, lo_open=True)
        for name in ("gamma", "gae_lambda"):
            _in_range("ppo", name, getattr(self, name), 0.0, 1.0)
        if self.target_kl is not None:
            _in_range("ppo", "target_kl", self.target_kl, 0.0, 1e3, lo_open=True)
        _require(self.vector is None or self.vector in VECTOR_MODES,
                 f"ppo.vector must be one of {list(VECTOR_MODES)} (or absent: batched on "
                 f"the IBPM plant, sync otherwise), got {self.vector!r}")


#: Imitation losses of `PretrainConfig.loss`.
PRETRAIN_LOSSES = ("mse", "saturation")


@dataclass(frozen=True)
class PretrainConfig:
    """Expert pretraining: regress the policy mean onto an expert's actions (MSE).

    ``expert`` is a controller spec (``"p:kp=80"``); ``episodes`` expert episodes are
    collected on the training environment, then ``epochs`` passes of Adam minimise the MSE
    between the policy mean and the expert's (normalised, saturated) action, and, when
    ``fit_value`` is set, the MSE between the value head and the expert's discounted
    returns. ``dagger_rounds`` (default 0) then repeats, each time: ``episodes`` more
    episodes driven by the fitted policy and labelled by the expert
    (`gustctrl.rl.pretrain.collect_dagger_data`), added to the data, and ``epochs`` more
    passes of the fit from the current weights.

    ``loss`` is ``"mse"`` (the paper's squared error) or ``"saturation"``: the squared
    error of the *saturated* action where the expert's action is at a limit (so a mean
    beyond the limit costs nothing there, as the plant clips it) and the plain squared
    error elsewhere. With ``"mse"`` a policy fitted to an expert that holds a limit
    hovers around it, half the time just inside, and lets go early.
    """

    expert: str = "p:kp=80"
    episodes: int = 48
    epochs: int = 100
    batch_size: int = 256
    learning_rate: float = 1e-3
    fit_value: bool = True
    gamma: float = 0.99
    dagger_rounds: int = 0
    loss: str = "mse"

    def validate(self) -> None:
        _require(isinstance(self.expert, str) and self.expert != "",
                 f"pretrain.expert must be a controller spec string, got {self.expert!r}")
        for name in ("episodes", "epochs", "batch_size"):
            _positive_int("pretrain", name, getattr(self, name))
        for name, kind in (("episodes", "episodes"), ("epochs", "epochs"),
                           ("batch_size", "rollout_samples"), ("dagger_rounds", "epochs")):
            _limited("pretrain", name, getattr(self, name), kind)
        _require(self.loss in PRETRAIN_LOSSES, f"pretrain.loss must be one of "
                 f"{list(PRETRAIN_LOSSES)}, got {self.loss!r}")
        _require(isinstance(self.dagger_rounds, int) and not isinstance(self.dagger_rounds, bool)
                 and self.dagger_rounds >= 0,
                 f"pretrain.dagger_rounds must be an integer >= 0, got {self.dagger_rounds!r}")
        _in_range("pretrain", "learning_rate", self.learning_rate, 0.0, 1.0, lo_open=True)
        _in_range("pretrain", "gamma", self.gamma, 0.0, 1.0)


@dataclass(frozen=True)
class InitConfig:
    """Where a run's policy starts (transfer learning): a checkpoint, and what to keep of it."""

    checkpoint: str | None = None
    keep_value_head: bool = True
    keep_optimizer: bool = False
    keep_obs_norm: bool = True
    keep_log_std: bool = True

    def validate(self) -> None:
        if self.checkpoint is not None:
            _require(isinstance(self.checkpoint, str) and self.checkpoint != "",
                     f"init.checkpoint must be a path string, got {self.checkpoint!r}")


#: The sections a warm start may change: where the samples come from and how they are
#: used, never the network (the policy is handed over weight for weight).
WARM_START_SECTIONS = ("env", "ppo")


@dataclass(frozen=True)
class WarmStartConfig:
    """A cheaper first stage (multi-fidelity): ``iterations`` PPO iterations of this same
    run with ``overrides`` applied (dotted keys in the ``env`` and ``ppo`` sections, e.g.
    ``{"env.plant": "linear", "env.plant_kwargs": {"model": "fitted"}}``), whose policy
    then starts the run proper as a transfer does (``init`` says what is kept).

    `gustctrl.rl.training.train` runs it in ``OUT/warm_start`` (resumable like any run)
    before the run proper; `warm_start_stage` builds its configuration.
    """

    iterations: int = 20
    overrides: dict[str, Any] = field(default_factory=dict)

    def validate(self) -> None:
        _positive_int("warm_start", "iterations", self.iterations)
        _limited("warm_start", "iterations", self.iterations, "iterations")
        _require(isinstance(self.overrides, dict) and self.overrides != {},
                 "warm_start.overrides must be a non-empty table of dotted keys, e.g. "
                 "{\"env.plant\": \"linear\"}")
        for key in self.overrides:
            _require(isinstance(key, str) and key.split(".")[0] in WARM_START_SECTIONS
                     and "." in key,
                     f"warm_start.overrides: {key!r} is not a dotted key of the "
                     f"{' or '.join(WARM_START_SECTIONS)} section")


@dataclass(frozen=True)
class RayConfig:
    """Where and how the rollouts of a ``ppo.vector = "ray"`` run are collected.

    The ``num_envs`` environments are split into ``actors`` contiguous blocks of env
    indices (the first ``num_envs % actors`` blocks one larger, or exactly
    ``envs_per_actor`` each when that is given). Each block lives in one Ray actor, which
    builds its environments with ``make_vector_env(env, n, vector)`` (``vector`` absent:
    the batched plant on IBPM, sync otherwise) and reserves
    ``num_cpus`` CPUs and ``num_gpus`` GPUs of the cluster. The learner (PPO update,
    observation statistics, checkpoints) stays in the process that runs ``gustctrl train``.

    ``address`` is ``"local"`` (start a Ray instance on this machine), ``"auto"`` (join the
    cluster this machine belongs to, or the one ``RAY_ADDRESS`` names) or a cluster address
    (``"host:6379"``, ``"ray://host:10001"``); it is used only when Ray is not already
    initialised in this process. A segment whose actor dies is collected again by a new
    actor, at most ``max_retries`` times per segment and iteration; ``timeout_s`` (if set)
    is how long a segment may take before its actor counts as dead. Actors wait for free
    resources on the cluster (``num_cpus``, ``num_gpus`` each); if they cannot all be
    started within ``start_timeout_s`` the run stops with an error instead of waiting.

    How a run is executed does not change what it computes, so these settings (like
    ``ppo.vector``) may differ between a run and its resumption.
    """

    address: str = "local"
    actors: int = 2
    envs_per_actor: int | None = None
    num_cpus: float = 1.0
    num_gpus: float = 0.0
    vector: str | None = None
    max_retries: int = 3
    timeout_s: float | None = None
    start_timeout_s: float = 300.0

    def validate(self) -> None:
        _require(isinstance(self.address, str) and self.address != "",
                 f"ray.address must be 'local', 'auto' or a cluster address, got "
                 f"{self.address!r}")
        _positive_int("ray", "actors", self.actors)
        _limited("ray", "actors", self.actors, "num_envs")
        if self.envs_per_actor is not None:
            _positive_int("ray", "envs_per_actor", self.envs_per_actor)
        _in_range("ray", "num_cpus", self.num_cpus, 0.0, 1e4)
        _in_range("ray", "num_gpus", self.num_gpus, 0.0, 1e3)
        _require(self.vector is None or self.vector in LOCAL_VECTOR_MODES,
                 f"ray.vector must be one of {list(LOCAL_VECTOR_MODES)} (or absent: batched "
                 f"on the IBPM plant, sync otherwise), got {self.vector!r}")
        _require(isinstance(self.max_retries, int) and not isinstance(self.max_retries, bool)
                 and self.max_retries >= 0,
                 f"ray.max_retries must be an integer >= 0, got {self.max_retries!r}")
        if self.timeout_s is not None:
            _in_range("ray", "timeout_s", self.timeout_s, 0.0, 1e7, lo_open=True)
        _in_range("ray", "start_timeout_s", self.start_timeout_s, 0.0, 1e7, lo_open=True)

    def blocks(self, num_envs: int) -> list[range]:
        """The env indices of each actor, in env order."""
        if self.envs_per_actor is not None:
            _require(self.actors * self.envs_per_actor == num_envs,
                     f"ray.actors x ray.envs_per_actor ({self.actors} x "
                     f"{self.envs_per_actor}) must equal ppo.num_envs ({num_envs})")
        _require(self.actors <= num_envs,
                 f"ray.actors ({self.actors}) must not exceed ppo.num_envs ({num_envs})")
        size, extra = divmod(num_envs, self.actors)
        out, start = [], 0
        for i in range(self.actors):
            stop = start + size + (i < extra)
            out.append(range(start, stop))
            start = stop
        return out


@dataclass(frozen=True)
class RefineConfig:
    """Model-based refinement after the PPO iterations (`gustctrl.rl.refine`): ``rounds``
    rounds, each running the policy and its base law on ``cases_per_round`` fresh
    training-split cases (seeded ``case_seed + round``), then ``steps_per_round`` Adam
    steps (``learning_rate``, gradient norm clipped to ``max_grad_norm``) on the
    surrogate's reward. ``zero_correction`` starts from the residual's base law exactly
    (the PPO iterations then only supply the features and the observation statistics).
    Every ``save_every``-th round's policy is kept under ``OUT/refine/policies``.
    ``replay_rounds`` > 1 adds the episodes of the previous rounds (up to that many rounds
    in all) to each round's surrogate: more cases per gradient, no more plant episodes.
    ``horizon`` restarts the surrogate from the data every that many steps
    (`gustctrl.rl.refine.surrogate_return`); ``None``: one surrogate per episode.
    ``sensitivity_scales`` averages the surrogate over copies of the model's sensitivity
    with its pressure and lift entries scaled by each factor (``(1.0,)``: the model's).
    Needs the ``residual`` variant.
    """

    rounds: int = 60
    cases_per_round: int = 24
    steps_per_round: int = 30
    learning_rate: float = 5e-5
    max_grad_norm: float = 1.0
    case_seed: int = 2000
    zero_correction: bool = True
    save_every: int = 5
    replay_rounds: int = 1
    horizon: int | None = None
    sensitivity_scales: tuple[float, ...] = (1.0,)

    def __post_init__(self) -> None:
        if isinstance(self.sensitivity_scales, list):  # from JSON
            object.__setattr__(self, "sensitivity_scales", tuple(self.sensitivity_scales))

    def validate(self) -> None:
        for name in ("rounds", "cases_per_round", "steps_per_round", "save_every",
                     "replay_rounds"):
            _positive_int("refine", name, getattr(self, name))
        _limited("refine", "rounds", self.rounds, "iterations")
        _limited("refine", "cases_per_round", self.cases_per_round, "num_envs")
        _limited("refine", "replay_rounds", self.replay_rounds, "num_envs")
        scales = self.sensitivity_scales
        _require(isinstance(scales, (tuple, list)) and 0 < len(scales) <= 16
                 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                         and 0.0 < x < 10.0 for x in scales),
                 "refine.sensitivity_scales must be 1 to 16 numbers in (0, 10), "
                 f"got {scales!r}")
        if self.horizon is not None:
            _positive_int("refine", "horizon", self.horizon)
            _limited("refine", "horizon", self.horizon, "episode_steps")
        _in_range("refine", "learning_rate", self.learning_rate, 0.0, 1.0, lo_open=True)
        _in_range("refine", "max_grad_norm", self.max_grad_norm, 0.0, 1e6, lo_open=True)
        _require(isinstance(self.case_seed, int) and not isinstance(self.case_seed, bool)
                 and 0 <= self.case_seed < 2**31,
                 f"refine.case_seed must be an integer in [0, 2**31), got {self.case_seed!r}")


@dataclass(frozen=True)
class TrainConfig:
    """A complete training run.

    ``variants`` names the research options beyond the paper that the run uses, with
    their parameters (`gustctrl.rl.variants`), e.g. ``{"residual": {"kp": 50}}``; the flat
    keys they had in the network and ppo sections of older files are translated on load.
    """

    name: str = "run"
    seed: int = 1
    env: EnvConfig = field(default_factory=EnvConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    pretrain: PretrainConfig | None = None
    init: InitConfig = field(default_factory=InitConfig)
    warm_start: WarmStartConfig | None = None
    refine: RefineConfig | None = None
    ray: RayConfig = field(default_factory=RayConfig)
    variants: dict[str, dict[str, Any]] = field(default_factory=dict)
    torch_threads: int = 1
    tensorboard: bool = False

    def validate(self) -> TrainConfig:
        _require(isinstance(self.seed, int) and 0 <= self.seed < 2**32,
                 f"seed must be an integer in [0, 2**32), got {self.seed!r}")
        _positive_int("config", "torch_threads", self.torch_threads)
        _limited("config", "torch_threads", self.torch_threads, "threads")
        _check_flags("config", self)
        for section in ("env", "network", "ppo", "pretrain", "init", "warm_start", "refine",
                        "ray"):
            part = getattr(self, section)
            if part is not None:
                _check_flags(section, part)
                part.validate()
        # A rollout keeps a window per sample: bound the samples of one iteration.
        steps = self.ppo.num_steps or self.env.episode_steps or round(
            episode_duration(self.env.n_gusts) / _PAPER_DT)
        check_limit("rollout_samples", self.ppo.num_envs * steps,
                    "ppo.num_envs x the steps per environment",
                    detail=f"{self.ppo.num_envs} x {steps}")
        if self.ppo.vector == "ray":
            self.ray.blocks(self.ppo.num_envs)
        Variants(self.variants).check(self)
        if self.refine is not None:
            _require("residual" in self.variants, "refine needs the residual variant "
                     "(variants.residual): its base law is what the refinement starts from "
                     "and is measured against")
        if self.warm_start is not None:
            _require(self.pretrain is None, "give either a warm_start or a pretrain "
                     "section: both would set the run's first policy")
            try:
                warm_start_stage(self)
            except ValueError as exc:
                raise ValueError(f"warm_start.overrides: {exc}") from None
        return self

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=False)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        return _build(cls, data, "config").validate()

    def override(self, **changes: Any) -> TrainConfig:
        """A copy with top-level or dotted fields changed.

        Example: ``cfg.override(**{"ppo.iterations": 3, "env.n_gusts": 3})``.
        """
        data = self.to_dict()
        for key, value in changes.items():
            section, _, name = key.rpartition(".")
            target = data
            for part in filter(None, section.split(".")):
                if target.get(part) is None:
                    target[part] = {}
                target = target[part]
            target[name] = value
        return TrainConfig.from_dict(data)


_SECTIONS = {
    "env": EnvConfig, "network": NetworkConfig, "ppo": PPOConfig,
    "pretrain": PretrainConfig, "init": InitConfig, "warm_start": WarmStartConfig,
    "refine": RefineConfig, "ray": RayConfig,
}


def warm_start_stage(config: TrainConfig) -> TrainConfig:
    """The configuration of ``config``'s warm-start stage: the run with
    ``warm_start.overrides`` applied, ``warm_start.iterations`` iterations, the same seed,
    and no warm start of its own."""
    warm = config.warm_start
    if warm is None:
        raise ValueError(f"config {config.name!r} has no warm_start section")
    return config.override(**{**warm.overrides, "ppo.iterations": warm.iterations,
                              "name": f"{config.name}-warm_start", "warm_start": None})


def _build(cls: type, data: Any, where: str) -> Any:
    if is_dataclass(data):
        return data
    if not isinstance(data, dict):
        raise ValueError(f"{where} must be a table/object, got {type(data).__name__}")
    names = {f.name for f in fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {sorted(unknown)}; valid keys: {sorted(names)}")
    kwargs = dict(data)
    if cls is TrainConfig:
        # Research switches of older configurations and checkpoints (flat keys of the
        # network and ppo sections) are variants now; the table is kept canonical.
        for key in ("network", "ppo"):
            if isinstance(kwargs.get(key), dict):
                kwargs[key] = dict(kwargs[key])
        variants = translate_legacy(kwargs, kwargs.get("variants"))
        kwargs["variants"] = Variants(variants).spec()
        for key, sub in _SECTIONS.items():
            if key in kwargs and kwargs[key] is not None:
                kwargs[key] = _build(sub, kwargs[key], key)
    if cls is EnvConfig and "reward" in kwargs:
        kwargs["reward"] = _build(RewardConfig, kwargs["reward"], "env.reward")
    return cls(**kwargs)


def recipe_dirs() -> list[Path]:
    """Where named recipes live: the copy a wheel installs (``gustctrl/_shipped/configs``),
    then the repository's ``configs/`` (an editable install or a source checkout)."""
    package = Path(__file__).resolve().parents[1]
    return [package / "_shipped" / "configs", package.parent / "configs"]


def resolve_config(name: str | Path) -> Path:
    """``name`` itself when it is a file or looks like a path (a suffix or a folder),
    else the recipe of that name (``quarter_single_fast`` -> ``configs/quarter_single_fast.json``
    or ``.toml``, `recipe_dirs`); a name with no recipe is returned unchanged."""
    path = Path(name)
    if path.is_file() or path.suffix or len(path.parts) != 1:
        return path
    for folder in recipe_dirs():
        for suffix in (".json", ".toml"):
            if (folder / f"{path.name}{suffix}").is_file():
                return folder / f"{path.name}{suffix}"
    return path


def load_config(path: str | Path, **overrides: Any) -> TrainConfig:
    """Read a `TrainConfig` from a ``.json`` or ``.toml`` file, or the recipe of that name
    (`resolve_config`), with dotted ``overrides`` applied."""
    path = resolve_config(path)
    problem = file_problem(path)
    if problem:
        recipe = "" if path.suffix or len(path.parts) != 1 else \
            " and there is no recipe of that name in configs/"
        raise (FileNotFoundError if "exist" in problem else ValueError)(
            f"config file {path} {problem}{recipe}")
    text = path.read_text()
    try:
        if path.suffix == ".toml":
            data = tomllib.loads(text)
        elif path.suffix == ".json":
            data = json.loads(text)
        else:
            raise ValueError(f"config file must end in .json or .toml, got {path.name}")
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        kind = path.suffix[1:].upper()
        raise ValueError(f"config file {path} is not valid {kind}: {exc}") from exc
    cfg = TrainConfig.from_dict(data)
    return cfg.override(**overrides) if overrides else cfg

