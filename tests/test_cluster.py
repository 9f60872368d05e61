"""Ray: rollouts on actors equal the local run, actor faults, evaluation as Ray tasks, CLI.

One local Ray instance serves the whole module (starting one takes seconds). Ray is told
to use the loopback address, so none of its traffic leaves this machine.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time

# Read by Ray at import: bind its local instance to 127.0.0.1, not the node's address.
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
os.environ.setdefault("RAY_DEDUP_LOGS", "0")

import gymnasium as gym
import numpy as np
import pytest
import ray
import torch

from gustctrl.cli import main
from gustctrl.cluster import ClusterError, RayRunner, connect
from gustctrl.envs.task import CRITIC_STATE_SIZE
from gustctrl.evaluation import Evaluator, PlantSpec
from gustctrl.rl import TrainConfig, load_checkpoint, train
from gustctrl.rl.config import RayConfig
from gustctrl.rl.distributed import RayRolloutCollector, RolloutError, RolloutWorker
from gustctrl.rl.ppo import LocalCollector, Trainer, collect_rollout, draw_noise
from gustctrl.rl.seeding import env_seeds

# every test here starts Ray actors or trains: the whole module is slow
pytestmark = pytest.mark.slow

torch.set_num_threads(1)

CONFIG = {
    "name": "ray", "seed": 5,
    "env": {"plant": "linear", "n_gusts": 1, "episode_steps": 20},
    "ppo": {"num_envs": 6, "iterations": 2, "update_epochs": 2, "num_minibatches": 2,
            "learning_rate": 1e-3},
}
RAY = {"ppo.vector": "ray", "ray.actors": 2}


def _cfg(**overrides) -> TrainConfig:
    return TrainConfig.from_dict(CONFIG).override(**overrides)


@pytest.fixture(scope="module", autouse=True)
def ray_instance():
    ray.init(num_cpus=2, include_dashboard=False, object_store_memory=int(2e8),
             log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def _params(trainer) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in trainer.policy.state_dict().items()}


def _assert_equal(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


def _policy(cfg: TrainConfig, tmp_path):
    """The initial policy of a run of ``cfg`` (nothing is written)."""
    trainer = Trainer(cfg, tmp_path / "unused")
    trainer.close()
    return trainer.policy


def _gusts(collector) -> list:
    return [g.to_list() for g in collector.env_attr("gusts")]


# -- the same run as the local vector env ----------------------------------------------------
def test_noise_drawn_ahead_equals_the_generator_draws(tmp_path):
    envs = LocalCollector(_cfg().env, 3)
    policy = _policy(_cfg(), tmp_path)
    seeds = [1, 2, 3]
    a = collect_rollout(envs.envs, policy, 8, seeds, torch.Generator().manual_seed(4))
    b = collect_rollout(envs.envs, policy, 8, seeds,
                        noise=draw_noise(torch.Generator().manual_seed(4), 8, 3))
    envs.close()
    for name in ("obs", "actions", "logprobs", "values", "rewards", "next_value"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name


def test_ray_training_equals_local_training(tmp_path):
    """Same seed and config: the same gusts per env and (to rounding) the same parameters.

    Seeds, gusts and action noise per env are identical by construction and checked
    exactly. The parameters are compared to 1e-5 relative: an actor evaluates the policy
    on its block of envs (3 here), the local run on all 6 at once, and CPU matrix kernels
    may round differently for another batch size (differences of ~1e-9 in the actions,
    which the plant and two updates carry to ~1e-7 in the weights). Runs with the same
    blocks are equal bit for bit (`test_a_killed_actor_is_replaced...`).
    """
    local = Trainer(_cfg(), tmp_path / "local")
    local.train()
    remote = Trainer(_cfg(**RAY), tmp_path / "ray")
    assert len(set(remote.collector.pids())) == 2
    remote.train()
    assert _gusts(local.collector) == _gusts(remote.collector)  # the last iteration's
    assert local.plant_meta == remote.plant_meta
    for key, value in _params(local).items():
        torch.testing.assert_close(_params(remote)[key], value, rtol=1e-5, atol=1e-6, msg=key)
    for a, b in zip(local.curve, remote.curve, strict=True):
        assert a["env_steps"] == b["env_steps"] and a["finished"] == b["finished"]
        assert a["mean_reward"] == pytest.approx(b["mean_reward"], rel=1e-6)
    local.close()
    remote.close()


def test_one_rollout_on_uneven_blocks_matches_the_local_one(tmp_path):
    cfg = _cfg(**{"ppo.num_envs": 5})
    seeds = env_seeds(cfg.seed, "rollout", 0, 5)
    policy = _policy(cfg, tmp_path)
    local = LocalCollector(cfg.env, 5)
    remote = RayRolloutCollector(cfg.env, 5, RayConfig(actors=2))
    assert [len(b) for b in remote.blocks] == [3, 2]
    a = local.collect(policy, 20, seeds, torch.Generator().manual_seed(9))
    b = remote.collect(policy, 20, seeds, torch.Generator().manual_seed(9))
    assert _gusts(local) == _gusts(remote)
    assert torch.equal(a.obs[0], b.obs[0])                  # the resets: exactly equal
    assert torch.equal(a.valid, b.valid)
    torch.testing.assert_close(a.actions, b.actions, rtol=0, atol=1e-6)
    torch.testing.assert_close(a.rewards, b.rewards, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(a.episode_returns, b.episode_returns, rtol=1e-5)
    # per-step critic states join along the env axis like the observations
    assert b.critic_states.shape == a.critic_states.shape == (20, 5, CRITIC_STATE_SIZE)
    torch.testing.assert_close(a.critic_states, b.critic_states, rtol=0, atol=1e-6)
    local.close()
    remote.close()


# -- faults ----------------------------------------------------------------------------------
def _kill_during(trainer, iteration: int, slot: int = 0) -> list[int]:
    """SIGKILL actor ``slot``'s process right after it is sent its segment of ``iteration``."""
    collector = trainer.collector
    submit = collector._submit
    killed: list[int] = []

    def submit_then_kill(s, *args):
        if s != slot or trainer.iteration != iteration or killed:
            return submit(s, *args)
        # The pid first: the actor answers calls in order, so after the segment it would be
        # too late to kill it during the collection.
        pid = ray.get(collector.actors[s].pid.remote())
        ref = submit(s, *args)
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)
        return ref

    collector._submit = submit_then_kill
    return killed


