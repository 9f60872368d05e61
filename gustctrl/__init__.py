"""gustctrl: learned and classical lift controllers for a pitching plate in vortex gusts.

An implementation of Zhecheng Liu and Jeff D. Eldredge, "Attention on flow control:
transformer-based reinforcement learning for lift regulation in highly disturbed flows"
(arXiv:2506.10153). The names a user of the examples needs are importable from here:

>>> import numpy as np
>>> import gustctrl
>>> gusts = gustctrl.sample_gusts(1, np.random.default_rng(0))
>>> traj = gustctrl.simulate(gustctrl.LinearPlant("mid"), gustctrl.P(kp=60), gusts)

They load their module on first use, so ``import gustctrl`` stays light: it imports
neither torch, nor python-control, nor gymnasium. It does register the gymnasium
environment ``"gustctrl/GustLift-v0"`` (`GustLiftEnv`): at once if gymnasium is already
imported, else as soon as it is, so ``gymnasium.make("gustctrl/GustLift-v0")`` works after
``import gustctrl`` in either order.

The layers of the package and their import contract are in docs/architecture.md.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
from typing import Any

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
    "OBSERVATION_EXTRAS": "gustctrl.plant.base",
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
    "ENV_ID": "gustctrl.env",
    "GustLiftEnv": "gustctrl.env",
    "make_env": "gustctrl.env",
    # trained and deployed policies
    "load_policy": "gustctrl.rl.checkpoint",
    "PolicyController": "gustctrl.rl.policy_controller",
    "OnnxController": "gustctrl.deploy.runtime",
    "shipped_controllers": "gustctrl.deploy.registry",
}

__all__ = ["__version__", *sorted(_API)]

#: Kept in step with `gustctrl.env.ENV_ID` (tests/test_env.py checks it).
_ENV_ID = "gustctrl/GustLift-v0"


def __getattr__(name: str) -> Any:
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'gustctrl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__


# -- gymnasium registration ----------------------------------------------------------------
def _register_env(gym: Any) -> None:
    """Register the task by import path: neither gustctrl.env nor torch is loaded until an
    environment is made."""
    if _ENV_ID not in gym.registry:
        gym.register(id=_ENV_ID, entry_point="gustctrl.env:GustLiftEnv",
                     vector_entry_point="gustctrl.vector_env:GustLiftVectorEnv")


class _RegisterOnGymnasiumImport(importlib.abc.MetaPathFinder):
    """Finds nothing itself: when gymnasium is first imported, it lets the usual finders
    locate it and registers the environment right after gymnasium's own module has run.

    Importing gymnasium here would cost every ``import gustctrl`` (the ONNX deployment
    path included) about a quarter of a second for a registry it may never read.
    """

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if fullname != "gymnasium":
            return None
        sys.meta_path.remove(self)  # one shot; also keeps find_spec below from recursing
        spec = importlib.util.find_spec(fullname)
        loader = getattr(spec, "loader", None)
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        exec_module = loader.exec_module

        def exec_and_register(module: Any) -> None:
            exec_module(module)
            _register_env(module)

        loader.exec_module = exec_and_register
        return spec


if "gymnasium" in sys.modules:
    _register_env(sys.modules["gymnasium"])
elif not any(isinstance(f, _RegisterOnGymnasiumImport) for f in sys.meta_path):
    sys.meta_path.insert(0, _RegisterOnGymnasiumImport())
