"""Residual policies (the ``residual`` variant, `gustctrl.rl.variants.residual`): a fixed
base law under the network's output, the P law of ``kp`` or the PID of ``pid`` (its
velocity form on the observation window), in torch and ONNX; and the model-based
refinement of such a policy (`gustctrl.rl.refine`)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gustctrl.cli import main
from gustctrl.controllers import P, controller_from_spec
from gustctrl.deploy.export import export_checkpoint
from gustctrl.deploy.runtime import OnnxController
from gustctrl.evaluation import parse_cases
from gustctrl.gusts import sample_gusts
from gustctrl.plant.linear import LinearPlant
from gustctrl.reward import RewardConfig
from gustctrl.rl import PolicyController, TrainConfig, load_checkpoint, load_policy, train
from gustctrl.rl.checkpoint import save_checkpoint
from gustctrl.rl.networks import ActorCritic
from gustctrl.rl.ppo import Trainer, policy_state
from gustctrl.rl.refine import (
    REFINE_DIR,
    Refiner,
    closed_loop_data,
    observation_sensitivity,
    refine,
    surrogate_return,
)
from gustctrl.rl.rollout import make_vector_env
from gustctrl.rl.variants import Residual
from gustctrl.sim import simulate

torch.set_num_threads(1)

KP = 20.0
# Extras move nothing before C_L, but they make the observation longer than the paper's,
# so a wrong column (the default obs_size - 2) would read alpha_dot instead of C_L.
CFG = {"seed": 3, "env": {"plant": "linear", "pivot": "mid", "n_gusts": 1,
                          "observation_extras": ["alpha_dot", "action"]},
       "variants": {"residual": {"kp": KP}},
       "ppo": {"num_envs": 2, "iterations": 1, "update_epochs": 1}}


# The quarter-chord PID of controllers/baselines.json (kt = 1/dt).
PID_SPEC = ("pid:kp=5.425375041170585,ki=285.46830835943086,kd=0.04611685804459731,tf=0.03,"
            "kt=33.333333333333336")
PID_CFG = {**CFG, "env": {**CFG["env"], "pivot": "quarter"},
           "variants": {"residual": {"pid": PID_SPEC}}}


def _trained(tmp_path_factory, cfg_dict, name):
    out = tmp_path_factory.mktemp(name)
    cfg = TrainConfig.from_dict(cfg_dict)
    return out, cfg, train(cfg, out)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return _trained(tmp_path_factory, CFG, "residual")


@pytest.fixture(scope="module")
def run_pid(tmp_path_factory):
    return _trained(tmp_path_factory, PID_CFG, "residual_pid")


def _save_zeroed(trainer, cfg, path):
    with torch.no_grad():
        trainer.policy.actor_mean[-1].weight.zero_()
        trainer.policy.actor_mean[-1].bias.zero_()
    save_checkpoint(path, policy_state(trainer.policy, trainer.plant_meta, cfg))
    return path


def test_zero_correction_is_the_p_law_in_torch_and_onnx(run, tmp_path):
    _, cfg, trainer = run
    assert trainer.policy.cl_index == 10        # after the 10 pressure taps
    path = _save_zeroed(trainer, cfg, tmp_path / "zeroed.pt")
    gusts = sample_gusts(1, np.random.default_rng(11))
    want = simulate(LinearPlant(pivot="mid"), P(KP), gusts)
    got = simulate(LinearPlant(pivot="mid"), PolicyController.from_checkpoint(path), gusts)
    np.testing.assert_allclose(got.applied, want.applied, atol=2e-4)
    assert np.abs(want.applied).max() > 1.0      # the law does act on this gust
    onnx = export_checkpoint(path, tmp_path / "zeroed.onnx")
    deployed = simulate(LinearPlant(pivot="mid"), OnnxController(onnx), gusts)
    np.testing.assert_allclose(deployed.applied, want.applied, atol=2e-4)


def test_fresh_residual_policy_is_its_p_law():
    cfg = TrainConfig.from_dict(CFG)
    policy = ActorCritic(4, 14, cfg.network, cl_index=10, variants=cfg.variants)
    obs = torch.randn(64, 4, 14) * 0.1
    p_law = torch.clamp(KP * obs[:, -1, 10:11], -10, 10)
    with torch.no_grad():
        torch.testing.assert_close(policy(obs), p_law, rtol=1e-6, atol=1e-5)
    assert (p_law.abs() > 1.0).any()             # the law does act on these windows
    # a policy without a base law keeps CleanRL's small random output layer
    plain = ActorCritic(4, 14, cl_index=10)
    assert plain.actor_mean[-1].weight.abs().max() > 0


def test_the_zero_output_layer_learns(run):
    """One PPO iteration from the zero layer moves it (its gradient is not zero)."""
    out, _, _ = run
    # the run's checkpoint, written before any test zeroes the trainer's policy in place
    trained = load_policy(load_checkpoint(out / "checkpoint.pt"))
    assert trained.actor_mean[-1].weight.abs().max() > 0


def test_spec_round_trip_and_old_specs():
    cfg = TrainConfig.from_dict(CFG)
    policy = ActorCritic(4, 14, cfg.network, cl_index=10, variants=cfg.variants)
    again = ActorCritic.from_spec(policy.spec())
    assert again.cl_index == 10 and again.variants.get("residual").kp == KP
    old = {k: v for k, v in ActorCritic(4, 12).spec().items()
           if k not in ("cl_index", "variants")}
    assert ActorCritic.from_spec(old).cl_index == 10 and not old.get("variants")
    # a spec saved before the variants: the gain was a flat key of the network config
    flat = {k: v for k, v in policy.spec().items() if k != "variants"}
    flat["config"] = {**flat["config"], "residual_kp": KP, "residual_pid": ""}
    legacy = ActorCritic.from_spec(flat)
    legacy.load_state_dict(policy.state_dict())
    obs = torch.randn(8, 4, 14)
    with torch.no_grad():
        torch.testing.assert_close(legacy(obs), policy(obs), rtol=0, atol=0)
    with pytest.raises(ValueError, match="cl_index"):
        ActorCritic(4, 12, cl_index=12)


def test_transfer_keeps_the_base_law(run):
    out = run[0]
    plain = TrainConfig.from_dict({**CFG, "variants": {}})
    with pytest.raises(ValueError, match=r"variants\.residual is none but the policy .* "
                                         r"was trained with \{'kp': 20\.0"):
        Trainer.initial_policy(plain, out / "checkpoint.pt")


def test_bad_residual_gain_is_refused():
    with pytest.raises(ValueError, match=r"variants\.residual\.kp must lie in"):
        TrainConfig.from_dict({**CFG, "variants": {"residual": {"kp": -1}}}).validate()
    with pytest.raises(ValueError, match=r"variants\.residual needs a base law"):
        TrainConfig.from_dict({**CFG, "variants": {"residual": {}}}).validate()
    with pytest.raises(ValueError, match=r"variants\.residual: unknown key\(s\) \['gain'\]"):
        TrainConfig.from_dict({**CFG, "variants": {"residual": {"gain": 2}}}).validate()


def test_zero_correction_is_the_pid_in_torch_and_onnx(run_pid, tmp_path):
    out, cfg, trainer = run_pid
    # the run's checkpoint, before the policy is zeroed in place: one iteration moved the
    # zero-initialised output layer, so its gradient is not zero
    trained = load_policy(load_checkpoint(out / "checkpoint.pt"))
    assert trained.actor_mean[-1].weight.abs().max() > 0
    assert (trainer.policy.cl_index, trainer.policy.action_index) == (10, 13)
    with torch.no_grad():
        trainer.policy.actor_mean[-1].weight.zero_()
        trainer.policy.actor_mean[-1].bias.zero_()
    path = tmp_path / "zeroed.pt"
    save_checkpoint(path, policy_state(trainer.policy, trainer.plant_meta, cfg))
    gusts = sample_gusts(1, np.random.default_rng(11))
    want = simulate(LinearPlant(pivot="quarter"), controller_from_spec(PID_SPEC), gusts)
    got = simulate(LinearPlant(pivot="quarter"), PolicyController.from_checkpoint(path), gusts)
    assert np.abs(want.applied).max() > 0.3      # the PID does act on this gust (0.68)
    np.testing.assert_allclose(got.applied, want.applied, atol=2e-4)
    onnx = export_checkpoint(path, tmp_path / "zeroed.onnx")
    deployed = simulate(LinearPlant(pivot="quarter"), OnnxController(onnx), gusts)
    np.testing.assert_allclose(deployed.applied, want.applied, atol=2e-4)


def test_fresh_policy_is_the_velocity_form_on_random_windows():
    cfg = TrainConfig.from_dict(PID_CFG)
    policy = ActorCritic(20, 14, cfg.network, cl_index=10, action_index=13,
                         variants=cfg.variants)
    obs = torch.randn(64, 20, 14, dtype=torch.float64) * 0.1
    obs[:, :, 13] = torch.randn(64, 20, dtype=torch.float64) * 8
    w = torch.as_tensor(Residual(pid=PID_SPEC).base_pid().window_weights(20))
    law = torch.clamp(obs[:, -1, 13] + obs[:, :, 10] @ w, -10, 10).unsqueeze(-1)
    with torch.no_grad():
        torch.testing.assert_close(policy(obs.float()).double(), law, rtol=0, atol=2e-5)
    assert (law.abs() > 1.0).any() and (law.abs() == 10).any()   # acts, and saturates


def test_pid_spec_round_trip_and_bad_setups(run_pid):
    cfg = TrainConfig.from_dict(PID_CFG)
    policy = ActorCritic(20, 14, cfg.network, cl_index=10, action_index=13,
                         variants=cfg.variants)
    again = ActorCritic.from_spec(policy.spec())
    assert again.action_index == 13 and again.variants.get("residual").pid == PID_SPEC
    torch.testing.assert_close(again.pid_weights, policy.pid_weights)
    assert "pid_weights" not in policy.state_dict()     # rebuilt from the config
    # the applied action must be in the observation
    no_action = {**PID_CFG, "env": {**PID_CFG["env"], "observation_extras": ["alpha_dot"]}}
    with pytest.raises(ValueError, match="observation_extras"):
        train(TrainConfig.from_dict(no_action), run_pid[0] / "no_action")
    # a PID that is not a function of the window, or two base laws
    for residual, match in (({"pid": "pid:kp=5,ki=285,kt=10"}, "kt = 1/dt"),
                            ({"pid": "p:kp=2"}, "not a pid"),
                            ({"pid": PID_SPEC, "kp": 2.0}, "set one")):
        variants = {"residual": residual}
        with pytest.raises(ValueError, match=r"variants\.residual\.(pid|kp)"):
            TrainConfig.from_dict({**PID_CFG, "variants": variants}).validate()
        with pytest.raises(ValueError, match=match):
            TrainConfig.from_dict({**PID_CFG, "variants": variants}).validate()
    # a transfer keeps the base law
    with pytest.raises(ValueError, match=r"variants\.residual is none .*'pid': 'pid:kp=5\.4"):
        Trainer.initial_policy(TrainConfig.from_dict({**PID_CFG, "variants": {}}),
                               run_pid[0] / "checkpoint.pt")


def test_the_smoothed_correction_is_a_two_step_mean_in_torch_and_onnx(run_pid, tmp_path):
    state = load_checkpoint(run_pid[0] / "checkpoint.pt")
    plain = load_policy(state)
    with torch.no_grad():  # a correction large enough to see
        plain.actor_mean[-1].weight.normal_(0.0, 0.5)
        plain.actor_mean[-1].bias.fill_(0.1)
    spec = plain.spec()
    assert "smooth" not in spec["variants"]["residual"]      # earlier specs unchanged
    spec["variants"]["residual"]["smooth"] = True
    smooth = ActorCritic.from_spec(spec)
    smooth.load_state_dict(plain.state_dict())
    assert ActorCritic.from_spec(smooth.spec()).variants.get("residual").smooth is True
    obs = torch.randn(8, plain.window, plain.obs_size) * 0.1
    earlier = torch.cat([obs[:, :1], obs[:, :-1]], 1)
    with torch.no_grad():
        law = plain.base_law(obs)
        c_now = plain.action_mean(obs) - law
        c_before = plain.action_mean(earlier) - plain.base_law(earlier)
        want = law + 0.5 * (c_now + c_before)
        torch.testing.assert_close(smooth.action_mean(obs), want, rtol=0, atol=1e-6)
        assert (c_now - c_before).abs().max() > 1e-3     # the two windows' corrections differ
        # a window filled with one vector (an episode's start): the same as without
        full = obs[:, :1].expand_as(obs).contiguous()
        torch.testing.assert_close(smooth(full), plain(full), rtol=0, atol=1e-6)
    # the exported graph computes the same from the window alone (no state of its own)
    state = {**state, "policy_spec": smooth.spec(), "policy_state": smooth.state_dict()}
    path = tmp_path / "smooth.pt"
    save_checkpoint(path, state)
    deployed = OnnxController(export_checkpoint(path, tmp_path / "smooth.onnx"))
    for k in range(len(obs)):
        got = deployed.session.run([deployed.output_name],
                                   {deployed.input_name: obs.numpy()[k:k + 1]})[0]
        np.testing.assert_allclose(got.reshape(-1), smooth(obs[k:k + 1]).detach().numpy().ravel(),
                                   rtol=0, atol=1e-5)
    # gustctrl controllers smooth writes the same policy from the unsmoothed file
    plain_path = tmp_path / "plain.pt"
    save_checkpoint(plain_path, {**state, "policy_spec": plain.spec(),
                                 "policy_state": plain.state_dict()})
    assert main(["controllers", "smooth", str(plain_path), str(tmp_path / "cli.pt")]) == 0
    again = load_policy(tmp_path / "cli.pt")
    torch.testing.assert_close(again(obs), smooth(obs), rtol=0, atol=0)
    assert load_checkpoint(tmp_path / "cli.pt")["derived_from"]["checkpoint"] == str(plain_path)
    assert main(["controllers", "smooth", str(tmp_path / "cli.pt"), str(tmp_path / "x.pt")]) == 2
    assert not (tmp_path / "x.pt").exists()
    with pytest.raises(ValueError, match=r"variants\.residual\.smooth"):
        TrainConfig.from_dict({**PID_CFG, "variants": {"residual": {
            "pid": PID_SPEC, "smooth": "yes"}}}).validate()


def test_smoothing_reads_the_flat_keys_of_older_policies(tmp_path):
    """ibpm_mid_three_refined names its PID with the network's flat keys of older specs."""
    from pathlib import Path

    from gustctrl.rl.checkpoint import smooth_correction

    source = Path(__file__).resolve().parents[1] / "controllers/ibpm_mid_three_refined/policy.pt"
    assert "variants" not in load_checkpoint(source)["policy_spec"]
    smooth = load_policy(smooth_correction(source, tmp_path / "mid.pt"))
    assert smooth.variants.get("residual").smooth is True
    plain = load_policy(source)
    full = torch.zeros(1, plain.window, plain.obs_size)   # an episode's start: the same
    torch.testing.assert_close(smooth(full), plain(full), rtol=0, atol=0)


