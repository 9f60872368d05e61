"""gustctrl: learned and classical lift controllers for a pitching plate in vortex gusts.

An implementation of Zhecheng Liu and Jeff D. Eldredge, "Attention on flow control:
transformer-based reinforcement learning for lift regulation in highly disturbed flows"
(arXiv:2506.10153). The names a user of the examples needs are importable from here:

>>> import numpy as np
>>> import gustctrl
>>> gusts = gustctrl.sample_gusts(1, np.random.default_rng(0))
>>> traj = gustctrl.simulate(gustctrl.LinearPlant("mid"), gustctrl.P(kp=60), gusts)

They load their module on first use, so ``import gustctrl`` stays light: it imports
neither torch nor python-control. It does import gymnasium, to register the environment
``"gustctrl/GustLift-v0"`` (`GustLiftEnv`, `gustctrl.envs`) as gymnasium documents
(``import gustctrl; gymnasium.register_envs(gustctrl)``), so
``gymnasium.make("gustctrl/GustLift-v0")`` works after ``import gustctrl``.

The layers of the package and their import contract are in docs/architecture.md.
"""

from __future__ import annotations

import importlib
from typing import Any

from gustctrl import envs as _envs  # noqa: F401  (registers "gustctrl/GustLift-v0")

__version__ = "0.1.0"

#: Public name -> the module that defines it (loaded on first access).
_API = {
    # gusts
    "Gust": "gustctrl.gusts",
    "GustSequence": "gustctrl.gusts",
    "PAPER_GUST_STRENGTH": "gustctrl.gusts",
    "sample_gusts": "gustctrl.gusts",
    # plants
    "Plant": "gustctrl.plant.base",
    "Measurement": "gustctrl.plant.base",
    "OBSERVATION_EXTRAS": "gustctrl.plant.observation",
    "DEFAULT_SENSORS": "gustctrl.geometry",
    "IBPMPlant": "gustctrl.plant.ibpm",
    "BatchedIBPMPlant": "gustctrl.plant.ibpm",
    "LinearPlant": "gustctrl.plant.linear",
    "make_plant": "gustctrl.plant.factory",
    "make_plant_batch": "gustctrl.plant.factory",
    # controllers
    "Controller": "gustctrl.controllers",
    "NoControl": "gustctrl.controllers",
    "P": "gustctrl.controllers",
    "PID": "gustctrl.controllers",
    "OpenLoop": "gustctrl.controllers",
    "LinearController": "gustctrl.controllers",
    "controller_from_spec": "gustctrl.controllers",
    "register_controller": "gustctrl.controllers",
    # closed loop and evaluation
    "replay": "gustctrl.sim",
    "simulate": "gustctrl.sim",
    "simulate_batch": "gustctrl.sim",
    "compare": "gustctrl.comparison",
    "Trajectory": "gustctrl.sim",
    "RewardConfig": "gustctrl.reward",
    "case_set": "gustctrl.evaluation",
    "evaluate": "gustctrl.evaluation",
    "Evaluator": "gustctrl.evaluation",
    "PlantSpec": "gustctrl.evaluation",
    "paired": "gustctrl.evaluation",
    # the gymnasium task
    "ENV_ID": "gustctrl.envs",
    "GustLiftEnv": "gustctrl.envs.single",
    "make_env": "gustctrl.envs.single",
    # trained and deployed policies
    "load_policy": "gustctrl.rl.checkpoint",
    "PolicyController": "gustctrl.rl.policy_controller",
    "OnnxController": "gustctrl.deploy.runtime",
    "shipped_controllers": "gustctrl.deploy.registry",
}

__all__ = ["__version__", *sorted(_API)]


def __getattr__(name: str) -> Any:
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'gustctrl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
