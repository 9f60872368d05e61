"""The headroom above the best classical controller: an oracle that knows the gusts (issue 39).

For each case (its gusts known in advance) this finds the alpha_ddot sequence of the whole
episode that maximises the episode reward of gustctrl/reward.py on the fitted linear
plate model, and replays it on the IBPM plant (float64, the setting of ``gustctrl
evaluate --plant ibpm``):

- the linear-model optimum: on the fitted `LinearPlant` the lift is affine in the
  actions, C_L = G a + c (G lower-triangular Toeplitz from the unit-pulse response, c
  the gusts' response with no control), so maximising sum_k 1 - (C_L,k / 0.3)^2 -
  |a_k - a_{k-1}| / 10 over the box |a_k| <= 10 is a convex problem; it is solved with
  L-BFGS-B on a smoothed |.| (sqrt(d^2 + eps^2) - eps, eps down to 1e-7) warm-started
  from the PID's actions on the linear model, and the true (unsmoothed) reward is
  reported. A second start from zero checks that the solver found the optimum;
- (a) open loop: the optimal sequence replayed on the IBPM plant;
- (b) feedforward + feedback: the optimal sequence plus the best classical PID closing
  the loop on C_L(IBPM) - C_L*(model), the lift the linear model predicts for the plan
  (the PID acts on that difference with full back-calculation, tracking the part of the
  applied action that is its own, so saturation of the sum does not wind it up);
- (c) iterative learning control: the lift residual C_L(IBPM) - C_L(model) of the last
  replay, both for the actions actually applied, is added to c as a known disturbance,
  the linear problem is solved again and replayed: open loop from replay (a) (c_open),
  with the PID of (b) from replay (b) (c_fb), and open loop from the PID's own IBPM run
  (c_pid: the first residual is measured along the PID's actions). Each replay's IBPM
  reward is achievable by an oracle that knows the gusts, so the best of them is a lower
  bound of the oracle's optimum on IBPM; at a fixed point the plan's lift is met on IBPM,
  but the optimality condition still uses the linear model's G for the lift's dependence
  on the actions, so the fixed point is the IBPM optimum only as far as that dependence
  is linear.

The best classical controller of each task (`gustctrl.deploy.registry.best_classical`)
is rerun on the same batch, and its recorded per-case rewards from
controllers/baselines.json are reported beside it. Diagnostics per case: the reward's
split into its lift and effort terms, the saturated share of the optimum, the linear
optimum without the actuation limit, and the linear model's lift error on the PID's
IBPM run. Research script, not part of the package::

    OMP_NUM_THREADS=1 nice -n 19 python lab/diagnostics/headroom.py \
        --out lab/results/headroom/headroom.json --ilc 6 --ilc-mid 15 [--linear-only]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize

from gustctrl.controllers.base import BaseController
from gustctrl.controllers.basic import PID, OpenLoop
from gustctrl.controllers.spec import controller_from_spec
from gustctrl.deploy.registry import best_classical
from gustctrl.evaluation.cases import Case, parse_cases
from gustctrl.plant.base import Measurement, Plant
from gustctrl.plant.linear import LinearPlant
from gustctrl.reward import RewardConfig, episode_rewards
from gustctrl.sim import Trajectory, simulate, simulate_batch

ROOT = Path(__file__).resolve().parents[2]
#: (task name, pivot, case set of the best classical controller, the cases studied)
TASKS = (("quarter/single-15", "quarter", "single-15", "single-15:0-4"),
         ("quarter/three-45", "quarter", "three-45", "three-45:0-2"),
         ("mid/three-45", "mid", "three-45", "three-45:0-2"),
         ("quarter/eight-15", "quarter", "eight-15", "eight-15:0-2"))
REWARD = RewardConfig()
EPS = (1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7)


# -- the linear problem -------------------------------------------------------------------
def linear_plant(pivot: str) -> LinearPlant:
    return LinearPlant(pivot, model="fitted")


def affine_map(pivot: str, case: Case, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(G, c) with C_L at measurements 1..n = G a + c on the fitted linear plant, checked
    against a simulation with random actions."""
    plant = linear_plant(pivot)
    c = simulate(plant, OpenLoop(np.zeros(n)), case.gusts, n_steps=n).cl[1:]
    pulse = simulate(plant, OpenLoop(np.r_[1.0, np.zeros(n - 1)]), None, n_steps=n).cl[1:]
    idx = np.arange(n)[:, None] - np.arange(n)[None, :]
    G = np.where(idx >= 0, pulse[np.clip(idx, 0, None)], 0.0)
    # small enough that a 200-step random walk of alpha_dot stays inside the pitch limit
    a = np.random.default_rng(0).uniform(-1, 1, n) * (1.0 if n <= 100 else 0.1)
    check = simulate(plant, OpenLoop(a), case.gusts, n_steps=n).cl[1:]
    err = float(np.max(np.abs(G @ a + c - check)))
    if err > 1e-9:
        raise RuntimeError(f"{case.name}: the linear plant is not affine in the actions ({err})")
    return G, c