# -- model-based refinement of a residual policy (gustctrl.rl.refine): the surrogate is
# exact on the fitted linear plant for any change of the policy, a round ascends the
# surrogate, a run resumed after a kill ends bit for bit where an uninterrupted one does,
# and bad configurations are refused by name ------------------------------------------
REFINE_PID = ("pid:kp=5.691976501156603,ki=299.4961437092137,kd=0.04291505871182617,tf=0.03,"
       "kt=33.333333333333336,cl_ref=0.0,dt_control=0.03,bumpless=True")
REFINE_CFG = {
    "name": "refine-small", "seed": 2,
    "env": {"plant": "linear", "plant_kwargs": {"model": "fitted"}, "pivot": "quarter",
            "n_gusts": 1, "episode_steps": 40, "window": 6,
            "observation_extras": ["alpha_dot", "action"]},
    "network": {"d_model": 16, "n_layers": 1, "n_heads": 2},
    "ppo": {"num_envs": 3, "iterations": 1, "update_epochs": 1, "num_minibatches": 1},
    "variants": {"residual": {"pid": REFINE_PID}, "critic_warmup": {"iterations": 1}},
    "refine": {"rounds": 2, "cases_per_round": 3, "steps_per_round": 3,
               "learning_rate": 3e-5, "save_every": 1},
}


