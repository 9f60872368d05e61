"""Training variants: the research options of this project beyond the paper's PPO, each a
plug-in chosen by name in a configuration's ``variants`` table.

======================  =========================================================  ============
name                    what it changes                                            module
======================  =========================================================  ============
``residual``            a fixed P (``kp``) or PID (``pid``) law under the policy   `residual`
``exploration``         AR(1) exploration noise (``correlation``, ``exogenous``)   `exploration`
``critic``              the value head also reads ``state`` / ``noise``            `critic`
``critic_warmup``       the first ``iterations`` updates move only the critic      `warmup`
``frozen_obs_norm``     the observation statistics are never updated               `warmup`
``reward_scaling``      PPO learns from rewards / std of the return                `returns`
``advantage_lambda``    the policy's advantages with their own ``gae_lambda``      `returns`
======================  =========================================================  ============

Example: ``"variants": {"residual": {"kp": 50}, "exploration": {"correlation": 0.9}}``.
The interface and the registry are in `gustctrl.rl.variants.base`; the flat keys of older
configurations and checkpoints (``network.residual_kp``, ``ppo.scale_rewards``, ...) are
translated on load (`translate_legacy`).
"""

from gustctrl.rl.variants.base import (
    LEGACY_KEYS,
    REGISTRY,
    Variant,
    Variants,
    register,
    translate_legacy,
)
from gustctrl.rl.variants.critic import Critic
from gustctrl.rl.variants.exploration import Exploration
from gustctrl.rl.variants.residual import Residual
from gustctrl.rl.variants.returns import AdvantageLambda, RewardScaling
from gustctrl.rl.variants.warmup import CriticWarmup, FrozenObsNorm

__all__ = [
    "LEGACY_KEYS",
    "REGISTRY",
    "AdvantageLambda",
    "Critic",
    "CriticWarmup",
    "Exploration",
    "FrozenObsNorm",
    "Residual",
    "RewardScaling",
    "Variant",
    "Variants",
    "register",
    "translate_legacy",
]