def reward_of(cl: np.ndarray, a: np.ndarray) -> float:
    """The true episode reward of lift samples 1..n and applied actions 0..n-1."""
    return float(np.sum(episode_rewards(cl, a, False, REWARD)))


def reward_split(cl: np.ndarray, a: np.ndarray) -> dict[str, float]:
    """The reward's lift and effort losses (the reward is n minus both)."""
    d = np.diff(np.asarray(a, dtype=float), prepend=0.0)
    return {"lift_loss": float(np.sum((np.asarray(cl) / REWARD.cl_scale) ** 2)),
            "effort_loss": float(np.sum(np.abs(d)) / REWARD.action_scale)}


def optimise(G: np.ndarray, c: np.ndarray, a0: np.ndarray, limits: tuple[float, float]
             ) -> np.ndarray:
    """The action sequence that maximises the reward with C_L = G a + c over the box
    ``limits``: L-BFGS-B on sqrt(d^2 + eps^2) - eps for |d|, eps decreasing (`EPS`)."""
    s2, w = REWARD.cl_scale ** 2, 1.0 / REWARD.action_scale

    def cost(a: np.ndarray, eps: float) -> tuple[float, np.ndarray]:
        y = G @ a + c
        d = np.diff(a, prepend=0.0)   # the reward's a_{-1} is 0
        sq = np.sqrt(d * d + eps * eps)
        gd = w * d / sq
        g = G.T @ (2.0 * y / s2) + gd
        g[:-1] -= gd[1:]
        return float(np.sum(y * y) / s2 + w * np.sum(sq - eps)), g

    a = np.clip(np.asarray(a0, dtype=float), *limits)
    bounds = [limits] * len(a)
    for eps in EPS:
        res = minimize(cost, a, args=(eps,), jac=True, method="L-BFGS-B", bounds=bounds,
                       options={"maxiter": 50_000, "maxfun": 100_000, "ftol": 1e-16,
                                "gtol": 1e-11, "maxcor": 50})
        a = res.x
    return a


def linear_run(pivot: str, case: Case, controller: Any, n: int) -> Trajectory:
    return simulate(linear_plant(pivot), controller, case.gusts, n_steps=n)


# -- feedforward + feedback ---------------------------------------------------------------
class FeedforwardPID(BaseController):
    """a_k = ff_k + PID(C_L,k - C_L*_k): a planned sequence with a PID on the lift's
    deviation from the plan. The inner PID has full back-calculation on the applied
    action minus the feedforward (``track_applied``), so it never winds up when the sum
    saturates; it is unsaturated itself, the plant clips the sum."""

    type_name = "feedforward_pid"

    def __init__(self, ff: np.ndarray, cl_plan: np.ndarray, pid_spec: dict[str, Any]) -> None:
        params = {k: v for k, v in pid_spec.items() if k not in ("type", "limits")}
        self.pid = PID(**params, limits=None, track_applied=True)
        self.dt_control = self.pid.dt_control
        self.ff = np.asarray(ff, dtype=float)
        self.cl_plan = np.asarray(cl_plan, dtype=float)   # measurements 0..n-1
        self.limits = (-math.inf, math.inf)
        self.reset()

    def bind(self, plant: Plant) -> None:
        self.check_plant(plant)
        self.limits = tuple(plant.action_limits)

    def reset(self) -> None:
        self.pid.reset()
        self._k = 0
        self._ff_prev = 0.0

    def __call__(self, m: Measurement) -> float:
        k = self._k
        own = Measurement(t=m.t, cdp=m.cdp, cl=m.cl - self.cl_plan[k], cd=m.cd, alpha=m.alpha,
                          alpha_dot=m.alpha_dot, action=m.action - self._ff_prev)
        u = float(np.clip(self.ff[k] + self.pid(own), *self.limits))
        self._ff_prev = self.ff[k]
        self._k += 1
        return u

    def spec(self) -> dict[str, Any]:
        return {"type": self.type_name, "pid": self.pid.spec(), "ff": self.ff.tolist()}