def test_a_killed_actor_is_replaced_and_its_segment_collected_again(tmp_path):
    clean = Trainer(_cfg(**RAY), tmp_path / "clean")
    clean.train()
    clean.close()                   # its actors hold the two CPUs of the Ray instance
    faulty = Trainer(_cfg(**RAY), tmp_path / "faulty")
    before = faulty.collector.pids()
    killed = _kill_during(faulty, iteration=1)
    faulty.train()
    assert killed == [before[0]]
    assert faulty.collector.restarts == 1
    after = faulty.collector.pids()
    assert after[0] != before[0] and after[1] == before[1]
    _assert_equal(_params(clean), _params(faulty))          # same blocks: bit for bit
    assert [r["env_steps"] for r in faulty.curve] == [r["env_steps"] for r in clean.curve]
    faulty.close()


def test_an_actor_that_keeps_dying_stops_the_run_at_its_checkpoint(tmp_path):
    cfg = _cfg(**RAY, **{"ray.max_retries": 0})
    full = train(cfg, tmp_path / "full")
    trainer = Trainer(cfg, tmp_path / "run")
    _kill_during(trainer, iteration=1, slot=1)
    with pytest.raises(RolloutError, match=r"envs 3-5 failed 1 times"):
        trainer.train()
    trainer.close()
    assert load_checkpoint(tmp_path / "run" / "checkpoint.pt")["iteration"] == 1
    resumed = train(None, tmp_path / "run", resume=True)    # on Ray again, as saved
    assert resumed.iteration == 2
    _assert_equal(_params(full), _params(resumed))


def test_a_segment_past_its_timeout_counts_as_lost(tmp_path):
    cfg = _cfg()
    # No retry: a replacement is what the kill test covers, and it would cost an actor start.
    collector = RayRolloutCollector(cfg.env, 6, RayConfig(actors=2, timeout_s=1e-3,
                                                          max_retries=0))
    policy = _policy(cfg, tmp_path)
    with pytest.raises(RolloutError, match=r"failed 1 times .* within ray\.timeout_s"):
        collector.collect(policy, 20, list(range(6)), torch.Generator().manual_seed(0))
    collector.close()


