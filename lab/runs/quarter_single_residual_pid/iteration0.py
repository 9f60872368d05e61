"""Iteration 0 of lab/configs/quarter_single_residual_pid.json: the residual-PID policy
before any PPO, saved as a checkpoint (iteration0.pt) for the IBPM parity check of
README.md in this folder. Research script, not part of the package.

    .venv/bin/python lab/runs/quarter_single_residual_pid/iteration0.py
"""

from __future__ import annotations

from pathlib import Path

import torch

from gustctrl.plant.observation import plant_meta
from gustctrl.plant.factory import make_plant
from gustctrl.rl.checkpoint import save_checkpoint
from gustctrl.rl.config import load_config
from gustctrl.rl.networks import ActorCritic
from gustctrl.rl.ppo import policy_state

HERE = Path(__file__).resolve().parent
cfg = load_config(HERE.parents[1] / "configs" / "quarter_single_residual_pid.json")
plant = make_plant(cfg.env.plant, cfg.env.pivot, **dict(cfg.env.plant_kwargs))
meta = plant_meta(plant, cfg.env.window, tuple(cfg.env.observation_extras))
torch.manual_seed(cfg.seed)
policy = ActorCritic.for_plant(meta, cfg.network)
save_checkpoint(HERE / "iteration0.pt", policy_state(policy, meta, cfg))
print("written", HERE / "iteration0.pt", "action column", policy.action_index)
