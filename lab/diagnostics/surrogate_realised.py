"""Does the refinement's surrogate gain come true on the plant? (issue 39, research; not
imported by the package.)

One refinement round from CHECKPOINT on the cases of CONFIG's next round, with the
policy's IBPM return on those *same* cases measured again after k Adam steps (k in
--at): if the surrogate's predicted gain shows up on the same cases, a loss on the next
round's fresh cases is generalisation; if it does not, the surrogate itself misleads.

    python lab/diagnostics/surrogate_realised.py CONFIG CHECKPOINT [--round 1] [--at 3 10 30]
        [--horizon H] [--lr LR]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from gustctrl.evaluation import parse_cases
from gustctrl.rl.config import load_config
from gustctrl.rl.refine import _FAMILY, Refiner, closed_loop_data, surrogate_return
from gustctrl.rl.rollout import make_vector_env


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("config")
    ap.add_argument("checkpoint")
    ap.add_argument("--round", type=int, default=1)
    ap.add_argument("--at", type=int, nargs="+", default=[3, 10, 30])
    ap.add_argument("--horizon", type=int, default=None, help="surrogate restarts (refine.horizon)")
    ap.add_argument("--lr", type=float, default=None, help="learning rate (default: the config's)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    cfg = load_config(args.config)
    r = Refiner(cfg, "/tmp/surrogate_realised", args.checkpoint)
    if args.lr is not None:
        for group in r.optimizer.param_groups:
            group["lr"] = args.lr
    n = r.cfg.cases_per_round
    cases = f"train@{r.cfg.case_seed + args.round}:{_FAMILY[cfg.env.n_gusts]}-{n}"
    gusts = [c.gusts for c in parse_cases(cases)]
    env = make_vector_env(cfg.env, 2 * n, "batched")
    data = closed_loop_data([r.policy, r.base], env, gusts)
    env.close()
    env1 = make_vector_env(cfg.env, n, "batched")
    ret0, base = data["returns"][:n], data["returns"][n:]
    half = float(r.policy.action_half.reshape(-1)[0])
    mid = float(r.policy.action_mid.reshape(-1)[0])
    keep = ~data["cut"][:n]
    Y = torch.as_tensor(data["Y"][:n][keep], dtype=torch.float32)
    A = torch.as_tensor(mid + half * data["a"][:n][keep], dtype=torch.float32)
    from gustctrl.rl.refine import observation_sensitivity
    H = torch.as_tensor(observation_sensitivity(r.plant_meta, Y.shape[1] - 1), dtype=torch.float32)
    cl = len(r.plant_meta["sensor_positions"])
    rows = [{"steps": 0, "surrogate": float(ret0[keep].mean()), "plant": float(ret0.mean()),
             "plant_minus_base": float((ret0 - base).mean())}]
    print(rows[-1], flush=True)
    r.policy.train()
    for k in range(1, max(args.at) + 1):
        r.optimizer.zero_grad()
        v = surrogate_return(r.policy, Y, A, H, cl, cfg.env.reward, args.horizon)
        (-v).backward()
        torch.nn.utils.clip_grad_norm_(r.params, r.cfg.max_grad_norm)
        r.optimizer.step()
        if k in args.at:
            r.policy.eval()
            with torch.no_grad():
                vs = float(surrogate_return(r.policy, Y, A, H, cl, cfg.env.reward, args.horizon))
            got = closed_loop_data([r.policy], env1, gusts)["returns"]
            rows.append({"steps": k, "surrogate": vs, "plant": float(got.mean()),
                         "plant_minus_base": float((got - base).mean()),
                         "plant_gain_per_case": (got - ret0).round(3).tolist()})
            print({key: v for key, v in rows[-1].items() if key != "plant_gain_per_case"},
                  flush=True)
            r.policy.train()
    env1.close()
    if args.out:
        json.dump({"config": args.config, "checkpoint": args.checkpoint, "cases": cases,
                   "horizon": args.horizon, "lr": args.lr,
                   "rows": rows}, open(args.out, "w"), indent=1)


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
