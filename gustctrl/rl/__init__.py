"""Reinforcement learning for the gust task: networks, PPO, pretraining, transfer, deployment.

Modules, bottom up: `config` (dataclass run configurations, JSON/TOML), `normalization`
(observation statistics owned by the policy), `networks` (transformer / LSTM / MLP
actor-critics), `checkpoint` (atomic, verified files), `seeding` (the run's seed streams),
`ppo` (CleanRL-style PPO and the resumable `Trainer`), `pretrain` (imitation of an expert
controller), `refine` (model-based refinement of a residual policy after PPO), `training`
(pretrain -> PPO -> refine, resume, transfer: what ``gustctrl train`` runs), `curves`
(learning-curve CSV and plots) and `policy_controller` (a trained policy as a
`Controller`; the spec type ``"policy"`` builds one, see `gustctrl.controllers.spec`).
"""

from gustctrl.rl.checkpoint import CheckpointError, load_checkpoint, load_policy
from gustctrl.rl.config import (
    EnvConfig,
    InitConfig,
    NetworkConfig,
    PPOConfig,
    PretrainConfig,
    RefineConfig,
    TrainConfig,
    WarmStartConfig,
    load_config,
)
from gustctrl.rl.networks import ActorCritic
from gustctrl.rl.policy_controller import PolicyController
from gustctrl.rl.ppo import Trainer
from gustctrl.rl.training import pretrain, train

__all__ = [
    "ActorCritic",
    "CheckpointError",
    "EnvConfig",
    "InitConfig",
    "NetworkConfig",
    "PPOConfig",
    "PolicyController",
    "PretrainConfig",
    "RefineConfig",
    "TrainConfig",
    "Trainer",
    "WarmStartConfig",
    "load_checkpoint",
    "load_config",
    "load_policy",
    "pretrain",
    "train",
]
