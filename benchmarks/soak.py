"""Soak test of issue 40: a training SIGKILLed again and again, two evaluations on one cache.

A small linear-plant PPO run is started with ``gustctrl train CONFIG --out RUN --resume``
and killed with SIGKILL at a random moment (drawn from ``--seed``), ``--kills`` times: a
fifth of the kills fall in the process's start-up (up to 3 s after launch), a fifth in
the resume's set-up (up to 2 s after it took the run directory), the rest in training
(up to 2 s after the first new checkpoint of that life: mid-rollout, mid-update,
mid-checkpoint write). In each
of the first three lives one more ``gustctrl train`` on the same ``--out`` is started
while the first holds it, and must be refused (exit 2, the run-directory lock). The run is then
resumed to its end and compared with an uninterrupted run of the same configuration:
every tensor of the final checkpoint (policy, optimizer, RNG states) and every curve row
apart from its timings must be equal, bit for bit.

All the while two evaluation processes run the same case sets, round after round, on one
shared result cache (``gustctrl evaluate --cache C``): each round's controllers are new
to the cache the first time, so the two compute and lock the same entries at the same
time. At the end every cached result must equal the same evaluation with ``--no-cache``,
case by case.

    python benchmarks/soak.py                      # 20 kills, about 3 minutes on 2 cores
    python benchmarks/soak.py --kills 5 --json soak.json

``--ray`` also collects the rollouts on two local Ray actors and SIGKILLs an actor process
in the middle of a rollout in some lives (the run then stops with a rollout error or Ray
retries it; either way the next life resumes). Exit status 0 when there are no
differences, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import torch

CONFIG = {
    "name": "soak", "seed": 3,
    "env": {"plant": "linear", "pivot": "mid", "n_gusts": 1, "episode_steps": 30},
    "ppo": {"iterations": 400, "num_envs": 4, "update_epochs": 2, "num_minibatches": 2},
    "network": {"encoder": "mlp", "mlp_hidden": [32, 32]},
}
#: Controller groups of the evaluation rounds (round r runs group r mod 3).
GROUPS = [["p:kp=10", "p:kp=20", "pid:kp=20,ki=5,kd=0.1"],
          ["p:kp=5", "p:kp=30", "pid:kp=30,ki=2,kd=0.2"],
          ["p:kp=15", "p:kp=40", "pid:kp=10,ki=8,kd=0.05"]]
CASES = "single-60+three-20"
#: Lives in which a second process tries the run directory (each costs a start-up).
SECOND_PROCESS_LIVES = 3
#: Seconds between the evaluation rounds, so that they overlap the whole kill loop.
ROUND_PAUSE_S = 10.0
_TIMINGS = ("rollout_s", "update_s")


def _gustctrl() -> list[str]:
    script = Path(sys.executable).with_name("gustctrl")
    return [str(script)] if script.exists() else [sys.executable, "-m", "gustctrl.cli"]


def _env() -> dict[str, str]:
    return {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
            "OPENBLAS_NUM_THREADS": "1"}


def _iteration(run: Path) -> int | None:
    from gustctrl.rl.checkpoint import load_checkpoint

    path = run / "checkpoint.pt"
    return int(load_checkpoint(path)["iteration"]) if path.is_file() else None


def _descendants(pid: int) -> list[int]:
    """The processes below ``pid`` (children, their children...), from /proc."""
    parents: dict[int, list[int]] = {}
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                ppid = int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(proc.name))
    out, todo = [], [pid]
    while todo:
        for child in parents.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
    except OSError:
        return ""


def _ray_actor_pids(learner: int) -> list[int]:
    """The rollout actors of the Ray instance that the learner ``learner`` started (only
    this soak's own processes, never another user's)."""
    return [p for p in _descendants(learner)
            if "ray::" in _cmdline(p) and "RolloutWorker" in _cmdline(p)]


def _kill(pids: list[int]) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def soak_training(work: Path, kills: int, rng: np.random.Generator, ray: bool) -> dict:
    """The kill loop, then the resume to the end and the uninterrupted reference run."""
    config = dict(CONFIG)
    if ray:
        config = {**config, "ppo": {**config["ppo"], "vector": "ray", "iterations": 120},
                  "ray": {"address": "local", "actors": 2, "max_retries": 1}}
    cfg = work / "soak.json"
    cfg.write_text(json.dumps(config))
    run = work / "run"
    train = [*_gustctrl(), "train", str(cfg), "--out", str(run), "--resume", "--quiet"]
    lives, refused, actor_kills = [], 0, 0
    for k in range(kills):
        before = _iteration(run)
        proc = subprocess.Popen(train, env=_env(), stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        # when: in the start-up (before the lock), in the resume's set-up (after the lock,
        # before a new checkpoint), or in the middle of training (after the first new
        # checkpoint of this life: mid-rollout, mid-update, mid-checkpoint write)
        phase = str(rng.choice(["start-up", "set-up", "training"], p=[0.2, 0.2, 0.6]))
        delay = float(rng.uniform(0.3, 3.0) if phase == "start-up"
                      else rng.uniform(0.0, 2.0 if not ray else 10.0))
        # in the first lives, a second process on the run directory while this one holds
        # it, which must be refused (with --iterations 1: were it to get the directory, it
        # would add nothing the resumed run does not do); the kill delay counts from its end
        lock = run / ".gustctrl-run.lock"
        t0, second, held, trained = time.monotonic(), None, None, None
        stamp = _stamp(run)
        while proc.poll() is None:
            now = time.monotonic()
            if held is None and lock.is_file() and lock.read_text().strip() == str(proc.pid):
                if k < SECOND_PROCESS_LIVES:
                    second = subprocess.run([*train, "--iterations", "1"], env=_env(),
                                            capture_output=True, text=True)
                held = now = time.monotonic()
            if trained is None and held is not None and _stamp(run) != stamp:
                trained = now
            start = {"start-up": t0, "set-up": held, "training": trained}[phase]
            if start is not None and now - start >= delay:
                break
            if now - t0 > 300:
                raise RuntimeError(f"life {k + 1}: no {phase} phase reached in 300 s")
            time.sleep(0.02)
        if ray and k % 2 == 1 and proc.poll() is None:
            # an actor killed mid-rollout, then the learner a few seconds later
            actors = _ray_actor_pids(proc.pid)[:1]
            _kill(actors)
            actor_kills += len(actors)
            time.sleep(float(rng.uniform(1.0, 5.0)))
        below = _descendants(proc.pid)  # its Ray instance, if any: ended with it below
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            how = f"killed in {phase}"
        else:
            how = f"exited {proc.returncode}"
        if second is not None:
            refused += second.returncode == 2 and "in use by another process" in second.stderr
        if ray:  # what the killed learner's Ray instance left running
            _kill(below)
        lives.append({"phase": phase, "delay_s": round(delay, 2), "from": before,
                      "to": _iteration(run), "end": how, "second_process": None if second is None
                      else ("refused" if second.returncode == 2 else "not refused")})
        since = {"start-up": "launch", "set-up": "taking the lock",
                 "training": "its first checkpoint"}[phase]
        print(f"life {k + 1:2d}: {how:18s} {delay:5.2f} s after {since}, iteration {before} -> "
              f"{_iteration(run)}" + ("" if second is None else ", a second process "
                                      + ("refused" if second.returncode == 2 else
                                         f"NOT refused (exit {second.returncode})")),
              flush=True)
        if proc.returncode == 0:  # the run finished before all the kills were spent
            break
    final = subprocess.run(train, env=_env(), capture_output=True, text=True)
    if final.returncode != 0:
        raise RuntimeError(f"the final resume failed: {final.stderr.strip()[-500:]}")
    reference = work / "reference"
    ref_cfg = work / "reference.json"
    # With Ray the reference also collects on Ray actors: a Ray run equals a local one only
    # up to the rounding of the batched inference (docs/cluster.md), a killed one exactly.
    ref_cfg.write_text(json.dumps(config))
    done = subprocess.run([*_gustctrl(), "train", str(ref_cfg), "--out", str(reference),
                           "--quiet"], env=_env(), capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"the reference run failed: {done.stderr.strip()[-500:]}")
    leftovers = sorted(p.name for p in run.rglob(".*.tmp"))
    return {"lives": lives, "kills": sum(life["end"].startswith("killed") for life in lives),
            "second_process_refused": refused, "ray_actor_kills": actor_kills,
            "differences": _compare_runs(run, reference),
            "temporary_files_left": leftovers, "iterations": config["ppo"]["iterations"]}


def _stamp(run: Path) -> tuple[int, int] | None:
    """(inode, mtime) of the checkpoint: a new one means an iteration was saved."""
    try:
        st = (run / "checkpoint.pt").stat()
    except FileNotFoundError:
        return None
    return st.st_ino, st.st_mtime_ns


def _compare_runs(a: Path, b: Path) -> list[str]:
    from gustctrl.rl.checkpoint import load_checkpoint

    x, y = load_checkpoint(a / "checkpoint.pt"), load_checkpoint(b / "checkpoint.pt")
    diffs = []
    for key in ("iteration", "global_step"):
        if x[key] != y[key]:
            diffs.append(f"{key}: {x[key]} != {y[key]}")
    diffs += _tensor_diffs("policy_state", x["policy_state"], y["policy_state"])
    diffs += _tensor_diffs("optimizer_state", x["optimizer_state"], y["optimizer_state"])
    diffs += _tensor_diffs("rng", {k: v for k, v in x["rng"].items() if k != "python"},
                           {k: v for k, v in y["rng"].items() if k != "python"})
    if x["rng"]["python"] != y["rng"]["python"]:
        diffs.append("rng.python differs")
    strip = [[{k: v for k, v in row.items() if k not in _TIMINGS} for row in c["curve"]]
             for c in (x, y)]
    for i, (r, s) in enumerate(zip(*strip, strict=False)):
        if json.dumps(r, sort_keys=True) != json.dumps(s, sort_keys=True):
            diffs.append(f"curve row {i} differs")
    if len(strip[0]) != len(strip[1]):
        diffs.append(f"curve lengths {len(strip[0])} != {len(strip[1])}")
    return diffs


def _tensor_diffs(prefix: str, a, b) -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{prefix}: keys differ"]
        return [d for k in a for d in _tensor_diffs(f"{prefix}.{k}", a[k], b[k])]
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        if len(a) != len(b):
            return [f"{prefix}: lengths differ"]
        return [d for i, (u, v) in enumerate(zip(a, b, strict=True))
                for d in _tensor_diffs(f"{prefix}[{i}]", u, v)]
    if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor):
        same = a.dtype == b.dtype and a.shape == b.shape and torch.equal(a, b)
        return [] if same else [f"{prefix}: tensors differ"]
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return [] if np.array_equal(a, b) else [f"{prefix}: arrays differ"]
    return [] if a == b else [f"{prefix}: {a!r} != {b!r}"]


def _evaluate(specs: list[str], cache: Path | None) -> dict[str, list[dict]]:
    cmd = [*_gustctrl(), "evaluate", "--plant", "linear", "--pivot", "mid", "--cases", CASES,
           "--workers", "1", "--no-progress", "--json"]
    cmd += ["--no-cache"] if cache is None else ["--cache", str(cache)]
    for spec in specs:
        cmd += ["-c", spec]
    done = subprocess.run(cmd, env=_env(), capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"evaluation failed: {done.stderr.strip()[-500:]}")
    body = json.loads(done.stdout)
    results = body if isinstance(body, list) else [body]
    return {r["controller_string"]: r["per_case"] for r in results}


def soak_evaluations(cache: Path, stop: threading.Event, min_rounds: int,
                     log: list[dict], who: str) -> None:
    r = 0
    while r < min_rounds or not stop.is_set():
        group = r % len(GROUPS)
        t0 = time.perf_counter()
        log.append({"who": who, "round": r, "group": group,
                    "results": _evaluate(GROUPS[group], cache),
                    "wall_s": time.perf_counter() - t0})
        r += 1
        stop.wait(ROUND_PAUSE_S)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kills", type=int, default=20, help="SIGKILLs of the training (20)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the kill moments")
    ap.add_argument("--rounds", type=int, default=3, help="evaluation rounds at least (3)")
    ap.add_argument("--ray", action="store_true", help="rollouts on Ray actors, killed too")
    ap.add_argument("--work", type=Path, default=None, help="scratch folder (default: temp)")
    ap.add_argument("--json", type=Path, default=None, help="also write the result here")
    args = ap.parse_args(argv)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="gustctrl-soak-") as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        cache = work / "cache"
        stop, log = threading.Event(), []
        evaluators = [threading.Thread(target=soak_evaluations,
                                       args=(cache, stop, args.rounds, log, f"eval{i}"))
                      for i in range(2)]
        errors: list[str] = []

        def guarded(thread_target):
            def run(*a):
                try:
                    thread_target(*a)
                except Exception as exc:  # reported in the result, not lost in a thread
                    errors.append(f"{type(exc).__name__}: {exc}")
            return run

        for t in evaluators:
            t._target = guarded(t._target)  # type: ignore[attr-defined]
            t.start()
        try:
            training = soak_training(work, args.kills, np.random.default_rng(args.seed),
                                     args.ray)
        finally:
            stop.set()
            for t in evaluators:
                t.join()
        reference = {g: _evaluate(GROUPS[g], None) for g in range(len(GROUPS))}
        eval_diffs = []
        for entry in log:
            for spec, per_case in entry["results"].items():
                want = reference[entry["group"]][spec]
                if json.dumps(per_case, sort_keys=True) != json.dumps(want, sort_keys=True):
                    eval_diffs.append(f"{entry['who']} round {entry['round']} {spec}")
    result = {
        "command": "python benchmarks/soak.py " + " ".join(argv if argv is not None
                                                          else sys.argv[1:]),
        "training": training,
        "evaluations": {"rounds": len(log), "cases": CASES,
                        "controllers_per_round": len(GROUPS[0]),
                        "differences_from_no_cache": eval_diffs, "errors": errors},
        "wall_s": round(time.perf_counter() - started, 1),
    }
    n_diff = len(training["differences"]) + len(eval_diffs) + len(errors)
    result["differences"] = n_diff
    t = training
    print(f"training: {t['kills']} SIGKILLs over {len(t['lives'])} lives, "
          f"{t['second_process_refused']} second processes refused, "
          f"{t['ray_actor_kills']} Ray actors killed; final checkpoint vs uninterrupted run: "
          f"{len(t['differences'])} differences {t['differences'][:5]}")
    print(f"evaluations: {len(log)} rounds of {CASES} x {len(GROUPS[0])} controllers by two "
          f"processes on one cache; vs --no-cache: {len(eval_diffs)} differences; "
          f"errors {errors}")
    print(f"total differences: {n_diff}; wall {result['wall_s']} s")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0 if n_diff == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
