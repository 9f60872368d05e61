"""A trained policy as a `gustctrl.controllers.Controller`.

`PolicyController` keeps its own observation window (the same `ObservationWindow` the
environment uses, padded by repetition at the first measurement after `reset`) and returns
the policy's deterministic action: the mean, clipped to the limits, in physical units. Its
observation statistics are those saved with the policy and never change. It is registered
as controller type ``"policy"``, so ``controller_from_spec("policy:checkpoint=run/checkpoint.pt")``
builds one, and `simulate`/`evaluate` run it like any P or PID controller.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from gustctrl.plant.base import Measurement, Plant, check_trained_setup
from gustctrl.plant.observation import ObservationWindow, check_observation_extras
from gustctrl.rl.checkpoint import load_checkpoint, load_policy, trained_plant
from gustctrl.rl.networks import ActorCritic

__all__ = ["PolicyController"]


class PolicyController:
    """Deterministic controller from a trained `ActorCritic`.

    Parameters
    ----------
    policy : ActorCritic
        The trained network (put in eval mode, gradients off).
    plant_meta : dict, optional
        What the policy was trained on (`GustLiftEnv.plant_meta`): control step, pivot,
        sensor positions, action limits. `check_plant` compares a plant with it.
    checkpoint : str or Path, optional
        Where the policy came from (for `spec`).
    trained_plant : str, optional
        The plant kind it was trained on (``"linear"``, ``"ibpm"``); `check_plant` warns
        when it runs on another kind.
    """

    type_name = "policy"

    def __init__(self, policy: ActorCritic, plant_meta: dict[str, Any] | None = None,
                 checkpoint: str | Path | None = None,
                 trained_plant: str | None = None) -> None:
        self.policy = policy.eval()
        for p in self.policy.parameters():
            p.requires_grad_(False)
        self.plant_meta = dict(plant_meta or {})
        self.dt_control: float | None = self.plant_meta.get("dt_control")
        self.checkpoint = None if checkpoint is None else str(checkpoint)
        self.trained_plant = trained_plant
        # policies trained before observation extras existed read the paper's vector
        self.observation_extras = check_observation_extras(
            self.plant_meta.get("observation_extras"))
        self._window = ObservationWindow(policy.window, policy.obs_size)

    @classmethod
    def from_checkpoint(cls, checkpoint: str | Path) -> PolicyController:
        """Load the policy of a training checkpoint or a policy-only file."""
        state = load_checkpoint(checkpoint)
        recorded = trained_plant(state)
        env = (state.get("config") or {}).get("env") or {}
        plant = recorded.kind if recorded is not None else env.get("plant")
        return cls(load_policy(state), state.get("plant_meta"), checkpoint,
                   trained_plant=plant if isinstance(plant, str) else None)

    def reset(self) -> None:
        self._window.clear()

    @torch.no_grad()
    def __call__(self, measurement: Measurement) -> float:
        window = self._window.push(measurement.observation(self.observation_extras))
        return float(self.policy(torch.from_numpy(window)[None])[0, 0])

    def check_plant(self, plant: Plant) -> None:
        """Refuse a plant whose observation, control step, pivot or limits differ from training."""
        meta = self.plant_meta
        check_trained_setup(f"the policy {self.checkpoint}" if self.checkpoint else "the policy",
                            plant, n_features=self.policy.obs_size,
                            extras=self.observation_extras, trained_on=self.trained_plant,
                            dt_control=meta.get("dt_control"), pivot=meta.get("pivot"),
                            sensor_positions=meta.get("sensor_positions"),
                            action_limits=meta.get("action_limits"))

    def bind(self, plant: Plant) -> None:
        self.check_plant(plant)

    def spec(self) -> dict[str, Any]:
        return {"type": self.type_name, "checkpoint": self.checkpoint}

