"""How close to instability is a residual policy's loop on the fitted linear model?
(issue 39, research; not imported by the package.)

The refinement's surrogate closes the loop through the model's sensitivity H
(`gustctrl.rl.refine.observation_sensitivity`). Here that loop is run at rest (no gust):
the policy's action deviation after a 1e-4 pulse, with the flow's entries of H (pressures
and lift; alpha, alpha_dot and the action are kinematics) scaled by s. The loop is stable
at s if the deviation does not grow (growth <= 1, `pulse_growth`). With
``--base`` the correction is zeroed: the residual's PID alone.

    python lab/diagnostics/loop_margin.py CHECKPOINT [CHECKPOINT ...] [--base] [--steps 200]
"""

from __future__ import annotations

import argparse

import torch

from gustctrl.rl import load_checkpoint, load_policy
from gustctrl.rl.refine import _zero_correction, observation_sensitivity

SCALES = (0.8, 0.9, 0.95, 1.0, 1.02, 1.05, 1.1)


@torch.no_grad()
def pulse_growth(policy, H: torch.Tensor, steps: int) -> float:
    """max |deviation| over the last quarter of ``steps`` over its max over the quarter
    before (inf once it has left the linear range: the clamp to the action limits would
    hide the growth)."""
    w, f = policy.window, H.shape[1]
    win = torch.zeros(1, w, f)
    a0 = policy(win)[:, 0]
    acts: list[torch.Tensor] = []
    for k in range(steps):
        acts.append(policy(win)[:, 0] - a0 + (1e-4 if k == 0 else 0.0))
        y = torch.stack(acts, 1) @ H[:k + 1].flip(0)
        win = torch.cat([win[:, 1:], y[:, None]], 1)
    amp = torch.stack(acts, 1).abs()[0]
    if float(amp.max()) > 0.1:
        return float("inf")
    # a neutral mode (the pitch angle is not regulated) leaves a constant: growth is the
    # last quarter against the quarter before
    return float(amp[-steps // 4:].max() / amp[steps // 2:-steps // 4].max())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--base", action="store_true", help="zero the correction (the PID alone)")
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args()
    torch.set_num_threads(1)
    for path in args.checkpoints:
        state = load_checkpoint(path)
        policy = load_policy(state).eval()
        if args.base:
            _zero_correction(policy)
        H = torch.as_tensor(observation_sensitivity(state["plant_meta"], args.steps),
                            dtype=torch.float32)
        flow = torch.zeros(H.shape[1])
        flow[:len(state["plant_meta"]["sensor_positions"]) + 1] = 1.0
        growth = {s: pulse_growth(policy, H * (1 + (s - 1) * flow), args.steps)
                  for s in SCALES}
        print(f"{path}{' (base law)' if args.base else ''}: growth "
              + ", ".join(f"{g:.3g} at s = {s}" for s, g in growth.items()), flush=True)


if __name__ == "__main__":
    main()
