"""float32 against float64 on the IBPM plant: lift histories and rewards under P control.

For each pivot and gain, every case of the chosen set is run as a closed loop on the
float64 plant (the reference) and on the float32 plant, with the same P controller
(alpha_ddot = Kp C_L); printed per case and summarised: the relative L2 difference of the
lift histories and the difference of the episode rewards. The bar of the batched-plant
issue is 1e-3 relative L2 and 0.1 in reward.

``--gain-twin EPS`` adds a third run per case: float64 again, with the gain changed by a
relative EPS (1e-7 is float32's round-off). How far that twin drifts from the reference
is the closed loop's own sensitivity to a perturbation of that size, the yardstick for
what float32 can be expected to match for a perturbation of the loop's parameters.

``--noise-twin`` adds the yardstick for round-off that acts like measurement noise. Open
loop (Kp = 0) the float32 lift differs from float64 by white noise, step to step, of
standard deviation sigma (about 3e-6 on the paper grid); the twin runs the float64 loop
with that much white noise (seeded) added to the lift the controller reads, and reports
how far its lift drifts from the clean float64 run. Where the twin drifts as far as
float32 does, the difference is the loop's own amplification of noise that small (the
mid-chord P loop's sign-flipping mode, excited while a gust passes; docs/plant.md), not
an error that grows inside the solver.

    python benchmarks/float32_accuracy.py [--cases single-15 --runs mid:50,mid:60,quarter:2]
    [--gain-twin 1e-7] [--json docs/results/float32_accuracy.json]
"""

from __future__ import annotations

import argparse
import json
import statistics

import numpy as np

from gustctrl.evaluation import parse_cases
from gustctrl.plant.ibpm import IBPMPlant
from gustctrl.reward import RewardConfig, step_reward


def episode(plant: IBPMPlant, gusts, kp: float, steps: int, sigma: float = 0.0,
            seed: int = 0) -> tuple[np.ndarray, float]:
    """Lift history and reward of the P loop alpha_ddot = Kp C_L; with ``sigma`` > 0 the
    controller reads the lift with white noise of that std added (seeded by ``seed``)."""
    cfg = RewardConfig()
    rng = np.random.default_rng(seed) if sigma > 0 else None
    m = plant.reset(gusts)
    cl, total, prev = [], 0.0, 0.0
    for _ in range(steps):
        read = m.cl if rng is None else m.cl + sigma * rng.standard_normal()
        m, cut = plant.step(kp * read)
        cl.append(m.cl)
        total += step_reward(m.cl, m.action, prev, cut, cfg)
        prev = m.action
        if cut:
            break
    return np.array(cl), total


def _diff_std(ref: np.ndarray, other: np.ndarray) -> float:
    """Standard deviation of the difference over the common length."""
    n = min(len(ref), len(other))
    return float(np.std(other[:n] - ref[:n]))