# -- IBPM replays ---------------------------------------------------------------------------
def ibpm_round(pivot: str, cases: list[Case], controllers: list[Any], n: int) -> list[Trajectory]:
    """One batched float64 IBPM episode per case (all cases of a pivot on one batch)."""
    from gustctrl.plant.factory import make_plant_batch

    plants = make_plant_batch("ibpm", pivot, len(cases))
    return simulate_batch(plants, controllers, [c.gusts for c in cases], n_steps=n)


def summary(traj: Trajectory) -> dict[str, Any]:
    m = traj.metrics()
    return {"reward": m["reward"], "cl_norm": m["cl_norm"], "peak_cl": m["peak_cl"],
            "saturated_fraction": m["saturated_fraction"], "cut": m["cut"],
            **reward_split(traj.cl[1:], traj.applied)}


def recorded_best(pivot: str, task_set: str) -> tuple[str, dict[str, Any], dict[str, float]]:
    """The best classical controller's label, spec and recorded per-case IBPM rewards."""
    label, spec = best_classical(pivot, task_set)
    data = json.loads((ROOT / "controllers" / "baselines.json").read_text())
    entry = next(e for e in data[pivot] if e["label"] == label)
    rec = json.loads((ROOT / entry["results"][task_set]["file"]).read_text())
    if isinstance(rec, list):  # a file of several controllers: the one with the spec
        rec = next(r for r in rec if r["controller"].get("type") == spec["type"]
                   and all(r["controller"].get(k) == v for k, v in spec.items()
                           if k in ("kp", "ki", "kd")))
    return label, spec, {p["case"]: float(p["reward"]) for p in rec["per_case"]}


def merged(paths: list[Path]) -> dict[str, Any]:
    """The results of several files, the (c) forms of a case gathered from all of them
    (the replays (a), (b) and the PID's run are taken from the first file that has it)."""
    data: dict[str, Any] = {"tasks": {}}
    for path in paths:
        for task, t in json.loads(path.read_text())["tasks"].items():
            if task not in data["tasks"]:
                data["tasks"][task] = t
                continue
            have = {r["case"]: r for r in data["tasks"][task]["cases"]}
            for r in t["cases"]:
                for form in ("c_open", "c_fb", "c_pid"):
                    if form in r.get("ibpm", {}) and form not in have[r["case"]]["ibpm"]:
                        have[r["case"]]["ibpm"][form] = r["ibpm"][form]
    return data