def test_the_worker_runs_without_ray(tmp_path):
    cfg = _cfg()
    worker = RolloutWorker(cfg.env, 2)
    policy = _policy(cfg, tmp_path)
    noise = draw_noise(torch.Generator().manual_seed(1), 20, 2)
    seg = worker.collect(policy.spec(), policy.state_dict(), 20, [7, 8], noise.numpy())
    envs = LocalCollector(cfg.env, 2)
    ref = collect_rollout(envs.envs, policy, 20, [7, 8], noise=noise)
    assert np.array_equal(seg["actions"], ref.actions.numpy())
    worker.close()
    envs.close()


# -- configuration ---------------------------------------------------------------------------
def test_ray_config_blocks_and_errors():
    assert [list(b) for b in RayConfig(actors=3).blocks(7)] == [[0, 1, 2], [3, 4], [5, 6]]
    assert [len(b) for b in RayConfig(actors=2, envs_per_actor=12).blocks(24)] == [12, 12]
    with pytest.raises(ValueError, match="envs_per_actor"):
        _cfg(**RAY, **{"ray.envs_per_actor": 2})
    with pytest.raises(ValueError, match="must not exceed"):
        _cfg(**{"ppo.vector": "ray", "ray.actors": 7})
    with pytest.raises(ValueError, match=r"ray\.vector"):
        _cfg(**{"ray.vector": "ray"})
    with pytest.raises(ValueError, match=r"ppo\.vector must be one of"):
        _cfg(**{"ppo.vector": "cluster"})
    for mode in (None, "batched", "sync", "async", "ray"):
        assert _cfg(**{"ppo.vector": mode}).ppo.vector == mode
    assert RayConfig().vector is None and _cfg(**{"ray.vector": "batched"}).ray.vector


def test_an_actor_picks_its_vector_env_as_a_local_run_does():
    from gustctrl.envs.vector import GustLiftVectorEnv
    from gustctrl.flow import Grid
    from gustctrl.rl.config import EnvConfig

    coarse = {"grid": Grid((-1.395, 2.175), (-0.885, 0.885), 0.03)}  # as tests/test_batched
    ibpm = RolloutWorker(EnvConfig(plant="ibpm", plant_kwargs=coarse, episode_steps=3), 2)
    assert isinstance(ibpm.envs, GustLiftVectorEnv)
    linear = RolloutWorker(EnvConfig(plant="linear", episode_steps=3), 2)
    assert isinstance(linear.envs, gym.vector.SyncVectorEnv)
    for worker in (ibpm, linear):
        worker.envs.close()


# -- evaluation as Ray tasks -----------------------------------------------------------------
def test_evaluation_on_ray_equals_the_pool_and_shares_its_cache(tmp_path):
    specs, cases = ["p:kp=40", "none"], "single-15:0,1,2"
    with Evaluator(PlantSpec("linear", "mid"), n_workers=1, progress=False) as ev:
        here = ev.evaluate_many(specs, cases)
    with Evaluator(PlantSpec("linear", "mid"), cache_dir=tmp_path, progress=False,
                   runner=RayRunner("local")) as ev:
        first = ev.evaluate_many(specs, cases)
        again = ev.evaluate_many(specs, cases)
    assert [r.per_case for r in first] == [r.per_case for r in here]
    assert [r.n_simulated for r in first] == [3, 3] and [r.n_simulated for r in again] == [0, 0]
    assert len(list(tmp_path.rglob("*.json"))) == 6
    # The process pool finds what the Ray run cached.
    with Evaluator(PlantSpec("linear", "mid"), cache_dir=tmp_path, progress=False) as ev:
        assert [r.n_simulated for r in ev.evaluate_many(specs, cases)] == [0, 0]


