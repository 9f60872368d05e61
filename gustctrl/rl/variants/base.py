"""The plug-in interface of training variants: `Variant` (one research option, its
parameters and the hooks PPO calls), the registry of variants by name, `Variants` (the set
a run or a policy uses, which calls every member's hook at each fixed point), and the
translation of the flat keys of older configurations and checkpoints.

The PPO loop (`gustctrl.rl.ppo`), the rollout (`gustctrl.rl.rollout`) and the network
(`gustctrl.rl.networks`) call a `Variants` at fixed points and never ask which variants it
holds; a variant overrides only the hooks it needs, the others do nothing. Hooks take the
objects they act on (the policy, the trainer, the rollout) as arguments, so this package
imports none of those modules.
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any, ClassVar

import torch

__all__ = ["LEGACY_KEYS", "REGISTRY", "Variant", "Variants", "in_range", "register",
           "require", "translate_legacy"]


def require(ok: bool, message: str) -> None:
    """ValueError(``message``) unless ``ok``."""
    if not ok:
        raise ValueError(message)


def in_range(section: str, name: str, value: Any, lo: float, hi: float,
             lo_open: bool = False, hi_open: bool = False) -> None:
    """``section.name`` is a finite number in [lo, hi] (ends open as asked); ValueError
    naming it and the range if not."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (lo < value if lo_open else lo <= value)
    ok = ok and (value < hi if hi_open else value <= hi)
    left, right = "(" if lo_open else "[", ")" if hi_open else "]"
    require(ok, f"{section}.{name} must lie in {left}{lo}, {hi}{right}, got {value!r}")


class Variant:
    """One training variant: a dataclass of its parameters plus the hooks it overrides.

    ``name`` is its key in a configuration's ``variants`` table. A variant whose
    ``on_policy`` is set changes the policy itself (its network, its sampling) and travels
    with it: in its spec, to Ray actors, into checkpoints. The hooks' defaults do nothing.
    """

    name: ClassVar[str] = ""
    on_policy: ClassVar[bool] = False

    @property
    def where(self) -> str:
        """How messages name this variant: ``variants.<name>``."""
        return f"variants.{self.name}"

    def params(self) -> dict[str, Any]:
        """The parameters, as a configuration's ``variants`` table holds them."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.init}

    def validate(self) -> None:
        """Refuse out-of-range parameters (ValueError naming ``variants.<name>.<key>``)."""

    def is_noop(self) -> bool:
        """True when these parameters change nothing (translated flat keys at their old
        defaults); such a variant is dropped rather than kept."""
        return False

    def check(self, variants: Variants, config: Any) -> None:
        """Refuse a combination with the other ``variants`` or the `TrainConfig` ``config``."""

    # -- the policy (gustctrl.rl.networks.ActorCritic) ---------------------------------
    def check_plant(self, plant_meta: dict[str, Any]) -> None:
        """Refuse a plant the policy cannot run on (before it is built for it)."""

    def setup_policy(self, policy: Any) -> None:
        """Adjust a policy being built, after its actor head and before its value head."""

    def check_fits(self, policy: Any, plant_meta: dict[str, Any]) -> None:
        """Refuse an environment (``plant_meta``) whose observations the policy misreads."""

    def base_law(self, policy: Any, obs: torch.Tensor) -> torch.Tensor | None:
        """A fixed law under the policy mean (normalised action, ``(batch, 1)``), or None."""
        return None

    def correction(self, policy: Any, obs: torch.Tensor, mean: torch.Tensor) -> torch.Tensor:
        """The network's output ``mean`` for the windows ``obs`` as the policy uses it
        (``(batch, 1)``; unchanged unless a variant filters it)."""
        return mean

    def critic_size(self, policy: Any) -> int:
        """How many numbers this variant adds to what the value head reads."""
        return 0

    def critic_parts(self, policy: Any, env_state: torch.Tensor,
                     noise_offset: torch.Tensor | None) -> list[torch.Tensor]:
        """What it adds to the value head's input, ``(batch, critic_size)`` tensors."""
        return []

    @classmethod
    def on_transfer(cls, old: Variant | None, new: Variant | None, checkpoint: str,
                    keep_value_head: bool) -> bool:
        """A policy trained with ``old`` (None: without this variant) starts a run with
        ``new``: raise if it cannot; True if its value head must be new."""
        return False

    # -- the rollout (gustctrl.rl.rollout) ---------------------------------------------
    def noise_conditional(self, previous: torch.Tensor, fresh: torch.Tensor
                          ) -> tuple[torch.Tensor, torch.Tensor] | None:
        """Offset and scale of this step's exploration given the last step's noise
        ``previous`` (``fresh``: none, an episode starts), or None: white noise."""
        return None

    def score_offsets(self, policy: Any, samples: dict[str, torch.Tensor],
                      idx: torch.Tensor) -> torch.Tensor | None:
        """The exploration offsets PPO scores the samples ``idx`` with (None: the
        rollout's)."""
        return None

    # -- the PPO iteration (gustctrl.rl.ppo.Trainer) -----------------------------------
    def start(self, config: Any) -> None:
        """Set up for the run of the `TrainConfig` ``config`` (the Trainer's start)."""

    def learning_rollout(self, trainer: Any, rollout: Any) -> Any:
        """The rollout PPO learns from (the curve keeps the task's own)."""
        return rollout

    def critic_only(self, iteration: int) -> bool:
        """True if the update of ``iteration`` (0-based) moves only the critic."""
        return False

    def before_advantages(self, trainer: Any, rollout: Any) -> None:
        """Act on the learning rollout and the policy before the advantages are computed."""

    def advantages(self, trainer: Any, rollout: Any, advantages: torch.Tensor) -> torch.Tensor:
        """The policy's advantages (the value targets are computed before, unchanged)."""
        return advantages

    def update_stats(self) -> dict[str, float]:
        """Columns this variant adds to the learning curve's row."""
        return {}

    def freezes_obs_norm(self, iteration: int) -> bool:
        """True if the observation statistics stay as they are after ``iteration``."""
        return False

    def state_dict(self) -> dict[str, Any]:
        """What a checkpoint keeps of this variant's state, by checkpoint key."""
        return {}

    def load_state_dict(self, state: dict[str, Any], where: str) -> None:
        """Restore `state_dict` from the checkpoint ``state`` (``where``: its run)."""