@pytest.fixture(scope="module")
def refine_start(tmp_path_factory):
    """A one-iteration (critic warm-up) run: the REFINE_PID with calibrated statistics."""
    cfg = TrainConfig.from_dict({k: v for k, v in REFINE_CFG.items() if k != "refine"}
                                | {"variants": {"residual": {"pid": REFINE_PID}}, "ppo": {
                                    **REFINE_CFG["ppo"], "iterations": 2}})
    out = tmp_path_factory.mktemp("refine_start")
    train(cfg, out, iterations=1)
    return out / "checkpoint.pt"


def _perturbed(policy, scale: float = 0.002, seed: int = 0):
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in policy.actor_mean.parameters():
            p.add_(scale * torch.randn(p.shape, generator=gen))
    return policy


def test_the_sensitivity_matches_the_linear_plant_response_to_a_pulse(refine_start):
    meta = load_checkpoint(refine_start)["plant_meta"]
    env = make_vector_env(TrainConfig.from_dict(REFINE_CFG).env, 2, "batched")
    gust = [parse_cases("train@3:single-1")[0].gusts] * 2
    obs, _ = env.reset(options={"gusts": gust})
    rows = [obs[:, -1].copy()]
    for k in range(30):
        obs, *_ = env.step(np.array([0.05, 0.05 + (0.1 if k == 4 else 0.0)]))
        rows.append(obs[:, -1].copy())
    y = np.stack(rows, 1)
    response = (y[1, 5:] - y[0, 5:]) / (0.1 * 10.0)      # physical alpha_ddot change of 1
    H = observation_sensitivity(meta, 26)
    assert np.allclose(response, H, atol=1e-9)
    assert H[0, len(meta["sensor_positions"]) + 3] == 1.0  # the applied-action entry


