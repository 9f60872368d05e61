"""How far trained policies have moved: their actions on the same observation windows.

Runs the first policy given, deterministically, on ``--envs`` three-gust episodes of the
plant (seeded 0, 1, ...), keeps every window it saw, and prints for each policy on those
windows: the rms of its deterministic action, the rms difference from the first policy's
action, and for a residual policy (the ``residual`` variant) the mean, rms and largest
magnitude of the network's correction to its P law, all in physical alpha_ddot. A
policy's KL per PPO iteration bounds how fast that correction can grow; this measures
how far it did.

    R=lab/runs/mid_three_residual_p50/policies
    python lab/diagnostics/policy_drift.py $R/iter_00010.pt $R/iter_00040.pt --envs 24
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from gustctrl.rl import CheckpointError, load_checkpoint, load_policy
from gustctrl.rl.config import EnvConfig
from gustctrl.rl.ppo import make_vector_env


def windows(policy: torch.nn.Module, env_config: EnvConfig, n: int) -> torch.Tensor:
    """Every window ``policy`` sees in ``n`` deterministic episodes (seeds 0..n-1)."""
    envs = make_vector_env(env_config, n)
    obs, _ = envs.reset(seed=list(range(n)))
    seen, alive = [], np.ones(n, dtype=bool)
    while True:
        o = torch.as_tensor(obs, dtype=torch.float32)
        seen.append(o[alive])
        with torch.no_grad():
            a = policy.action_mean(o).numpy()      # the environment clips to [-1, 1]
        obs, _, term, trunc, _ = envs.step(a)
        alive &= ~(term | trunc)
        if not alive.any():
            break
    envs.close()
    return torch.cat(seen)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("policies", nargs="+", type=Path, help="checkpoints or policy files")
    ap.add_argument("--envs", type=int, default=24, help="episodes (default 24)")
    ap.add_argument("--plant", default="ibpm", help="ibpm (default, float32) or linear")
    ap.add_argument("--pivot", default="mid")
    ap.add_argument("--gusts", type=int, default=3)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    try:
        pols = [load_policy(load_checkpoint(p)) for p in args.policies]
    except (CheckpointError, ValueError, OSError) as exc:
        print(f"policy_drift: {exc}", file=sys.stderr)
        return 2
    kwargs = {"dtype": "float32"} if args.plant == "ibpm" else {}
    env = EnvConfig(plant=args.plant, pivot=args.pivot, n_gusts=args.gusts,
                    plant_kwargs=kwargs)
    w = windows(pols[0], env, args.envs)
    print(f"{len(w)} windows from {args.envs} {args.gusts}-gust episodes on the {args.plant} "
          f"plant under {args.policies[0]}")
    print("| policy | action rms | rms diff from first | correction mean | rms | max |")
    print("|---|---|---|---|---|---|")
    first = None
    with torch.no_grad():
        for path, pol in zip(args.policies, pols, strict=True):
            act = pol(w)[:, 0]
            first = act if first is None else first
            cells = [f"{act.pow(2).mean().sqrt():.3f}", f"{(act - first).pow(2).mean().sqrt():.4f}"]
            if pol.base_law(w) is not None:
                corr = (pol.action_mean(w) - pol.base_law(w))[:, 0] * pol.action_half
                cells += [f"{corr.mean():+.4f}", f"{corr.pow(2).mean().sqrt():.4f}",
                          f"{corr.abs().max():.4f}"]
            else:
                cells += ["", "", ""]
            print(f"| {path} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