#: Every variant by name, in the order a `Variants` calls them (registration order).
REGISTRY: dict[str, type[Variant]] = {}


def register(cls: type[Variant]) -> type[Variant]:
    """Class decorator: make ``cls`` available under ``cls.name``."""
    require(cls.name not in REGISTRY, f"a variant named {cls.name!r} is registered twice")
    REGISTRY[cls.name] = cls
    return cls


def build(name: str, params: Any) -> Variant:
    """The registered variant ``name`` with ``params``; ValueError naming an unknown key."""
    cls = REGISTRY[name]
    require(isinstance(params, dict), f"variants.{name} must be a table of parameters, got "
            f"{type(params).__name__}")
    names = [f.name for f in fields(cls) if f.init]
    unknown = set(params) - set(names)
    require(not unknown, f"variants.{name}: unknown key(s) {sorted(unknown)}; valid keys: "
            f"{names}")
    variant = cls(**params)
    variant.validate()
    return variant


class Variants:
    """The variants of a run or a policy, each hook called on every member in
    `REGISTRY` order.

    Build one from a configuration's table, ``Variants({"critic": {"state": True}})``;
    `spec` gives the table back with every parameter (the canonical form).
    """

    def __init__(self, spec: dict[str, Any] | Variants | None = None) -> None:
        if isinstance(spec, Variants):
            spec = spec.spec()
        spec = dict(spec or {})
        require(all(isinstance(k, str) for k in spec), "variants: names must be strings")
        for name in spec:
            require(name in REGISTRY,
                    f"variants: unknown variant {name!r}; known: {sorted(REGISTRY)}")
        self.members = [build(name, spec[name]) for name in REGISTRY if name in spec]

    def spec(self) -> dict[str, dict[str, Any]]:
        return {v.name: v.params() for v in self.members}

    def policy_part(self) -> Variants:
        """The variants that travel with the policy (``on_policy``), new instances."""
        return Variants({v.name: v.params() for v in self.members if v.on_policy})

    def get(self, name: str) -> Variant | None:
        return next((v for v in self.members if v.name == name), None)

    def __contains__(self, name: str) -> bool:
        return self.get(name) is not None

    def __repr__(self) -> str:
        return f"Variants({self.spec()!r})"

    def check(self, config: Any) -> None:
        for v in self.members:
            v.check(self, config)

    # -- the policy ---------------------------------------------------------------------
    def check_plant(self, plant_meta: dict[str, Any]) -> None:
        for v in self.members:
            v.check_plant(plant_meta)

    def setup_policy(self, policy: Any) -> None:
        for v in self.members:
            v.setup_policy(policy)

    def check_fits(self, policy: Any, plant_meta: dict[str, Any]) -> None:
        for v in self.members:
            v.check_fits(policy, plant_meta)

    def base_law(self, policy: Any, obs: torch.Tensor) -> torch.Tensor | None:
        laws = [law for v in self.members if (law := v.base_law(policy, obs)) is not None]
        require(len(laws) <= 1, "variants: more than one base law under the policy")
        return laws[0] if laws else None

    def correction(self, policy: Any, obs: torch.Tensor, mean: torch.Tensor) -> torch.Tensor:
        for v in self.members:
            mean = v.correction(policy, obs, mean)
        return mean

    def critic_size(self, policy: Any) -> int:
        return sum(v.critic_size(policy) for v in self.members)

    def critic_parts(self, policy: Any, env_state: torch.Tensor,
                     noise_offset: torch.Tensor | None) -> list[torch.Tensor]:
        return [p for v in self.members for p in v.critic_parts(policy, env_state, noise_offset)]

    def transfer_to(self, new: Variants, checkpoint: str, keep_value_head: bool) -> bool:
        """Whether a policy with these variants may start a run with ``new`` (raises if
        not); True if its value head must be new."""
        fresh = False
        for name, cls in REGISTRY.items():
            if cls.on_policy:
                fresh |= cls.on_transfer(self.get(name), new.get(name), checkpoint,
                                         keep_value_head)
        return fresh

    # -- the rollout --------------------------------------------------------------------
    def noise_conditional(self, previous: torch.Tensor, fresh: torch.Tensor
                          ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        for v in self.members:
            got = v.noise_conditional(previous, fresh)
            if got is not None:
                return got
        return None, None

    def score_offsets(self, policy: Any, samples: dict[str, torch.Tensor],
                      idx: torch.Tensor) -> torch.Tensor:
        for v in self.members:
            got = v.score_offsets(policy, samples, idx)
            if got is not None:
                return got
        return samples["offsets"][idx]

    # -- the PPO iteration --------------------------------------------------------------
    def start(self, config: Any) -> None:
        for v in self.members:
            v.start(config)

    def learning_rollout(self, trainer: Any, rollout: Any) -> Any:
        for v in self.members:
            rollout = v.learning_rollout(trainer, rollout)
        return rollout

    def critic_only(self, iteration: int) -> bool:
        return any(v.critic_only(iteration) for v in self.members)

    def before_advantages(self, trainer: Any, rollout: Any) -> None:
        for v in self.members:
            v.before_advantages(trainer, rollout)

    def advantages(self, trainer: Any, rollout: Any, advantages: torch.Tensor) -> torch.Tensor:
        for v in self.members:
            advantages = v.advantages(trainer, rollout, advantages)
        return advantages

    def update_stats(self) -> dict[str, float]:
        return {k: x for v in self.members for k, x in v.update_stats().items()}

    def freezes_obs_norm(self, iteration: int) -> bool:
        return any(v.freezes_obs_norm(iteration) for v in self.members)

    def state_dict(self) -> dict[str, Any]:
        return {k: x for v in self.members for k, x in v.state_dict().items()}

    def load_state_dict(self, state: dict[str, Any], where: str) -> None:
        for v in self.members:
            v.load_state_dict(state, where)


#: The flat keys the research options had before they were variants:
#: (section, key) -> (variant, parameter). A parameter of None is a switch that is on when
#: the flat key is false (``ppo.update_obs_norm``).
LEGACY_KEYS: dict[tuple[str, str], tuple[str, str | None]] = {
    ("network", "residual_kp"): ("residual", "kp"),
    ("network", "residual_pid"): ("residual", "pid"),
    ("network", "noise_correlation"): ("exploration", "correlation"),
    ("ppo", "exogenous_noise"): ("exploration", "exogenous"),
    ("network", "critic_state"): ("critic", "state"),
    ("network", "critic_noise"): ("critic", "noise"),
    ("ppo", "critic_warmup_iterations"): ("critic_warmup", "iterations"),
    ("ppo", "update_obs_norm"): ("frozen_obs_norm", None),
    ("ppo", "scale_rewards"): ("reward_scaling", None),
    ("ppo", "advantage_lambda"): ("advantage_lambda", "gae_lambda"),
}


def translate_legacy(sections: dict[str, dict[str, Any] | None],
                     variants: dict[str, Any] | None) -> dict[str, Any]:
    """Move the flat keys of `LEGACY_KEYS` out of ``sections`` (``{"network": {...},
    "ppo": {...}}``, changed in place) into a copy of the ``variants`` table.

    A flat key sets its parameter, over what ``variants`` says; a variant the flat keys
    leave doing nothing (`Variant.is_noop`: the keys' old defaults) is dropped, so an old
    configuration that names every key at its default has no variants. The switches of
    `LEGACY_KEYS` with parameter None: ``update_obs_norm`` false is ``frozen_obs_norm``,
    ``scale_rewards`` true is ``reward_scaling``.
    """
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in (variants or {}).items()}
    touched: set[str] = set()
    for (section, key), (name, param) in LEGACY_KEYS.items():
        part = sections.get(section)
        if not isinstance(part, dict) or key not in part:
            continue
        value = part.pop(key)
        touched.add(name)
        if param is None:
            require(isinstance(value, bool), f"{section}.{key} must be true or false, got "
                    f"{value!r}")
            on = value if key == "scale_rewards" else not value
            if on:
                out.setdefault(name, {})
            else:
                out.pop(name, None)
        elif value is None:
            out.get(name, {}).pop(param, None)
        else:
            out.setdefault(name, {})[param] = value
    for name in touched & set(out):
        if isinstance(out[name], dict) and build_noop(name, out[name]):
            del out[name]
    return out


def build_noop(name: str, params: dict[str, Any]) -> bool:
    """True if the variant ``name`` with ``params`` changes nothing (see
    `Variant.is_noop`); parameters it refuses are left for validation to name."""
    cls = REGISTRY[name]
    try:
        return cls(**params).is_noop()
    except (TypeError, ValueError):
        return False