def _rel_l2(ref: np.ndarray, other: np.ndarray) -> float:
    """Relative L2 difference over the common length (a cut run is shorter)."""
    n = min(len(ref), len(other))
    return float(np.linalg.norm(ref[:n] - other[:n]) / np.linalg.norm(ref[:n]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="single-15")
    parser.add_argument("--runs", default="mid:50,mid:60,quarter:2",
                        help="PIVOT:KP pairs")
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--gain-twin", type=float, default=None, metavar="EPS",
                        help="also run float64 with Kp (1 + EPS) (see the module docstring)")
    parser.add_argument("--noise-twin", action="store_true",
                        help="also run float64 with float32's open-loop lift noise added to "
                             "the measurement (see the module docstring)")
    parser.add_argument("--device", default="cpu",
                        help="device of the float32 plant (the float64 reference stays on "
                             "the CPU)")
    parser.add_argument("--json", default=None, help="also write the rows as JSON")
    args = parser.parse_args()
    cases = parse_cases(args.cases)
    out = []
    open_loop = {}  # (pivot, case): float32's open-loop lift noise, shared by the gains
    for run in args.runs.split(","):
        pivot, kp = run.split(":")
        kp = float(kp)
        plants = {"float64": IBPMPlant(pivot=pivot, dtype="float64"),
                  "float32": IBPMPlant(pivot=pivot, dtype="float32", device=args.device)}
        rows = []
        for k, case in enumerate(cases):
            (a, ra), (b, rb) = (episode(plants[d], case.gusts, kp, args.steps)
                                for d in ("float64", "float32"))
            rel = _rel_l2(a, b)
            rows.append({"case": case.name, "rel_l2_cl": rel, "reward64": ra, "reward32": rb,
                         "reward_diff": rb - ra, "cl_norm": float(np.linalg.norm(a)),
                         "max_abs_cl_diff": float(np.abs(a[:len(b)] - b[:len(a)]).max())})
            twin = ""
            if args.gain_twin is not None:
                c, rc = episode(plants["float64"], case.gusts, kp * (1 + args.gain_twin),
                                args.steps)
                rows[-1].update(rel_l2_cl_twin=_rel_l2(a, c), reward_diff_twin=rc - ra)
                twin = f"  twin rel L2 {rows[-1]['rel_l2_cl_twin']:.2e}"
            if args.noise_twin:
                if (pivot, case.name) not in open_loop:
                    (a0, _), (b0, _) = (episode(plants[d], case.gusts, 0.0, args.steps)
                                        for d in ("float64", "float32"))
                    open_loop[pivot, case.name] = _diff_std(a0, b0)
                sigma = open_loop[pivot, case.name]
                c, _ = episode(plants["float64"], case.gusts, kp, args.steps, sigma, seed=k)
                rows[-1].update(open_loop_noise=sigma, rel_l2_cl_noise_twin=_rel_l2(a, c))
                twin += (f"  open-loop noise {sigma:.1e}, noise twin rel L2 "
                         f"{rows[-1]['rel_l2_cl_noise_twin']:.2e}")
            print(f"{pivot:8s} Kp={kp:5g} {case.name:14s} rel L2 {rel:.2e}  max|dC_L| "
                  f"{rows[-1]['max_abs_cl_diff']:.1e}  reward {ra:8.3f} / {rb:8.3f} "
                  f"(diff {rb - ra:+.4f}){twin}", flush=True)
        rels = [r["rel_l2_cl"] for r in rows]
        diffs = [abs(r["reward_diff"]) for r in rows]
        summary = {"pivot": pivot, "kp": kp, "cases": args.cases, "device": args.device,
                   "median_rel_l2": statistics.median(rels), "max_rel_l2": max(rels),
                   "max_abs_reward_diff": max(diffs),
                   "mean_reward64": statistics.mean(r["reward64"] for r in rows),
                   "mean_reward32": statistics.mean(r["reward32"] for r in rows),
                   "cases_within_1e-3": sum(r <= 1e-3 for r in rels), "rows": rows}
        if args.gain_twin is not None:
            twins = [r["rel_l2_cl_twin"] for r in rows]
            summary.update(gain_twin=args.gain_twin, median_rel_l2_twin=statistics.median(twins),
                           max_rel_l2_twin=max(twins))
        print(f"{pivot} Kp={kp:g}: rel L2 median {summary['median_rel_l2']:.2e}, max "
              f"{summary['max_rel_l2']:.2e} ({summary['cases_within_1e-3']}/{len(rows)} within "
              f"1e-3); |reward diff| max {summary['max_abs_reward_diff']:.4f}; mean reward "
              f"{summary['mean_reward64']:.3f} (float64) / {summary['mean_reward32']:.3f}")
        if args.gain_twin is not None:
            print(f"  float64 twin, Kp (1 + {args.gain_twin:g}): rel L2 median "
                  f"{summary['median_rel_l2_twin']:.2e}, max {summary['max_rel_l2_twin']:.2e}")
        if args.noise_twin:
            nt = [r["rel_l2_cl_noise_twin"] for r in rows]
            summary.update(median_open_loop_noise=statistics.median(
                r["open_loop_noise"] for r in rows), median_rel_l2_noise_twin=statistics.median(nt),
                max_rel_l2_noise_twin=max(nt), cases_within_1e_3_noise_twin=sum(
                    r <= 1e-3 for r in nt))
            print(f"  float64 with float32's open-loop lift noise (median sigma "
                  f"{summary['median_open_loop_noise']:.1e}): rel L2 median "
                  f"{summary['median_rel_l2_noise_twin']:.2e}, max "
                  f"{summary['max_rel_l2_noise_twin']:.2e} "
                  f"({summary['cases_within_1e_3_noise_twin']}/{len(rows)} within 1e-3)")
        out.append(summary)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
