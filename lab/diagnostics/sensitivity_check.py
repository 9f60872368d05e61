"""How good is the fitted linear model's sensitivity H, which the refinement's surrogate
uses (gustctrl.rl.refine.observation_sensitivity), on the IBPM plant? (issue 39, research;
not imported by the package.)

Two finite-difference responses to a pulse of alpha_ddot, compared with H over 30
measurements, per observation entry (relative 2-norm error):

- around a gust trajectory: a policy's closed-loop actions on one training case replayed
  open loop, once as they are and once with +1 (physical) at step 30;
- at rest: no gust, a pulse of +1 at step 0 (the plant's own impulse response).

    python lab/diagnostics/sensitivity_check.py CHECKPOINT [--case train@5:three-1]
        [--dtype float64]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
import torch

from gustctrl.evaluation import parse_cases
from gustctrl.gusts import GustSequence
from gustctrl.plant.observation import feature_table
from gustctrl.rl import load_checkpoint, load_policy
from gustctrl.rl.config import TrainConfig
from gustctrl.rl.refine import closed_loop_data, observation_sensitivity
from gustctrl.rl.rollout import make_vector_env


def replay(env, gusts: list, actions: np.ndarray) -> np.ndarray:
    """Observation vectors ``(K, T + 1, F)`` of the normalised ``actions`` ``(K, T)``."""
    obs, _ = env.reset(options={"gusts": gusts})
    rows = [obs[:, -1].copy()]
    for k in range(actions.shape[1]):
        obs, *_ = env.step(actions[:, k])
        rows.append(obs[:, -1].copy())
    return np.stack(rows, 1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint")
    p.add_argument("--case", default="train@5:three-1")
    p.add_argument("--dtype", default="float64")
    p.add_argument("--at", type=int, default=30)
    args = p.parse_args()
    torch.set_num_threads(1)
    state = load_checkpoint(args.checkpoint)
    meta = state["plant_meta"]
    env_cfg = TrainConfig.from_dict(state["config"]).env
    env_cfg = replace(env_cfg, plant_kwargs={**env_cfg.plant_kwargs, "dtype": args.dtype})
    env = make_vector_env(env_cfg, 2, "batched")
    gust = parse_cases(args.case)[0].gusts
    data = closed_loop_data([load_policy(state).eval()], make_vector_env(env_cfg, 1, "batched"),
                            [gust])
    a = data["a"][0]
    T, j, unit = a.size, args.at, 1.0 / float(meta["action_limits"][1])
    pulse = np.stack([a, a + unit * (np.arange(T) == j)])
    y = replay(env, [gust, gust], pulse)
    around = (y[1] - y[0])[j + 1:]
    rest = replay(make_vector_env(env_cfg, 1, "batched"), [GustSequence(())],
                  (unit * (np.arange(T) == 0))[None])[0, 1:]
    H = observation_sensitivity(meta, T)
    n = 30
    print(f"{args.checkpoint}: pivot {meta['pivot']}, case {args.case}, {args.dtype}; relative "
          f"2-norm error over {n} measurements")
    print("| entry | H vs around the gust | H vs at rest | first value: H, around, at rest |")
    print("|---|---|---|---|")
    for i, row in enumerate(feature_table(meta["sensor_positions"], meta["observation_extras"])):
        def err(x: np.ndarray) -> float:
            return float(np.linalg.norm(H[:n, i] - x[:n, i]) / (np.linalg.norm(x[:n, i]) + 1e-30))
        print(f"| {row['name']} | {err(around):.3f} | {err(rest):.3f} | {H[0, i]:.4f}, "
              f"{around[0, i]:.4f}, {rest[0, i]:.4f} |")


if __name__ == "__main__":
    main()