def test_the_surrogate_is_exact_on_the_fitted_linear_plant(refine_start):
    """The data of one policy, the surrogate of another: equal to that other policy's
    real return on the plant the sensitivity comes from."""
    meta = load_checkpoint(refine_start)["plant_meta"]
    base = load_policy(refine_start).eval()
    other = _perturbed(load_policy(refine_start).eval())
    env = make_vector_env(TrainConfig.from_dict(REFINE_CFG).env, 3, "batched")
    gusts = [c.gusts for c in parse_cases("train@4:single-3")]
    data = closed_loop_data([base], env, gusts)
    truth = closed_loop_data([other], env, gusts)
    assert not truth["cut"].any()
    assert np.abs(truth["a"] - data["a"]).max() > 1e-3   # the two policies differ
    Y = torch.as_tensor(data["Y"], dtype=torch.float32)
    A = torch.as_tensor(10.0 * data["a"], dtype=torch.float32)
    H = torch.as_tensor(observation_sensitivity(meta, Y.shape[1] - 1), dtype=torch.float32)
    with torch.no_grad():
        value = surrogate_return(other, Y, A, H, len(meta["sensor_positions"]), RewardConfig())
    assert abs(truth["returns"].mean() - data["returns"].mean()) > 0.05
    assert float(value) == pytest.approx(truth["returns"].mean(), abs=2e-3)
    # restarted from the data every 7 steps: exact at the data's own policy, and between
    # the data and the other policy's truth (a change reaches only 7 steps ahead)
    with torch.no_grad():
        at_data = surrogate_return(base, Y, A, H, len(meta["sensor_positions"]),
                                   RewardConfig(), horizon=7)
        short = surrogate_return(other, Y, A, H, len(meta["sensor_positions"]),
                                 RewardConfig(), horizon=7)
    assert float(at_data) == pytest.approx(data["returns"].mean(), abs=2e-3)
    assert abs(float(short) - float(value)) > 1e-3


