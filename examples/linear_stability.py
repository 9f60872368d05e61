"""Linear-theory view of the paper's P control: stable gain ranges of the sampled loop,
a spectral-radius sweep plot, and P / LQG episode rewards on the classical linear plant.

    OMP_NUM_THREADS=1 python examples/linear_stability.py [--out gustctrl-out/linear_sweep.png]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gustctrl.gusts import sample_gusts
from gustctrl.linear import analysis
from gustctrl.plant.linear import LinearPlant
from gustctrl.reward import episode_rewards


def episode(plant, policy, gusts, n_steps=100):
    m = plant.reset(gusts)
    cl, act, cut = [], [], False
    for _ in range(n_steps):
        m, cut = plant.step(policy(m))
        cl.append(m.cl)
        act.append(m.action)
        if cut:
            break
    return float(episode_rewards(np.array(cl), np.array(act), cut).sum())


def lqg_policy(ctrl):
    A, B, C, D = (np.asarray(M) for M in (ctrl.A, ctrl.B, ctrl.C, ctrl.D))
    state = {"x": np.zeros(A.shape[0])}

    def policy(m):
        if m.t == 0.0:
            state["x"] = np.zeros(A.shape[0])
        u = np.array([m.cl, m.alpha, m.action])
        a = float(C[0] @ state["x"] + D[0] @ u)
        state["x"] = A @ state["x"] + B @ u
        return a

    return policy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="gustctrl-out/linear_sweep.png")
    ap.add_argument("--cases", type=int, default=15, help="random single-gust cases")
    args = ap.parse_args()
    for piv in ("mid", "quarter"):
        r = analysis.stable_gain_range(piv)
        print(f"{piv:8s} stable Kp: " + ", ".join(f"({a:.4g}, {b:.4g})" for a, b in r.intervals))
    print("sweep plot:", analysis.plot_spectral_radius_sweep(args.out))

    cases = [sample_gusts(1, np.random.default_rng(s)) for s in range(args.cases)]
    for piv, gains in (("mid", (0, 10, 20, 28, 30, 60)), ("quarter", (0, 1, 2, 2.2, 3))):
        plant = LinearPlant(piv)
        for kp in gains:
            t0 = time.perf_counter()
            rew = [episode(plant, lambda m, kp=kp: kp * m.cl, g) for g in cases]
            ms = 1e3 * (time.perf_counter() - t0) / len(cases)
            print(f"{piv:8s} P Kp={kp:<5g} mean reward {np.mean(rew):10.2f}  ({ms:.1f} ms/episode)")
        pol = lqg_policy(analysis.design_lqg(piv))
        rew = [episode(plant, pol, g) for g in cases]
        print(f"{piv:8s} LQG       mean reward {np.mean(rew):10.2f}")


if __name__ == "__main__":
    main()