def table(paths: list[Path]) -> str:
    """The README's Markdown tables of results files (per case, then per task means)."""
    data = merged(paths)
    rows = ["| task | case | best classical | linear: PID | linear: optimum | (a) open loop "
            "| (b) ff + PID | (c) ILC best (form, iteration) | (c) - best classical |",
            "|---|---|---|---|---|---|---|---|---|"]
    means = ["| task | cases | best classical | linear: PID | linear: optimum | (a) | (b) "
             "| (c) | (c) - best classical | lift / effort loss, best classical | "
             "lift / effort loss, (c) last iterate |", "|---" * 11 + "|"]
    for task, t in data["tasks"].items():
        cols: list[list[float]] = [[] for _ in range(9)]
        best_forms = []
        for r in t["cases"]:
            ib, lin = r["ibpm"], r["linear"]
            forms = [f for f in ("c_open", "c_fb", "c_pid") if f in ib]
            # iteration 0 of a form is its starting replay ((a), (b) or the PID): the best
            # of (c) is taken over the re-optimised replays only, so it is never the PID's
            best = {f: int(np.argmax(ib[f]["rewards_by_iteration"][1:])) + 1 for f in forms}
            form = max(forms, key=lambda f: ib[f]["rewards_by_iteration"][best[f]])
            it = best[form]
            best_c = ib[form]["rewards_by_iteration"][it]
            best_forms.append(form)
            ref = ib["best_classical"]["reward"]
            vals = [ref, lin["pid"]["reward"], lin["optimum"]["reward"],
                    ib["a_open_loop"]["reward"], ib["b_feedforward_pid"]["reward"], best_c,
                    best_c - ref]
            rows.append(f"| {task} | {r['case'].split(':')[-1]} | " + " | ".join(
                f"{v:.2f}" for v in vals[:5]) + f" | {best_c:.2f} ({form}, {it}) | "
                f"{vals[6]:+.2f} |")
            for col, v in zip(cols, vals, strict=False):
                col.append(v)
            cols[7].append(ib["best_classical"]["lift_loss"])
            cols[8].append(ib["best_classical"]["effort_loss"])
        # the losses are recorded for the last iterate of each form (the best one where
        # (c) converged); shown for the form of the best replay
        lift_c = [r["ibpm"][f]["last"]["lift_loss"] for r, f in zip(t["cases"], best_forms,
                                                                      strict=True)]
        eff_c = [r["ibpm"][f]["last"]["effort_loss"] for r, f in zip(t["cases"], best_forms,
                                                                      strict=True)]
        m = [float(np.mean(c)) for c in cols]
        means.append(f"| {task} | {len(t['cases'])} | " + " | ".join(f"{v:.2f}" for v in m[:6])
                     + f" | {m[6]:+.2f} | {m[7]:.2f} / {m[8]:.2f} | "
                     f"{np.mean(lift_c):.2f} / {np.mean(eff_c):.2f} |")
    return "\n".join(rows) + "\n\n" + "\n".join(means)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=None, help="results JSON to write")
    ap.add_argument("--table", type=Path, nargs="+", default=None,
                    help="print the Markdown tables of these results files and stop")
    ap.add_argument("--ilc", type=int, default=5, help="iterations of (c), each form")
    ap.add_argument("--ilc-mid", type=int, default=None, help="iterations at mid chord "
                    "(default --ilc)")
    ap.add_argument("--forms", default="c_open,c_fb,c_pid",
                    help="forms of (c): c_open starts from replay (a), c_fb from (b) and keeps "
                    "the PID, c_pid starts from the PID's run and replays open loop")
    ap.add_argument("--tasks", default=",".join(t[0] for t in TASKS[:3]),
                    help="comma-separated task names (default all)")
    ap.add_argument("--linear-only", action="store_true")
    ap.add_argument("--steps", type=int, default=100,
                    help="episode length: 200 for the eight-gust task (run it on its own)")
    args = ap.parse_args()
    if args.table is not None:
        print(table(args.table))
        return
    if args.out is None:
        ap.error("--out is required (or --table)")
    import torch

    torch.set_num_threads(1)
    n = args.steps
    t_start = time.time()
    out: dict[str, Any] = {"command": "lab/diagnostics/headroom.py", "args": vars(args) | {
                               "out": str(args.out)}, "n_steps": n,
                           "reward": REWARD.to_dict(), "tasks": {}}
    per_pivot: dict[str, list[dict[str, Any]]] = {}
    wanted = args.tasks.split(",")
    unknown = set(wanted) - {t[0] for t in TASKS}
    if unknown:
        ap.error(f"--tasks: unknown {sorted(unknown)}; known {[t[0] for t in TASKS]}")
    for task, pivot, task_set, spec_cases in (t for t in TASKS if t[0] in wanted):
        label, spec, recorded = recorded_best(pivot, task_set)
        limits = tuple(linear_plant(pivot).action_limits)
        rows = []
        for case in parse_cases(spec_cases):
            G, c = affine_map(pivot, case, n)
            pid_lin = linear_run(pivot, case, controller_from_spec(spec), n)
            a_opt = optimise(G, c, pid_lin.applied, limits)
            a_zero = optimise(G, c, np.zeros(n), limits)
            a_free = optimise(G, c, a_opt, (-1e4, 1e4))
            opt_lin = linear_run(pivot, case, OpenLoop(a_opt), n)
            r_opt = reward_of(G @ a_opt + c, a_opt)
            row = {"case": case.name, "gusts": case.gusts.to_list(),
                   "best_classical_recorded": recorded[case.name],
                   "linear": {
                       "pid": summary(pid_lin),
                       "optimum": {**summary(opt_lin), "reward_affine": r_opt,
                                   "max_alpha": float(np.max(np.abs(opt_lin.alpha)))},
                       "optimum_from_zero": reward_of(G @ a_zero + c, a_zero),
                       "optimum_unlimited": reward_of(G @ a_free + c, a_free),
                       "max_abs_action_unlimited": float(np.max(np.abs(a_free)))},
                   "actions": {"optimum": a_opt.tolist()}}
            row["_G"], row["_c"], row["_plan"] = G, c, opt_lin
            rows.append(row)
            print(f"{task} {case.name}: best classical (recorded) {recorded[case.name]:.3f}; "
                  f"linear model: PID {row['linear']['pid']['reward']:.3f}, optimum {r_opt:.3f} "
                  f"(from zero {row['linear']['optimum_from_zero']:.3f}, unlimited "
                  f"{row['linear']['optimum_unlimited']:.3f}, saturated "
                  f"{row['linear']['optimum']['saturated_fraction']:.2f})", flush=True)
        out["tasks"][task] = {"pivot": pivot, "best_classical": {"label": label, "spec": spec},
                              "cases": rows}
        per_pivot.setdefault(pivot, []).extend(rows)
        for row in rows:
            row["_spec"] = spec

    if not args.linear_only:
        for pivot, rows in per_pivot.items():
            cases = [Case(r["case"], _gusts(r)) for r in rows]
            t0 = time.time()
            pid = ibpm_round(pivot, cases, [controller_from_spec(r["_spec"]) for r in rows], n)
            print(f"{pivot}: IBPM round of {len(rows)} cases {time.time() - t0:.0f} s", flush=True)
            replay_a = ibpm_round(pivot, cases, [OpenLoop(r["_plan"].applied) for r in rows], n)
            replay_b = ibpm_round(pivot, cases, [FeedforwardPID(r["_plan"].applied,
                                                                r["_plan"].cl[:n], r["_spec"])
                                                 for r in rows], n)
            for r, tp, ta, tb in zip(rows, pid, replay_a, replay_b, strict=True):
                G, c = r["_G"], r["_c"]
                resid = tp.cl[1:] - (G @ tp.applied + c)
                r["ibpm"] = {"best_classical": summary(tp), "a_open_loop": summary(ta),
                             "b_feedforward_pid": summary(tb)}
                r["model_error_on_pid_run"] = {
                    "rms_cl": float(np.sqrt(np.mean(resid ** 2))),
                    "lift_loss_of_error": float(np.sum((resid / REWARD.cl_scale) ** 2))}
                r["actions"]["pid_ibpm"] = tp.applied.tolist()
            starts = {"c_open": replay_a, "c_fb": replay_b, "c_pid": pid}
            n_ilc = args.ilc_mid if (pivot == "mid" and args.ilc_mid is not None) else args.ilc
            for form in args.forms.split(","):
                last = starts[form]
                hist = [[summary(t)["reward"]] for t in last]
                for it in range(n_ilc):
                    ctrls = []
                    for r, t in zip(rows, last, strict=True):
                        G, c = r["_G"], r["_c"]
                        resid = t.cl[1:] - (G @ t.applied + c)
                        a = optimise(G, c + resid, t.applied, tuple(t.action_limits))
                        plan = G @ a + c + resid
                        # c_fb: the PID tracks the plan's lift at measurements 0..n-1 (0:
                        # the reset, as measured); c_open and c_pid replay the plan alone
                        ctrls.append(FeedforwardPID(a, np.r_[t.cl[0], plan[:-1]], r["_spec"])
                                     if form == "c_fb" else OpenLoop(a))
                    last = ibpm_round(pivot, cases, ctrls, n)
                    for h, t in zip(hist, last, strict=True):
                        h.append(summary(t)["reward"])
                    print(f"{pivot} {form} iteration {it + 1}: "
                          + " ".join(f"{h[-1]:.3f}" for h in hist), flush=True)
                for r, h, t in zip(rows, hist, last, strict=True):
                    r["ibpm"][form] = {"rewards_by_iteration": h, "best": max(h),
                                       "best_iteration": int(np.argmax(h)),
                                       "last": summary(t)}
                    r["actions"][form + "_last"] = t.applied.tolist()
                print(f"{pivot}: {form} done, {time.time() - t_start:.0f} s", flush=True)
    for task in out["tasks"].values():
        for r in task["cases"]:
            for k in [k for k in r if k.startswith("_")]:
                del r[k]
    out["wall_time_s"] = time.time() - t_start
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(dump(out))
    print(f"wrote {args.out}")


def dump(out: dict[str, Any]) -> str:
    """The results as JSON, each case on one line and the action sequences rounded to
    1e-6 (lab/ has a size bar; the rewards keep every digit)."""
    out = json.loads(json.dumps(out))
    lines = {}
    for t, task in out["tasks"].items():
        for i, r in enumerate(task["cases"]):
            r["actions"] = {k: [round(v, 6) for v in a] for k, a in r["actions"].items()}
            key = f"@@{t}#{i}@@"
            lines[key] = json.dumps(r, separators=(",", ":"))
            task["cases"][i] = key
    text = json.dumps(out, indent=1)
    for key, line in lines.items():
        text = text.replace(json.dumps(key), line)
    return text + "\n"


def _gusts(row: dict[str, Any]):
    from gustctrl.gusts import GustSequence

    return GustSequence.from_list(row["gusts"])


if __name__ == "__main__":
    main()