def test_a_round_ascends_the_surrogate_and_is_measured_against_the_base_law(refine_start,
                                                                           tmp_path):
    cfg = TrainConfig.from_dict(REFINE_CFG)
    refiner = Refiner(cfg, tmp_path, refine_start)
    try:
        row = refiner.run_round()
    finally:
        refiner.close()
    # round 1 starts from a zero correction: the policy is the REFINE_PID, so the gain is 0
    assert row["difference"] == 0.0 and row["mean_reward"] == row["base_reward"]
    assert row["surrogate_start"] == pytest.approx(row["mean_reward"], abs=1e-3)
    assert row["surrogate_end"] > row["surrogate_start"]
    assert (tmp_path / "policies" / "round_0001.pt").is_file()


def test_an_ensemble_surrogate_is_exact_at_the_data_and_steps_elsewhere(refine_start,
                                                                        tmp_path):
    rows, states = [], []
    for scales in ([1.0], [1.0, 1.01]):
        cfg = TrainConfig.from_dict({**REFINE_CFG, "refine": {
            **REFINE_CFG["refine"], "sensitivity_scales": scales}})
        assert cfg.refine.sensitivity_scales == tuple(scales)
        refiner = Refiner(cfg, tmp_path / str(len(scales)), refine_start)
        try:
            rows.append(refiner.run_round())
        finally:
            refiner.close()
        states.append(refiner.policy.state_dict())
    # every member is exact at the data: the same start value, the same data
    assert rows[1]["surrogate_start"] == pytest.approx(rows[1]["mean_reward"], abs=1e-3)
    assert rows[0]["mean_reward"] == rows[1]["mean_reward"]
    assert not all(torch.equal(states[0][k], states[1][k]) for k in states[0])


