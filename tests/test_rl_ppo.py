"""Tests of PPO: GAE with NEXT_STEP autoreset, rollouts, learning, checkpoints and resume."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from gustctrl.rl import (
    CheckpointError,
    TrainConfig,
    load_checkpoint,
    load_config,
    load_policy,
    train,
)
from gustctrl.rl.checkpoint import save_checkpoint
from gustctrl.rl.ppo import Trainer, collect_rollout, compute_gae, make_vector_env
from gustctrl.rl.pretrain import evaluate_policy

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]

SMALL = {
    "name": "small", "seed": 3,
    "env": {"plant": "linear", "n_gusts": 1, "episode_steps": 20},
    "ppo": {"num_envs": 3, "iterations": 4, "update_epochs": 2, "num_minibatches": 2,
            "learning_rate": 1e-3},
}


def _small(**overrides) -> TrainConfig:
    return TrainConfig.from_dict(SMALL).override(**overrides)


def _params(trainer_or_policy) -> dict[str, torch.Tensor]:
    policy = getattr(trainer_or_policy, "policy", trainer_or_policy)
    return {k: v.clone() for k, v in policy.state_dict().items()}


def _assert_same_params(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


# -- GAE ------------------------------------------------------------------------------
def test_gae_bootstraps_truncation_not_termination_and_drops_autoreset_steps():
    g, lam = 0.9, 0.8
    gl = g * lam
    # one env, 8 steps: episode A = 0..2 (truncated at 2), 3 = autoreset,
    # B = 4..5 (terminated at 5), 6 = autoreset, C = 7 (still running at the end).
    r = torch.tensor([1.0, 2.0, 3.0, 0.0, 4.0, 5.0, 0.0, 6.0])[:, None]
    v = torch.tensor([0.5, 0.4, 0.3, 7.0, 0.2, 0.1, 9.0, 0.6])[:, None]
    term = torch.zeros(8, 1, dtype=torch.bool)
    trunc = torch.zeros(8, 1, dtype=torch.bool)
    trunc[2], term[5] = True, True
    valid = torch.ones(8, 1, dtype=torch.bool)
    valid[3], valid[6] = False, False
    next_value = torch.tensor([11.0])
    adv, ret = compute_gae(r, v, term, trunc, valid, next_value, g, lam)
    V = v[:, 0].tolist()
    d0 = 1 + g * V[1] - V[0]
    d1 = 2 + g * V[2] - V[1]
    d2 = 3 + g * V[3] - V[2]          # V[3]: value of A's last observation (bootstrap)
    d4 = 4 + g * V[5] - V[4]
    d5 = 5 - V[5]                     # terminated: no bootstrap
    d7 = 6 + g * 11.0 - V[7]          # end of rollout: bootstrap with next_value
    expected = [d0 + gl * d1 + gl**2 * d2, d1 + gl * d2, d2, 0.0, d4 + gl * d5, d5, 0.0, d7]
    np.testing.assert_allclose(adv[:, 0].numpy(), expected, rtol=1e-6)
    np.testing.assert_allclose(ret.numpy(), (adv + v).numpy())


def test_rollout_marks_autoreset_steps_and_records_first_episodes():
    cfg = _small()
    envs = make_vector_env(cfg.env, 2)
    torch.manual_seed(0)
    from gustctrl.rl.networks import ActorCritic

    policy = ActorCritic(20, 12, cfg.network)
    ro = collect_rollout(envs, policy, 45, [5, 6])
    envs.close()
    # 20-step episodes: step 20 and 41 are autoreset steps.
    assert not ro.valid[20].any() and not ro.valid[41].any()
    assert ro.valid.sum() == 2 * 43
    assert (ro.rewards[20] == 0).all()
    assert ro.truncated[19].all() and not ro.terminated.any()
    np.testing.assert_allclose(ro.episode_returns, ro.rewards[:20].sum(0).numpy(), rtol=1e-5)
    # The autoreset step is given the finished episode's last window, the next one a fresh one.
    assert not torch.all(ro.obs[20] == ro.obs[20][:, :1])
    assert torch.all(ro.obs[21] == ro.obs[21][:, :1])


def test_rollout_with_pitch_limit_cut():
    cfg = _small()
    envs = make_vector_env(cfg.env, 2)
    from gustctrl.rl.networks import ActorCritic

    policy = ActorCritic(20, 12, cfg.network)
    with torch.no_grad():                      # a policy that always commands +10
        policy.actor_mean[-1].bias.fill_(5.0)
        policy.actor_logstd.fill_(-10.0)
    envs_steps = 40
    ro = collect_rollout(envs, policy, envs_steps, [1, 2])
    envs.close()
    cut_at = ro.terminated[:, 0].nonzero()[0, 0].item()
    assert cut_at < 19 and ro.episode_cut.all()
    assert not ro.valid[cut_at + 1, 0] and ro.valid[cut_at + 2, 0]
    assert ro.rewards[cut_at, 0] < -99
    np.testing.assert_allclose(ro.episode_returns[0], ro.rewards[: cut_at + 1, 0].sum().item(),
                               rtol=1e-5)


# -- learning ---------------------------------------------------------------------------
@pytest.mark.slow
def test_short_ppo_run_improves_on_its_starting_policy(tmp_path):
    cfg = TrainConfig.from_dict({
        "seed": 1,
        "ppo": {"num_envs": 8, "iterations": 10, "update_epochs": 8, "num_minibatches": 4,
                "learning_rate": 3e-3, "clip_coef": 0.2},
    })
    trainer = Trainer(cfg, tmp_path)
    env = cfg.env.make()
    seeds = list(range(100, 108))
    before = evaluate_policy(trainer.policy, env, seeds).mean()
    trainer.train()
    trainer.close()
    after = evaluate_policy(trainer.policy, env, seeds).mean()
    curve = [row["mean_reward"] for row in trainer.curve]
    assert np.mean(curve[-3:]) > curve[0] + 0.5 * abs(curve[0])
    assert after > before + 1000, (before, after)


# -- checkpoints and resume ----------------------------------------------------------------
@pytest.mark.slow
def test_resume_continues_exactly(tmp_path):
    full = train(_small(), tmp_path / "full")
    part = train(_small(), tmp_path / "part", iterations=2)
    assert part.iteration == 2
    # A fresh process would start with other global RNG states; disturb them.
    torch.rand(5)
    resumed = train(None, tmp_path / "part", resume=True, iterations=4)
    _assert_same_params(_params(full), _params(resumed))
    a = load_checkpoint(tmp_path / "full" / "checkpoint.pt")
    b = load_checkpoint(tmp_path / "part" / "checkpoint.pt")
    drop = ("rollout_s", "update_s")
    strip = [{k: v for k, v in row.items() if k not in drop} for row in a["curve"]]
    assert strip == [{k: v for k, v in row.items() if k not in drop} for row in b["curve"]]
    torch.testing.assert_close(a["optimizer_state"]["state"], b["optimizer_state"]["state"])
    assert len(list((tmp_path / "part" / "policies").glob("iter_*.pt"))) == 4
    assert (tmp_path / "part" / "learning_curve.png").is_file()


def test_old_policies_are_pruned_but_milestones_kept(tmp_path, monkeypatch):
    monkeypatch.setattr(Trainer, "keep_policies", 2)
    monkeypatch.setattr(Trainer, "milestone_every", 3)
    trainer = train(_small(**{"ppo.iterations": 7}), tmp_path / "run")
    kept = sorted(p.name for p in (tmp_path / "run" / "policies").glob("iter_*.pt"))
    assert trainer.iteration == 7
    assert kept == ["iter_00003.pt", "iter_00006.pt", "iter_00007.pt"]


@pytest.mark.slow
def test_kill_and_resume_equals_uninterrupted(tmp_path):
    cfg = _small(**{"ppo.iterations": 1000})
    cfg_path = tmp_path / "cfg.json"
    cfg_path.write_text(cfg.to_json())
    out = tmp_path / "killed"
    code = ("import sys; from gustctrl.cli import main; "
            f"sys.exit(main(['train', {str(cfg_path)!r}, '--out', {str(out)!r}, '--quiet']))")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=REPO, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    ckpt = out / "checkpoint.pt"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            if ckpt.is_file() and load_checkpoint(ckpt)["iteration"] >= 2:
                break
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.05)
        else:
            pytest.fail("the training process made no checkpoint in time")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    done = load_checkpoint(ckpt)["iteration"]          # whatever the kill left: a whole file
    resumed = train(None, out, resume=True, iterations=done + 2)
    full = train(cfg, tmp_path / "full", iterations=done + 2)
    _assert_same_params(_params(full), _params(resumed))


def test_corrupt_or_truncated_checkpoint_is_refused(tmp_path):
    trainer = train(_small(), tmp_path / "run", iterations=1)
    path = tmp_path / "run" / "checkpoint.pt"
    data = path.read_bytes()
    (tmp_path / "trunc.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_checkpoint(tmp_path / "trunc.pt")
    flipped = bytearray(data)
    flipped[-100] ^= 0xFF
    (tmp_path / "flip.pt").write_bytes(bytes(flipped))
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_checkpoint(tmp_path / "flip.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="not a gustctrl checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")
    path.write_bytes(data[:-10])
    with pytest.raises(CheckpointError, match="truncated"):
        train(None, tmp_path / "run", resume=True)
    # The good file loads, and its policy acts like the trainer's.
    path.write_bytes(data)
    x = torch.randn(3, 20, 12)
    torch.testing.assert_close(load_policy(path)(x), trainer.policy(x))


def test_save_is_atomic_when_serialisation_fails(tmp_path):
    path = tmp_path / "c.pt"
    good = {"format": 1, "policy_spec": {}, "policy_state": {}}
    save_checkpoint(path, good)
    before = path.read_bytes()
    with pytest.raises(Exception):  # noqa: B017 - any pickling error
        save_checkpoint(path, {**good, "bad": lambda: 0})
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["c.pt"]


def test_new_run_refuses_existing_directory_and_config_mismatch_on_resume(tmp_path):
    train(_small(), tmp_path / "run", iterations=1)
    with pytest.raises(FileExistsError, match="already holds a run"):
        train(_small(), tmp_path / "run")
    with pytest.raises(ValueError, match=r"ppo.learning_rate"):
        train(_small(**{"ppo.learning_rate": 5e-4}), tmp_path / "run", resume=True)
    with pytest.raises(FileNotFoundError, match="nothing to resume"):
        train(None, tmp_path / "other", resume=True)


# -- configurations --------------------------------------------------------------------------
TABLE_II = {  # name: (clip, envs, epochs, gusts, pivot)
    "mid_single_scratch": (0.2, 24, 24, 1, "mid"),
    "mid_single_pretrain": (0.1, 24, 8, 1, "mid"),
    "mid_three_scratch": (0.2, 72, 72, 3, "mid"),
    "mid_three_pretrain": (0.1, 72, 8, 3, "mid"),
    "quarter_single_scratch": (0.2, 24, 24, 1, "quarter"),
    "quarter_three_transfer": (0.1, 72, 8, 3, "quarter"),
}


@pytest.mark.parametrize("name", sorted(TABLE_II))
def test_shipped_configs_match_table_ii(name):
    cfg = load_config(REPO / "configs" / f"{name}.json")
    clip, envs, epochs, gusts, pivot = TABLE_II[name]
    p = cfg.ppo
    assert (p.clip_coef, p.num_envs, p.update_epochs) == (clip, envs, epochs)
    assert (p.learning_rate, p.vf_coef, p.ent_coef, p.gamma, p.gae_lambda) == (
        1e-4, 0.5, 0.005, 0.99, 0.95)
    assert (cfg.env.n_gusts, cfg.env.pivot, cfg.env.window) == (gusts, pivot, 20)
    assert (cfg.pretrain is not None) == name.endswith("pretrain")
    assert (cfg.init.checkpoint is not None) == name.endswith("transfer")


def test_config_files_json_and_toml_and_errors(tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text('name = "t"\nseed = 4\n[env]\nplant = "linear"\npivot = "quarter"\n'
                    '[ppo]\nnum_envs = 2\n'
                    '[pretrain]\nexpert = "p:kp=2"\n')
    cfg = load_config(toml)
    assert (cfg.env.pivot, cfg.ppo.num_envs, cfg.pretrain.expert, cfg.seed) == (
        "quarter", 2, "p:kp=2", 4)
    js = tmp_path / "c.json"
    js.write_text(cfg.to_json())
    assert load_config(js) == cfg
    js.write_text(json.dumps({"ppo": {"num_env": 2}}))
    with pytest.raises(ValueError, match=r"ppo: unknown key\(s\) \['num_env'\]"):
        load_config(js)
    js.write_text(json.dumps({"ppo": {"gamma": 1.5}}))
    with pytest.raises(ValueError, match=r"ppo.gamma must lie in \[0.0, 1.0\]"):
        load_config(js)
    js.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_config(js)
    with pytest.raises(FileNotFoundError):
        load_config(tmp_path / "none.json")


def test_a_recipe_is_found_by_its_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)   # not next to configs/: the name alone must find it
    assert load_config("quarter_single_scratch") == load_config(
        REPO / "configs" / "quarter_single_scratch.json")
    assert load_config("quarter_single_scratch", seed=7).seed == 7
    with pytest.raises(FileNotFoundError, match="no recipe of that name"):
        load_config("no_such_recipe")
    # a path is a path: a missing file is not looked up among the recipes
    with pytest.raises(FileNotFoundError, match=r"does not exist$"):
        load_config("sub/quarter_single_scratch")


@pytest.mark.slow
def test_async_vector_training_equals_sync(tmp_path):
    sync = train(_small(**{"ppo.iterations": 2}), tmp_path / "sync")
    asyn = train(_small(**{"ppo.iterations": 2, "ppo.vector": "async"}), tmp_path / "async")
    _assert_same_params(_params(sync), _params(asyn))


# -- asymmetric critic and critic warm-up -----------------------------------------------
def test_rollout_records_the_critic_states_of_its_observations():
    from gustctrl.envs.task import critic_state
    from gustctrl.rl.networks import ActorCritic

    cfg = _small()
    envs = make_vector_env(cfg.env, 2)
    policy = ActorCritic(20, 12, cfg.network)
    ro = collect_rollout(envs, policy, 25, [5, 6])
    gusts = envs.get_attr("gusts")
    envs.close()
    # beside observation t of an episode its state of step t: the autoreset step (20)
    # has the finished episode's last one, then the second episode starts from step 0
    np.testing.assert_array_equal(ro.critic_states[23, 1].numpy(),
                                  critic_state(gusts[1], 2, 20, 0.03))
    assert ro.critic_states[7, 1, 0].item() == pytest.approx(7 / 20)
    assert ro.critic_states[20, 0, 0].item() == pytest.approx(1.0)
    assert ro.critic_states[21, 0, 0].item() == 0.0


def test_critic_warmup_moves_the_value_head_only(tmp_path):
    cfg = _small(**{"variants.critic_warmup": {"iterations": 2}, "ppo.iterations": 3,
                    "variants.critic": {"state": True}, "ppo.clip_vloss": False})
    trainer = Trainer(cfg, tmp_path / "run")
    before = _params(trainer)
    trainer.run_iteration()
    after = _params(trainer)
    moved = {k for k in before if not torch.equal(before[k], after[k])}
    assert moved and all(k.startswith("critic.") for k in moved), moved
    trainer.run_iteration()
    trainer.run_iteration()                         # past the warm-up: everything learns
    final = _params(trainer)
    assert not torch.equal(final["actor_mean.0.weight"], after["actor_mean.0.weight"])
    trainer.close()
    # the checkpoint rebuilds the asymmetric critic, and a resumed run carries on with it
    loaded = load_policy(load_checkpoint(tmp_path / "run" / "checkpoint.pt"))
    x, state = torch.randn(4, 20, 12), torch.rand(4, loaded.critic_state_size)
    torch.testing.assert_close(loaded.get_value(x, state), trainer.policy.get_value(x, state))
    resumed = Trainer.resume(tmp_path / "run")
    assert resumed.policy.critic_state_size == loaded.critic_state_size > 0
    resumed.close()


def test_transfer_to_a_critic_state_needs_a_new_value_head(tmp_path):
    src = Trainer(_small(), tmp_path / "src")
    src.run_iteration()
    src.close()
    ckpt = tmp_path / "src" / "checkpoint.pt"
    cfg = _small(**{"variants.critic": {"state": True}, "init.checkpoint": str(ckpt)})
    with pytest.raises(ValueError, match="keep_value_head"):
        Trainer.initial_policy(cfg, ckpt)
    policy, _ = Trainer.initial_policy(cfg.override(**{"init.keep_value_head": False}), ckpt)
    assert policy.variants.get("critic").state and policy.critic_state_size > 0
    x = torch.randn(3, 20, 12)
    torch.testing.assert_close(policy.action_mean(x), load_policy(load_checkpoint(ckpt))
                               .action_mean(x))


def test_transfer_resets_the_log_std_to_the_runs_own_initial_std(tmp_path):
    src = Trainer(_small(**{"network.init_action_std": 1.0}), tmp_path / "src")
    src.save()
    src.close()
    ckpt = tmp_path / "src" / "checkpoint.pt"
    cfg = _small(**{"network.init_action_std": 0.3, "init.checkpoint": str(ckpt)})
    kept, _ = Trainer.initial_policy(cfg, ckpt)
    reset, _ = Trainer.initial_policy(cfg.override(**{"init.keep_log_std": False}), ckpt)
    half = float(reset.action_half)
    assert math.exp(kept.actor_logstd.item()) * half == pytest.approx(1.0, rel=1e-6)
    assert math.exp(reset.actor_logstd.item()) * half == pytest.approx(0.3, rel=1e-6)
    assert reset.config.init_action_std == 0.3       # and the saved config says so
    trainer = Trainer(cfg.override(**{"init.keep_log_std": False}), tmp_path / "run")
    assert math.exp(trainer.policy.actor_logstd.item()) * half == pytest.approx(0.3, rel=1e-6)
    trainer.close()


def test_warmup_starts_by_calibrating_the_value_to_zero_mean_advantage(tmp_path):
    from gustctrl.rl.variants.warmup import calibrate_value

    cfg = _small(**{"variants.critic_warmup": {"iterations": 1}, "ppo.iterations": 2})
    trainer = Trainer(cfg, tmp_path / "run")
    seeds = [11, 12, 13]
    rollout = trainer.collector.collect(trainer.policy, trainer.num_steps, seeds,
                                        torch.Generator().manual_seed(0))
    bias = trainer.policy.critic[-1].bias.clone()
    values = rollout.values.clone()
    calibrate_value(trainer, rollout)
    adv, _ = compute_gae(rollout.rewards, rollout.values, rollout.terminated, rollout.truncated,
                         rollout.valid, rollout.next_value, cfg.ppo.gamma, cfg.ppo.gae_lambda)
    shift = (trainer.policy.critic[-1].bias - bias).item()
    assert abs(shift) > 1.0                       # rewards of ~1 a step: values of O(10)
    assert abs(adv[rollout.valid].mean().item()) < 1e-3 * abs(shift)
    torch.testing.assert_close(rollout.values, values + shift)
    trainer.close()


def test_advantage_lambda_sets_the_policys_advantages_and_leaves_the_value_targets(
        tmp_path, monkeypatch):
    import gustctrl.rl.ppo as ppo

    seen = []
    real = ppo.ppo_update

    def spy(policy, optimizer, rollout, advantages, returns, cfg, rng, critic_only=False):
        seen.append((rollout, advantages.clone(), returns.clone()))
        return real(policy, optimizer, rollout, advantages, returns, cfg, rng, critic_only)

    monkeypatch.setattr(ppo, "ppo_update", spy)
    cfg = _small(**{"ppo.iterations": 1, "variants.advantage_lambda": {"gae_lambda": 0.0}})
    trainer = Trainer(cfg, tmp_path / "run")
    trainer.run_iteration()
    trainer.close()
    rollout, adv, ret = seen[0]
    gae = [compute_gae(rollout.rewards, rollout.values, rollout.terminated, rollout.truncated,
                       rollout.valid, rollout.next_value, cfg.ppo.gamma, lam)
           for lam in (0.0, cfg.ppo.gae_lambda)]
    torch.testing.assert_close(adv, gae[0][0])          # TD errors for the policy
    torch.testing.assert_close(ret, gae[1][1])          # lambda-returns for the critic
    assert not torch.allclose(adv, gae[1][0])           # which differ from the GAE ones
    with pytest.raises(ValueError, match=r"variants\.advantage_lambda\.gae_lambda must lie in "
                                         r"\[0\.0, 1\.0\]"):
        _small(**{"variants.advantage_lambda": {"gae_lambda": 1.5}}).validate()
