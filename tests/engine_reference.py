"""Reference outputs of the closed-loop engine, for bit-for-bit regression tests.

`cases()` runs short, fixed scenarios through the public API only, so that the episode
loops above the plant (`gustctrl.simulate`, `gustctrl.envs.single.GustLiftEnv`, the `Evaluator`'s
execution paths, pretraining's expert episodes) can be merged into one engine without a
change in any number they give:

- `gustctrl.simulate` of P, PID and the shipped ONNX controllers on one case per pivot,
  on the linear plant (full episodes) and on a coarse-grid IBPM plant (15 steps);
  a run cut at the pitch limit; the per-step ``callback``;
- `GustLiftEnv` and `GustLiftVectorEnv` episodes with fixed actions (linear, coarse
  IBPM; the vector through an autoreset);
- `gustctrl.evaluate` per-case metrics on the linear plant, 1 and 2 workers, batch 1
  and 3;
- pretraining's expert episodes (`collect_expert_data`) on a single and on a vector
  environment of the linear plant.

Run as a script to (re)write ``tests/data/engine_reference.npz``; only do that on
purpose, from code whose outputs are the reference::

    OMP_NUM_THREADS=1 .venv/bin/python tests/engine_reference.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch
from solver_reference import COARSE, _digest, write

import gustctrl
from gustctrl.controllers import controller_from_spec
from gustctrl.envs.single import GustLiftEnv
from gustctrl.envs.vector import GustLiftVectorEnv
from gustctrl.gusts import GustSequence, sample_gusts
from gustctrl.plant.factory import make_plant

PATH = Path(__file__).resolve().parent / "data" / "engine_reference.npz"
ROOT = Path(__file__).resolve().parent.parent
IBPM_COARSE = {"grid": COARSE.to_dict()}
#: Learned controllers (shipped in controllers/registry.json, or retired with their ONNX
#: file to lab/retired/) and the pivot each was trained at.
ONNX = {"onnx_quarter_single": ("exported/ibpm_quarter_single.onnx", "quarter"),
        "onnx_mid_three_residual": (
            "lab/retired/ibpm_mid_three_residual/ibpm_mid_three_residual.onnx", "mid"),
        "onnx_linear_mid_single": ("exported/linear_mid_single.onnx", "mid")}
CLASSICAL = {"p": "p:kp=20", "pid": "pid:kp=20,ki=50,kd=0.5"}
_TRAJ = ("t", "cl", "cd", "alpha", "alpha_dot", "cl_ref", "commanded", "applied",
         "rewards", "cdp")
_METRICS = ("reward", "cl_norm", "action_norm", "iae", "ise", "peak_cl", "max_alpha",
            "saturated_fraction", "n_steps", "cut")


def _gusts(pivot: str, n: int = 1) -> GustSequence:
    return sample_gusts(n, np.random.default_rng(3 if pivot == "mid" else 5))


def _traj(traj) -> dict[str, np.ndarray]:
    out = {k: np.asarray(getattr(traj, k)) for k in _TRAJ}
    out["cut"] = np.array(traj.cut)
    return out


def _controller(name: str):
    if name in CLASSICAL:
        return controller_from_spec(CLASSICAL[name])
    return controller_from_spec({"type": "onnx", "path": str(ROOT / ONNX[name][0])})


def _simulate_cases() -> dict[str, dict[str, np.ndarray]]:
    out = {}
    for plant_kind, options, steps in (("linear", {}, None), ("ibpm", IBPM_COARSE, 15)):
        for pivot in ("mid", "quarter"):
            plant = make_plant(plant_kind, pivot, **options)
            names = list(CLASSICAL) + [k for k, (_, p) in ONNX.items() if p == pivot
                                       and (k.startswith("onnx_linear") == (plant_kind
                                                                            == "linear"))]
            for name in names:
                n_gusts = 3 if "three" in name else 1
                traj = gustctrl.simulate(plant, _controller(name), _gusts(pivot, n_gusts),
                                         n_steps=steps)
                out[f"simulate_{plant_kind}_{pivot}_{name}"] = _traj(traj)
    # a run cut at the pitch limit, and what the callback sees
    plant = make_plant("linear", "mid")
    seen = []
    traj = gustctrl.simulate(plant, controller_from_spec("p:kp=-400"), _gusts("mid"),
                             callback=lambda k, p, m: seen.append((k, m.t, m.cl, m.alpha)))
    out["simulate_linear_cut"] = {**_traj(traj), "callback": np.array(seen)}
    plant = make_plant("ibpm", "mid", **IBPM_COARSE)
    seen = []
    gustctrl.simulate(plant, controller_from_spec("p:kp=20"), _gusts("mid"), n_steps=5,
                      callback=lambda k, p, m: seen.append((k, m.t, m.cl, p.time)))
    out["simulate_ibpm_callback"] = {"callback": np.array(seen)}
    return out


def _env_cases() -> dict[str, dict[str, np.ndarray]]:
    out = {}
    actions = np.sin(0.7 * np.arange(12))[:, None].astype(np.float32)
    for kind, options in (("linear", {}), ("ibpm", IBPM_COARSE)):
        env = GustLiftEnv(pivot="quarter", plant=kind, plant_kwargs=options,
                          episode_steps=8)
        rows = {"obs": [], "reward": [], "terminated": [], "truncated": [],
                "critic_state": [], "applied": []}
        for seed in (0, 1):
            obs, info = env.reset(seed=seed)
            rows["obs"].append(obs)
            rows["critic_state"].append(info["critic_state"])
            for a in actions:
                obs, r, term, trunc, info = env.step(3.0 * a)
                rows["obs"].append(obs)
                rows["reward"].append(r)
                rows["terminated"].append(term)
                rows["truncated"].append(trunc)
                rows["critic_state"].append(info["critic_state"])
                rows["applied"].append((info["action"], info["commanded_action"], info["t"]))
                if term or trunc:
                    break
        out[f"env_{kind}"] = {k: np.array(v) for k, v in rows.items()}
    # the vector environment, through an autoreset (episodes of 4 steps, 6 steps taken)
    for kind, options in (("linear", {}), ("ibpm", IBPM_COARSE)):
        venv = GustLiftVectorEnv(3, pivot="mid", plant=kind, plant_kwargs=options,
                                 episode_steps=4)
        obs, info = venv.reset(seed=[2, 5, 7])
        rows = {"obs": [obs], "reward": [], "terminated": [], "truncated": [],
                "critic_state": [info["critic_state"]]}
        for k in range(6):
            step = venv.step(np.array([[actions[k, 0]], [-actions[k, 0]], [0.5]]) * 2.0)
            for name, value in zip(("obs", "reward", "terminated", "truncated"), step[:4],
                                   strict=True):
                rows[name].append(value)
            rows["critic_state"].append(step[4]["critic_state"])
        out[f"vector_env_{kind}"] = {k: np.array(v) for k, v in rows.items()}
    return out


def _evaluate_cases() -> dict[str, dict[str, np.ndarray]]:
    out = {}
    cases = "single-15"
    for workers in (1, 2):
        for batch in (1, 3):
            for spec in ("p:kp=20", "pid:kp=20,ki=50,kd=0.5"):
                res = gustctrl.evaluate(spec, cases, gustctrl.PlantSpec("linear", "quarter"),
                                        n_workers=workers, batch=batch, progress=False)
                name = spec.split(":")[0]
                out[f"evaluate_w{workers}_b{batch}_{name}"] = {
                    k: res.values(k) for k in _METRICS}
    # the process pool itself (evaluate keeps short work in this process)
    with gustctrl.Evaluator(gustctrl.PlantSpec("linear", "mid"), n_workers=2,
                            progress=False, min_pool_work=0.0) as ev:
        res = ev.evaluate("p:kp=20", "single-15")
    out["evaluate_pool_p"] = {k: res.values(k) for k in _METRICS}
    return out


def _pretrain_cases() -> dict[str, dict[str, np.ndarray]]:
    from gustctrl.rl.config import EnvConfig
    from gustctrl.rl.pretrain import collect_expert_data
    from gustctrl.rl.rollout import make_vector_env

    out = {}
    cfg = EnvConfig(plant="linear", pivot="mid", episode_steps=40)
    expert = controller_from_spec("pid:kp=20,ki=50,kd=0.5")
    for name, env in (("single", cfg.make()),
                      ("vector", make_vector_env(cfg, 2, mode="batched"))):
        data = collect_expert_data(env, expert, [3, 8, 9])
        # the windows repeat each observation `window` times: their newest rows and a
        # digest of the whole keep the file small
        out[f"pretrain_{name}"] = {"obs_newest": data.obs[:, -1],
                                   "obs_digest": np.array(_digest(data.obs)),
                                   **{k: getattr(data, k) for k in (
                                       "actions", "returns", "episode_rewards",
                                       "episode_cut", "critic_states")}}
    return out


def cases() -> dict[str, dict[str, np.ndarray]]:
    """Every case by name: its arrays by name."""
    torch.set_num_threads(1)
    return {**_simulate_cases(), **_env_cases(), **_evaluate_cases(), **_pretrain_cases()}


if __name__ == "__main__":
    sys.exit(write(PATH, cases))
