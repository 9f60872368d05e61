"""Time to a controller: train from nothing until a held-out score reaches a target.

Starts a training run (the library's `gustctrl.rl.training.train`, as ``gustctrl train``
runs it) and every ``--probe-every`` iterations evaluates the deterministic policy on a
fixed held-out case set on the evaluation plant (default: the float64 IBPM plate,
``single-15``, batched 15 at a time). It stops when the mean reward first reaches the
target (default: the pivot's best P of ``controllers/baselines.json`` on the same
held-out set, plus ``--margin`` 20; computed and cached by the evaluation cache, 73.45 at
quarter chord on single-15), or after ``--max-minutes``. The policy that reached it is then
evaluated once on a second, fresh case set that no selection has used (default
``single-30:15-29``: cases 15 to 29 of the evaluation stream, disjoint from single-15),
beside best P on the same cases.

The training may run in stages (``--stage CONFIG[:ITERATIONS]``, repeatable): each stage
after the first starts from the previous stage's last policy (transfer, the config's
``init`` section says what is kept), e.g. multi-fidelity, many cheap linear-plant
iterations and then the IBPM plate. A stage with ITERATIONS runs that many and is probed
at its end (for a cheap stage: the transfer gap, its policy's held-out score before any
fine-tuning); the last stage runs until the target or the cap and is probed every
``--probe-every`` iterations.

It prints, and writes to ``OUT/result.json`` after every probe (atomically, so a crash or
kill leaves the last probe's state), the training wall time (everything but the probes:
rollouts, updates, checkpoints, setup) apart from the probes' wall time, the same two as
this process's CPU time (the steadier figure on a shared machine), the rollout and
update seconds, control steps, plate-steps (IBPM solver sub-steps x plates; 0 for the
linear plant, which has no solver), the curve (iteration, training wall, steps,
held-out mean reward), the machine (cores, thread settings, load average at start and
end, nice value), the seed and the method's name. There is no resume: a run killed
midway is started again in a fresh ``--out``.

    python benchmarks/time_to_controller.py --out lab/runs/ttc_ppo_baseline_s1/
    python benchmarks/time_to_controller.py --stage configs/quarter_single_fast.json \\
        --probe-every 2 --out lab/runs/ttc_fast_s1/   # its warm_start stage, then the rest
    python benchmarks/time_to_controller.py --smoke --out /tmp/ttc_smoke   # seconds
    python benchmarks/time_to_controller.py --table lab/runs/ttc_*/result.json

``--smoke`` shrinks everything (linear plant for training and probes, 2 environments x
10 steps, 2 held-out cases, one update epoch) so that tests can run the whole loop.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from gustctrl.bench.machine import machine_info
from gustctrl.errors import UsageError
from gustctrl.evaluation import Evaluator, PlantSpec, parse_cases
from gustctrl.rl.config import TrainConfig, load_config, warm_start_stage
from gustctrl.rl.ppo import CHECKPOINT_NAME, Trainer
from gustctrl.rl.training import train

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = ROOT / "configs" / "quarter_single_scratch.json"
BASELINES = ROOT / "controllers" / "baselines.json"
RESULT_NAME = "result.json"

#: What --smoke changes in every stage's configuration: seconds, not hours.
SMOKE_OVERRIDES = {"env.plant": "linear", "env.plant_kwargs": {"model": "fitted"},
                   "env.episode_steps": 10, "ppo.num_envs": 2, "ppo.update_epochs": 1,
                   "ppo.num_minibatches": 1, "network.d_model": 8, "network.n_layers": 1,
                   "network.n_heads": 1}
SMOKE_STEPS = 10


@dataclass
class Stage:
    """One training stage: a configuration and how many iterations (None: until done)."""

    config: TrainConfig
    source: str
    iterations: int | None


@dataclass
class Clock:
    """Wall time and this process's CPU time of the run, with the probes' share kept
    apart. On a shared machine the CPU time is the steadier figure: wall time also counts
    the time other processes held the cores."""

    start: float = field(default_factory=time.perf_counter)
    cpu_start: float = field(default_factory=time.process_time)
    probe_s: float = 0.0
    probe_cpu_s: float = 0.0

    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def train_s(self) -> float:
        return self.elapsed() - self.probe_s

    def train_cpu_s(self) -> float:
        return time.process_time() - self.cpu_start - self.probe_cpu_s

    def probing(self) -> _Probing:
        """A context that books its wall and CPU time to the probes."""
        return _Probing(self)


class _Probing:
    def __init__(self, clock: Clock) -> None:
        self.clock = clock

    def __enter__(self) -> None:
        self.t0, self.c0 = time.perf_counter(), time.process_time()

    def __exit__(self, *exc: Any) -> None:
        self.clock.probe_s += time.perf_counter() - self.t0
        self.clock.probe_cpu_s += time.process_time() - self.c0


def write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename, so that a reader
    (or a crash) never sees half a file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


def best_p_spec(pivot: str) -> dict[str, Any]:
    """The best-P controller of ``pivot`` in controllers/baselines.json."""
    entries = json.loads(BASELINES.read_text()).get(pivot)
    if not entries:
        raise UsageError(f"{BASELINES} has no baselines for pivot {pivot!r}")
    for entry in entries:
        if entry["label"].startswith("best P"):
            return dict(entry["spec"])
    raise UsageError(f"{BASELINES}: no 'best P' entry for pivot {pivot!r}")


def parse_stage(text: str, smoke: bool, seed: int | None) -> list[Stage]:
    """``CONFIG[:ITERATIONS]`` as its `Stage` (the config loaded, overrides applied); a
    config with a ``warm_start`` section is two, its warm-start stage
    (`gustctrl.rl.config.warm_start_stage`, fixed length) and then the run proper, as
    ``gustctrl train`` runs them."""
    path, sep, iters = text.rpartition(":") if text.rpartition(":")[2].isdigit() \
        else (text, "", "")
    if not Path(path).is_file():
        raise UsageError(f"--stage {text}: no such configuration file")
    overrides: dict[str, Any] = dict(SMOKE_OVERRIDES) if smoke else {}
    if seed is not None:
        overrides["seed"] = seed
    try:
        config = load_config(path, **overrides).validate()
    except (ValueError, TypeError, KeyError) as exc:
        raise UsageError(f"--stage {text}: {' '.join(str(exc).split())}") from None
    n = int(iters) if sep else None
    if n is not None and n < 1:
        raise UsageError(f"--stage {text}: ITERATIONS must be >= 1")
    if config.warm_start is None:
        return [Stage(config, path, n)]
    warm = warm_start_stage(config)
    return [Stage(warm, f"{path}#warm_start", warm.ppo.iterations),
            Stage(config.override(warm_start=None), path, n)]


def solver_substeps(trainer: Trainer) -> int | None:
    """Solver steps per control step of the trainer's plant (None: no flow solver)."""
    envs = getattr(trainer.collector, "envs", None)
    plants = getattr(envs, "plants", None)   # the batched IBPM vector environment
    if plants is not None:
        return getattr(plants, "substeps", None)
    try:
        plant = trainer.collector.env_attr("plant")[0]
    except (AttributeError, IndexError):
        return None
    return getattr(plant, "substeps", None) if type(plant).__name__.startswith("IBPM") \
        else None