@pytest.mark.parametrize("replay", [1, 2])
def test_a_killed_refinement_resumes_to_the_same_policy(refine_start, tmp_path, replay):
    cfg = TrainConfig.from_dict({**REFINE_CFG,
                                 "refine": {**REFINE_CFG["refine"], "replay_rounds": replay}})
    straight = refine(cfg, tmp_path / "a", refine_start)
    copy = tmp_path / "start.pt"
    copy.write_bytes(refine_start.read_bytes())
    refine(cfg, tmp_path / "b", copy, rounds=1)                      # killed after round 1
    copy.unlink()  # the resume needs only its own checkpoint
    again = refine(cfg, tmp_path / "b", copy)
    assert again.round == straight.round == 2
    a, b = straight.policy.state_dict(), again.policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert [r["difference"] for r in again.curve] == [r["difference"] for r in straight.curve]
    # with replay, round 2's surrogate holds round 1's episodes too, restored on resume
    assert len(again.replay) == replay
    saved = load_checkpoint(tmp_path / "b" / "checkpoint.pt")["refine"]["replay"]
    assert len(saved) == (replay if replay > 1 else 0)
    if replay > 1:
        assert torch.equal(saved[0]["Y"], straight.replay[0][0])
        assert sum(y.shape[0] for y, _ in straight.replay) == 2 * cfg.refine.cases_per_round
        # replay episodes that do not fit the policy are refused, by file
        state = load_checkpoint(tmp_path / "b" / "checkpoint.pt")
        state["refine"]["replay"][0]["Y"] = state["refine"]["replay"][0]["Y"][:, :, :2]
        save_checkpoint(tmp_path / "c" / "checkpoint.pt", state)
        with pytest.raises(ValueError, match=r"c/checkpoint\.pt: its replay episodes"):
            refine(cfg, tmp_path / "c", refine_start)


def test_gustctrl_train_runs_ppo_then_the_refinement(tmp_path, capsys):
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(REFINE_CFG))
    assert main(["train", str(path), "--out", str(tmp_path / "run"), "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["refine_round"] == 2
    refined = tmp_path / "run" / REFINE_DIR / "checkpoint.pt"
    assert summary["refined_policy"] == str(refined)
    assert (tmp_path / "run" / REFINE_DIR / "learning_curve.png").is_file()
    policy = load_policy(refined)              # a policy checkpoint, as policy:checkpoint=
    assert policy.base_law(torch.zeros(1, policy.window, policy.obs_size)) is not None
    # resuming a finished run changes nothing
    before = refined.read_bytes()
    assert main(["train", str(path), "--out", str(tmp_path / "run"), "--resume",
                 "--quiet"]) == 0
    assert refined.read_bytes() == before


@pytest.mark.parametrize("change, message", [
    ({"variants": {}}, "refine needs the residual variant"),
    ({"refine": {"rounds": 0}}, "refine.rounds"),
    ({"refine": {"learning_rate": -1.0}}, "refine.learning_rate"),
    ({"refine": {"zero_correction": "yes"}}, "refine.zero_correction"),
    ({"refine": {"case_seed": -3}}, "refine.case_seed"),
    ({"refine": {"replay_rounds": 0}}, "refine.replay_rounds"),
    ({"refine": {"horizon": 0}}, "refine.horizon"),
    ({"refine": {"sensitivity_scales": []}}, "refine.sensitivity_scales"),
    ({"refine": {"sensitivity_scales": [1.0, "x"]}}, "refine.sensitivity_scales"),
    ({"refine": {"step": 3}}, "unknown key"),
])
def test_bad_refine_sections_are_refused_by_name(change, message):
    with pytest.raises((ValueError, TypeError), match=message):
        TrainConfig.from_dict({**REFINE_CFG, **change})