def test_evaluate_sweep_and_compare_cli_with_ray(tmp_path, capsys):
    common = ["--cache", str(tmp_path / "cache"), "--no-progress"]
    assert main(["evaluate", "-c", "p:kp=40", "--cases", "single-15:0,1", "--json",
                 "--no-cache", "--no-progress", "--plant", "linear"]) == 0
    local = json.loads(capsys.readouterr().out)
    assert main(["evaluate", "-c", "p:kp=40", "--cases", "single-15:0,1", "--json",
                 "--ray", "local", *common, "--plant", "linear"]) == 0
    remote = json.loads(capsys.readouterr().out)
    assert remote["per_case"] == local["per_case"]
    assert main(["sweep", "kp", "--values", "0,40", "--cases", "single-15:0", "--json",
                 "--ray", "local", *common, "--plant", "linear"]) == 0
    sweep = json.loads(capsys.readouterr().out)
    assert sweep["mid"]["per_value"][1]["per_case"][0] == local["per_case"][0]
    runs = {}
    for flag in ([], ["--ray", "local"]):
        out = tmp_path / ("ray" if flag else "here")
        assert main(["compare", "none", "p:kp=40", "p:kp=2@quarter", "--case",
                     "single-15:0+three-45:0", "--out", str(out), "--json", "--no-progress",
                     *flag, "--plant", "linear"]) == 0
        runs[bool(flag)] = json.loads(capsys.readouterr().out.split("\n", 2)[-1])["runs"]
    assert runs[True] == runs[False]
    assert [r["label"] for r in runs[True]][:3] == ["no control", "P (Kp=40)",
                                                    "P (Kp=2) @quarter"]


# -- train CLI -------------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_train_cli_with_ray_and_resume_locally(tmp_path, capsys):
    cfg_path = tmp_path / "cfg.json"
    cfg_path.write_text(_cfg(**{"ppo.iterations": 2}).to_json())
    out = tmp_path / "run"
    assert main(["train", str(cfg_path), "--out", str(out), "--iterations", "1", "--quiet",
                 "--ray", "local"]) == 0
    saved = load_checkpoint(out / "checkpoint.pt")["config"]
    assert saved["ppo"]["vector"] == "ray" and saved["ray"]["address"] == "local"
    # The same config file (vector absent: sync on the linear plant) resumes the Ray run,
    # locally.
    assert main(["train", str(cfg_path), "--out", str(out), "--resume", "--quiet"]) == 0
    assert load_checkpoint(out / "checkpoint.pt")["config"]["ppo"]["vector"] is None
    local = train(_cfg(), tmp_path / "local")
    resumed = load_checkpoint(out / "checkpoint.pt")["policy_state"]
    for key, value in _params(local).items():
        torch.testing.assert_close(resumed[key], value, rtol=1e-5, atol=1e-6, msg=key)
    # ... and back on Ray without the config file.
    assert main(["train", "--resume", "--out", str(out), "--iterations", "3", "--quiet",
                 "--ray", "local"]) == 0
    state = load_checkpoint(out / "checkpoint.pt")
    assert state["iteration"] == 3 and state["config"]["ppo"]["vector"] == "ray"
    capsys.readouterr()


def test_nothing_but_the_ray_modules_imports_ray():
    code = ("import sys; import gustctrl.cli, gustctrl.rl, gustctrl.evaluation, "
            "gustctrl.cluster, gustctrl.rl.distributed; gustctrl.cli.build_parser(); "
            "print('ray' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "False"


def test_bad_ray_option_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    cfg_path = tmp_path / "cfg.json"
    cfg_path.write_text(_cfg().to_json())
    port = _free_port()
    for argv in (["train", str(cfg_path), "--out", str(tmp_path / "a")],
                 ["evaluate", "-c", "none", "--cases", "single-15:0", "--plant", "linear"],
                 ["compare", "none", "--out", str(tmp_path / "c"), "--plant", "linear"]):
        t0 = time.monotonic()
        assert main([*argv, "--ray", f"127.0.0.1:{port}"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and f"--ray 127.0.0.1:{port}" in err, err
        assert "no Ray cluster answers" in err and time.monotonic() - t0 < 10
        with pytest.raises(SystemExit) as bad:  # argparse's own one-line error
            main([*argv, "--ray", "not an address"])
        assert bad.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()[-1]
        assert "argument --ray: expected local, auto" in err and ": error: " in err, err
    assert not (tmp_path / "a").exists()
    monkeypatch.setitem(sys.modules, "ray", None)           # as if Ray were not installed
    assert main(["train", str(cfg_path), "--out", str(tmp_path / "b"), "--ray", "local"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--ray needs Ray" in err and "gustctrl[cluster]" in err
    with pytest.raises(ClusterError, match=r"ppo.vector = 'ray' needs Ray"):
        Trainer(_cfg(**RAY), tmp_path / "c")
    with pytest.raises(ClusterError, match="--ray needs Ray"):
        connect("local")