class Benchmark:
    """The state of one time-to-controller run; `callback` is the training loop's hook."""

    def __init__(self, args: argparse.Namespace, stages: list[Stage]) -> None:
        self.args, self.stages = args, stages
        self.out = Path(args.out)
        self.clock = Clock()
        pivot = stages[-1].config.env.pivot
        self.eval_steps = SMOKE_STEPS if args.smoke else None
        eval_kind = "linear" if args.smoke else args.eval_plant
        eval_opts = {"model": "fitted"} if args.smoke and not args.eval_plant_opt else {}
        for item in args.eval_plant_opt:
            key, eq, value = item.partition("=")
            if not eq:
                raise UsageError(f"--eval-plant-opt expects KEY=VALUE, got {item!r}")
            eval_opts[key] = value
        self.cases = self._cases(args.cases, "--cases")
        self.fresh_cases = self._cases(args.fresh_cases, "--fresh-cases")
        names = {c.name for c in self.cases}
        if any(c.gusts.to_list() == h.gusts.to_list() for c in self.fresh_cases
               for h in self.cases) or names & {c.name for c in self.fresh_cases}:
            raise UsageError(f"--fresh-cases {args.fresh_cases} shares cases with --cases "
                             f"{args.cases}; the fresh set must be new")
        batch = max(1, min(args.eval_batch, len(self.cases)))
        self.evaluator = Evaluator(PlantSpec(eval_kind, pivot, eval_opts), n_workers=1,
                                   cache_dir=None if args.no_cache else _cache_dir(),
                                   progress=False, batch=batch)
        self.baseline_spec = best_p_spec(str(pivot))
        self.result: dict[str, Any] = {
            "benchmark": "time_to_controller", "method": args.method,
            "status": "starting", "seed": stages[-1].config.seed,
            "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
            "stages": [{"config": s.source, "name": s.config.name,
                        "iterations": s.iterations, "plant": s.config.env.plant,
                        "plant_kwargs": s.config.env.plant_kwargs,
                        "num_envs": s.config.ppo.num_envs} for s in stages],
            "held_out": {"cases": args.cases, "plant": self.evaluator.plant_config,
                         "batch": batch, "probe_every": args.probe_every},
            "machine": machine_info(),
            "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "curve": [],
        }
        self.stage_index = 0
        self.done_iterations = 0          # iterations of the stages already finished
        self.done_steps = 0
        self.done_plate_steps = 0
        self.rollout_s = self.update_s = 0.0
        self.reached: dict[str, Any] | None = None
        self.best: dict[str, Any] | None = None

    def _cases(self, text: str, option: str) -> list:
        try:
            return parse_cases(text)
        except (ValueError, TypeError, OSError) as exc:
            raise UsageError(f"{option} {text}: {' '.join(str(exc).split())}") from None

    # -- what is measured -----------------------------------------------------------
    def evaluate(self, controller: Any, cases: list) -> dict[str, Any]:
        res = self.evaluator.evaluate(controller, cases, n_steps=self.eval_steps)
        rewards = res.values("reward")
        return {"mean_reward": res.mean["reward"], "std_reward": res.std["reward"],
                "min_reward": float(rewards.min()), "cut_fraction": res.mean["cut"],
                "n_cases": len(cases), "n_simulated": res.n_simulated,
                "wall_s": res.wall_time}

    def baseline(self) -> float:
        """best P on the held-out set (cached after the first run) and the target."""
        base = self.evaluate(self.baseline_spec, self.cases)
        target = (base["mean_reward"] + self.args.margin if self.args.target is None
                  else self.args.target)
        self.result["baseline"] = {"controller": self.baseline_spec, **base}
        self.result["target"] = {"mean_reward": target, "margin": self.args.margin,
                                 "given": self.args.target is not None}
        self.clock = Clock()   # the run starts after the baseline (cached or not)
        return target

    def counts(self, trainer: Trainer) -> dict[str, Any]:
        substeps = solver_substeps(trainer)
        steps = trainer.global_step
        plate = steps * substeps if substeps else 0
        return {"iteration": self.done_iterations + trainer.iteration,
                "stage": self.stage_index, "stage_iteration": trainer.iteration,
                "control_steps": self.done_steps + steps,
                "plate_steps": self.done_plate_steps + plate,
                "train_wall_s": self.clock.train_s(), "probe_wall_s": self.clock.probe_s,
                "train_cpu_s": self.clock.train_cpu_s(), "probe_cpu_s": self.clock.probe_cpu_s,
                "loadavg_1min": os.getloadavg()[0], "rollout_s": self.rollout_s,
                "update_s": self.update_s}

    def probe(self, trainer: Trainer) -> dict[str, Any]:
        policy = trainer.out_dir / "policies" / f"iter_{trainer.iteration:05d}.pt"
        point = self.counts(trainer)
        with self.clock.probing():
            score = self.evaluate({"type": "policy", "checkpoint": str(policy)}, self.cases)
        # the probes' time up to and including this one: what knowing the score cost
        point.update(score, policy=str(policy), train_reward=trainer.curve[-1]["mean_reward"],
                     probe_wall_s=self.clock.probe_s, probe_cpu_s=self.clock.probe_cpu_s)
        self.result["curve"].append(point)
        if self.best is None or point["mean_reward"] > self.best["mean_reward"]:
            self.best = point
        print(f"[ttc] it {point['iteration']:4d} (stage {self.stage_index}) train "
              f"{point['train_wall_s']:7.1f} s (cpu {point['train_cpu_s']:7.1f} s)  probes "
              f"{self.clock.probe_s:6.1f} s  steps "
              f"{point['control_steps']:8d}  held-out {score['mean_reward']:8.2f} "
              f"(target {self.result['target']['mean_reward']:.2f})", flush=True)
        return point

    # -- the training loop's hook ---------------------------------------------------
    def callback(self, trainer: Trainer, row: dict[str, float]) -> bool:
        self.rollout_s += row["rollout_s"]
        self.update_s += row["update_s"]
        stage = self.stages[self.stage_index]
        last = self.stage_index == len(self.stages) - 1
        end_of_stage = stage.iterations is not None and trainer.iteration >= stage.iterations
        over = self.clock.elapsed() > 60.0 * self.args.max_minutes
        due = (last and trainer.iteration % self.args.probe_every == 0) or end_of_stage
        if not (due or over):
            return False
        point = self.probe(trainer)
        target = self.result["target"]["mean_reward"]
        if point["mean_reward"] >= target and self.reached is None:
            self.reached = point
        stop = self.reached is not None or over
        if self.reached is None and over:
            self.result["status"] = "cap"
        else:
            self.result["status"] = "reached" if self.reached else "running"
        self.write()
        return stop

    def end_stage(self, trainer: Trainer) -> None:
        substeps = solver_substeps(trainer)
        info = self.result["stages"][self.stage_index]
        info.update(ran_iterations=trainer.iteration, control_steps=trainer.global_step,
                    solver_substeps=substeps,
                    plate_steps=trainer.global_step * substeps if substeps else 0,
                    out=str(trainer.out_dir))
        self.done_iterations += trainer.iteration
        self.done_steps += trainer.global_step
        self.done_plate_steps += info["plate_steps"]
        self.stage_index += 1

    def finish(self) -> None:
        """The figures of the run, then the fresh-case check of the policy that reached
        (after the totals, so that its cost is in neither)."""
        point = self.reached
        keys = ("iteration", "control_steps", "plate_steps", "train_wall_s", "probe_wall_s",
                "train_cpu_s", "probe_cpu_s", "rollout_s", "update_s", "mean_reward")
        self.result["reached"] = None if point is None else {k: point[k] for k in keys}
        self.result["best_probe"] = None if self.best is None else \
            {k: self.best[k] for k in keys}
        self.result["totals"] = {"wall_s": self.clock.elapsed(),
                                 "train_wall_s": self.clock.train_s(),
                                 "probe_wall_s": self.clock.probe_s,
                                 "train_cpu_s": self.clock.train_cpu_s(),
                                 "probe_cpu_s": self.clock.probe_cpu_s,
                                 "rollout_s": self.rollout_s, "update_s": self.update_s}
        self.result["machine"]["loadavg_end"] = list(os.getloadavg())
        self.write()
        if point is not None:
            t0 = time.perf_counter()
            fresh = self.evaluate({"type": "policy", "checkpoint": point["policy"]},
                                  self.fresh_cases)
            fresh_p = self.evaluate(self.baseline_spec, self.fresh_cases)
            self.result["fresh"] = {"cases": self.args.fresh_cases, "policy": fresh,
                                    "baseline": fresh_p,
                                    "margin_over_baseline":
                                        fresh["mean_reward"] - fresh_p["mean_reward"],
                                    "wall_s": time.perf_counter() - t0}
        self.result["finished_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        self.write()

    def write(self) -> None:
        self.result["machine"]["loadavg_now"] = list(os.getloadavg())
        write_json_atomic(self.out / RESULT_NAME, self.result)

    # -- the run ----------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        self.out.mkdir(parents=True, exist_ok=True)
        target = self.baseline()
        self.result["status"] = "running"
        self.write()
        print(f"[ttc] {self.args.method}: best P {self.result['baseline']['mean_reward']:.2f} "
              f"on {self.args.cases}, target {target:.2f}", flush=True)
        previous: Path | None = None
        try:
            for i, stage in enumerate(self.stages):
                # the recipe's own ppo.iterations bounds an open stage (the cap stops
                # it sooner); a fixed stage longer than that gets room for it
                iterations = stage.iterations or stage.config.ppo.iterations
                config = stage.config if iterations <= stage.config.ppo.iterations else \
                    stage.config.override(**{"ppo.iterations": iterations})
                trainer = train(config, self.out / f"stage{i}", iterations=iterations,
                                from_checkpoint=previous, callback=self.callback)
                self.end_stage(trainer)
                previous = trainer.out_dir / CHECKPOINT_NAME
                if self.reached is not None or self.result["status"] == "cap":
                    break
            self.finish()
        except BaseException as exc:
            self.result["status"] = f"error: {type(exc).__name__}: {exc}"
            self.finish()
            raise
        finally:
            self.evaluator.close()
        return self.result


def _cache_dir() -> Path:
    from gustctrl import cache

    return cache.cache_dir("evaluation")


def table(paths: list[str]) -> str:
    """A Markdown table of the result files ``paths`` (what docs/plant.md quotes)."""
    rows = ["| method | seed | status | iteration | IBPM / linear control steps | plate-steps "
            "| training wall | training CPU | probes wall | held-out | fresh (P) | load |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for path in paths:
        d = json.loads(Path(path).read_text())
        # the probe that reached the target, else the best so far
        point = d.get("reached") or max(d["curve"], key=lambda p: p["mean_reward"],
                                        default={})
        if d.get("reached"):
            ibpm = sum(s.get("control_steps", 0) for s in d["stages"] if s["plant"] == "ibpm")
            linear = sum(s.get("control_steps", 0) for s in d["stages"]
                         if s["plant"] != "ibpm")
            steps = f"{ibpm:,} / {linear:,}"
        else:   # the stages' split is known only for finished stages: the total
            steps = f"{point.get('control_steps', 0):,} in all"
        fresh = d.get("fresh")
        fresh_text = "-" if not fresh else \
            f"{fresh['policy']['mean_reward']:.2f} ({fresh['baseline']['mean_reward']:.2f})"
        load = d["machine"]
        end = load.get("loadavg_end", load["loadavg_now"])
        loads = f"{load['loadavg_start'][0]:.1f}-{end[0]:.1f}"
        nice = f", nice {load['nice']}" if load.get("nice") else ""
        status = d["status"].split(":")[0]
        rows.append(
            f"| {d['method']} | {d['seed']} | {status} | {point.get('iteration', '-')} | "
            f"{steps} | {point.get('plate_steps', 0):,} | "
            f"{point.get('train_wall_s', 0) / 60:.1f} min | "
            f"{point.get('train_cpu_s', 0) / 60:.1f} min | "
            f"{point.get('probe_wall_s', 0) / 60:.1f} min | "
            f"{point.get('mean_reward', float('nan')):.2f} | {fresh_text} | {loads}{nice} |")
    return "\n".join(rows)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stage", action="append", default=None, metavar="CONFIG[:ITERATIONS]",
                   help=f"training stage (repeatable; default {DEFAULT_CONFIG.relative_to(ROOT)}"
                   " alone); each after the first starts from the one before")
    p.add_argument("--method", default=None, help="name of the method (default: the "
                   "stages' config names joined by '+')")
    p.add_argument("--seed", type=int, default=None, help="override every stage's seed")
    p.add_argument("--probe-every", type=int, default=5, metavar="K",
                   help="held-out probe every K iterations of the last stage (default 5)")
    p.add_argument("--cases", default="single-15", help="held-out case set (default single-15)")
    p.add_argument("--fresh-cases", default="single-30:15-29",
                   help="fresh case set for the policy that reached the target (default "
                   "single-30:15-29, disjoint from single-15)")
    p.add_argument("--margin", type=float, default=20.0,
                   help="target = best P on the held-out set + MARGIN (default 20)")
    p.add_argument("--target", type=float, default=None,
                   help="a given target mean reward instead of best P + margin")
    p.add_argument("--eval-plant", default="ibpm", help="plant of the probes (default ibpm)")
    p.add_argument("--eval-plant-opt", action="append", default=[], metavar="KEY=VALUE",
                   help="option of the probe plant (default none: float64)")
    p.add_argument("--eval-batch", type=int, default=15,
                   help="cases marched together per probe (default 15)")
    p.add_argument("--max-minutes", type=float, default=120.0,
                   help="stop after this much wall time (default 120)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--no-cache", action="store_true", help="do not use the evaluation cache")
    p.add_argument("--smoke", action="store_true",
                   help="tiny run on the linear plant (seconds), for tests")
    p.add_argument("--out", required=True, help="output folder (result.json, stage runs)")
    args = p.parse_args(argv)
    for name in ("probe_every", "eval_batch", "threads"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be >= 1")
    if not args.max_minutes > 0:
        raise UsageError("--max-minutes must be > 0")
    if args.smoke:
        args.cases = "single-15:0,1" if args.cases == "single-15" else args.cases
        if args.fresh_cases == "single-30:15-29":
            args.fresh_cases = "single-30:15,16"
    return args


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--table"]:
        print(table(argv[1:]))
        return 0
    try:
        args = parse_args(argv)
        torch.set_num_threads(args.threads)
        stages = [stage for s in (args.stage or [str(DEFAULT_CONFIG)])
                  for stage in parse_stage(s, args.smoke, args.seed)]
        args.method = args.method or "+".join(s.config.name for s in stages)
        out = Path(args.out)
        if out.exists() and (any(out.glob(f"stage*/{CHECKPOINT_NAME}"))
                             or (out / RESULT_NAME).exists()):
            raise UsageError(f"--out {out} already holds a run; this benchmark does not "
                             "resume, give a fresh folder")
        bench = Benchmark(args, stages)
    except UsageError as exc:
        print(f"time_to_controller: error: {exc}", file=sys.stderr)
        return 2
    result = bench.run()
    print(json.dumps({k: result.get(k) for k in
                      ("method", "status", "seed", "target", "reached", "totals", "fresh")},
                     indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
