"""The batched solver, plant and vector environment against their single-plate versions."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from gustctrl.envs.single import GustLiftEnv
from gustctrl.envs.vector import GustLiftVectorEnv
from gustctrl.flow import FixedAngle, FlowSolver, Grid, ZeroOrderHoldPitch
from gustctrl.flow.solver import BatchedFlowSolver, resolve_device, resolve_dtype
from gustctrl.gusts import Gust, sample_gusts
from gustctrl.plant.ibpm import BatchedIBPMPlant, IBPMPlant
from gustctrl.rl.config import EnvConfig
from gustctrl.rl.ppo import make_vector_env

COARSE = Grid((-1.395, 2.175), (-0.885, 0.885), 0.03)
IBPM_COARSE = {"grid": COARSE}


def _plates(n):
    """Distinct kinematics and forcing per plate: ramps, a fixed angle, round and
    elongated gusts (the elongated one takes the general forcing path)."""
    motions, forcings = [], []
    for k in range(n):
        m = ZeroOrderHoldPitch() if k % 3 else FixedAngle(0.05 * k)
        if isinstance(m, ZeroOrderHoldPitch):
            m.hold(0.0, 0.5 * (2 - k))
        motions.append(m)
        sx = 0.08 if k % 2 == 0 else 0.1
        forcings.append([Gust(Dx=1.0, Dy=0.3 * (k - 1), x0=-0.8, y0=0.05 * k, sigma_x=sx,
                              sigma_y=0.08, t0=0.05, sigma_t=0.1, strength=0.2)])
    return motions, forcings


@pytest.mark.slow
@pytest.mark.parametrize("batch", [3, 7])   # 7: the streamfunction-table projection
def test_each_plate_of_a_batch_is_the_single_plate_solver(batch):
    motions, forcings = _plates(batch)
    bat = BatchedFlowSolver(COARSE, dt=0.012, batch=batch, motions=motions, pivot=-0.25,
                            forcings=forcings)
    singles = []
    for m, f in zip(*_plates(batch), strict=True):
        singles.append(FlowSolver(COARSE, dt=0.012, motion=m, pivot=-0.25, forcing=f))
    assert (bat.constraint.psi_table is not None) == (batch >= 6)
    bat.step(15)
    loads = bat.loads()
    cdp = bat.pressure_jumps([-0.3, 0.1])
    for b, s in enumerate(singles):
        out = s.step(15)
        scale = np.abs(s.omega).max()
        np.testing.assert_allclose(bat.get_state(b).omega, s.omega, atol=1e-11 * scale)
        assert loads["cl"][b] == pytest.approx(out.cl, abs=1e-11)
        assert loads["alpha"][b] == pytest.approx(out.alpha, abs=1e-15)
        np.testing.assert_allclose(cdp[b], s.pressure_jump([-0.3, 0.1]), atol=1e-10)


@pytest.mark.slow
def test_a_diverging_plate_is_reported_by_index_and_the_others_go_on():
    huge = Gust(Dx=50.0, Dy=50.0, x0=-0.2, y0=0.05, sigma_x=0.05, sigma_y=0.05, t0=0.3,
                sigma_t=0.05, strength=1.0)
    calm = Gust(Dx=0.5, Dy=0.1, x0=-0.6, y0=0.0, sigma_x=0.08, sigma_y=0.08, t0=0.2,
                strength=1.0)
    bat = BatchedFlowSolver(COARSE, dt=0.012, batch=2, forcings=[[calm], [huge]])
    bat.step(120)
    assert list(bat.diverged) == [1]
    err = bat.diverged[1]
    assert 0 < err.step < 120 and bat.step_counts[1] == err.step - 1
    assert err.t == pytest.approx(err.step * 0.012)          # the step's end time
    assert np.isfinite(bat.get_state(1).omega).all()         # frozen at its last good step
    single = FlowSolver(COARSE, dt=0.012, forcing=[calm])
    out = single.step(120)
    assert bat.step_counts[0] == 120
    assert bat.loads()["cl"][0] == pytest.approx(out.cl, abs=1e-11)


@pytest.mark.slow
def test_float32_follows_float64():
    runs = {}
    for dtype in ("float64", "float32"):
        m, f = _plates(2)
        s = BatchedFlowSolver(COARSE, dt=0.012, batch=2, motions=m, pivot=-0.25,
                              forcings=f, dtype=dtype)
        cl = []
        for _ in range(40):
            s.step()
            cl.append(s.loads()["cl"])
        assert s.state.omega.dtype == resolve_dtype(dtype)
        runs[dtype] = np.array(cl)
    a, b = runs["float64"], runs["float32"]
    assert np.linalg.norm(a - b) / np.linalg.norm(a) < 1e-4


def test_precision_and_device_options_are_checked():
    assert resolve_dtype("float32") is torch.float32
    with pytest.raises(ValueError, match="dtype"):
        resolve_dtype("float16")
    assert resolve_device("cpu").type == "cpu"
    with pytest.raises(ValueError, match="device"):
        resolve_device("tpu")
    if torch.cuda.is_available():
        assert resolve_device("cuda").type == "cuda"
    else:
        with pytest.raises(ValueError, match="no CUDA device"):
            BatchedIBPMPlant(batch=2, grid=COARSE, device="cuda")


def test_batched_plant_slots_reset_step_and_restore_independently():
    plant = BatchedIBPMPlant(batch=3, pivot="quarter", grid=COARSE)
    single = IBPMPlant(pivot="quarter", grid=COARSE)
    gusts = [sample_gusts(1, np.random.default_rng(k)) for k in range(3)]
    first = plant.reset(gusts)
    assert len(first) == 3 and all(m.t == 0.0 for m in first)
    saved = plant.slot_state(2)
    plant.step([1.0, 50.0, -2.0])                      # slot 1 saturates
    res = plant.step([0.5, 0.0, 0.0], active=[True, True, False])
    assert sorted(res.measurements) == [0, 1]
    assert res.measurements[1].action == 0.0
    assert plant.solver.step_counts.tolist() == [10, 10, 5]
    with pytest.raises(ValueError, match="finite"):
        plant.step([math.nan, 0.0, 0.0])
    assert plant.solver.step_counts.tolist() == [10, 10, 5]
    plant.set_slot_state(2, saved)
    assert plant.solver.step_counts[2] == 0
    single.reset(gusts[0])
    single.step(1.0)
    m, _ = single.step(0.5)
    assert res.measurements[0].cl == pytest.approx(m.cl, abs=1e-11)
    np.testing.assert_allclose(res.measurements[0].cdp, m.cdp, atol=1e-10)


@pytest.mark.slow
def test_pitch_limit_ends_one_slot_only():
    plant = BatchedIBPMPlant(batch=2, grid=COARSE)
    plant.reset([None, None])
    for _ in range(60):
        res = plant.step([10.0, 0.0], active=~plant.ended)
        if plant.ended[0]:
            break
    assert plant.ended.tolist() == [True, False] and res.cut[0]
    with pytest.raises(RuntimeError, match="reset them first"):
        plant.step([0.0, 0.0], active=[True, True])
    plant.step([0.0, 0.0])                               # the other slot goes on


@pytest.mark.slow
@pytest.mark.parametrize("plant,kwargs", [("ibpm", IBPM_COARSE), ("linear", {})])
def test_vector_env_is_the_single_env_step_for_step(plant, kwargs):
    n, k = 3, 1
    venv = gym.make_vec("gustctrl/GustLift-v0", num_envs=n,
                        vectorization_mode="vector_entry_point", plant=plant,
                        plant_kwargs=kwargs, episode_steps=6, pivot="quarter")
    assert isinstance(venv.unwrapped if hasattr(venv, "unwrapped") else venv,
                      GustLiftVectorEnv)
    single = GustLiftEnv(plant=plant, plant_kwargs=kwargs, episode_steps=6, pivot="quarter")
    obs, info = venv.reset(seed=11)
    o1, i1 = single.reset(seed=11 + k)
    assert info["gusts"][k] == i1["gusts"]
    np.testing.assert_array_equal(obs[k], o1)
    rng = np.random.default_rng(0)
    done = False
    resets = 0
    for _ in range(15):
        a = rng.uniform(-1.2, 1.2, size=(n, 1)).astype(np.float32)
        obs, r, term, trunc, info = venv.step(a)
        if done:                                         # NEXT_STEP autoreset
            o1, i1 = single.reset()
            r1, te1, tr1 = 0.0, False, False
            resets += 1
            assert info["gusts"][k] == i1["gusts"]
        else:
            o1, r1, te1, tr1, i1 = single.step(a[k])
        done = te1 or tr1
        assert (term[k], trunc[k]) == (te1, tr1)
        np.testing.assert_allclose(obs[k], o1, rtol=1e-6, atol=1e-9)
        assert r[k] == pytest.approx(r1, abs=1e-9)
        assert info["step"][k] == i1["step"]
    assert resets >= 2
    venv.close()


def test_vector_env_refuses_bad_actions_and_seeds():
    venv = GustLiftVectorEnv(2, plant="linear")
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((2, 1)))
    venv.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.array([[0.0], [np.nan]]))
    with pytest.raises(ValueError, match="one value per sub-environment"):
        venv.step(np.zeros(3))
    with pytest.raises(ValueError, match="one seed per"):
        venv.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="num_envs"):
        GustLiftVectorEnv(0)


def test_vector_env_reset_takes_gusts_per_slot_as_the_single_env_does():
    from gustctrl.evaluation import case_set
    from gustctrl.gusts import sample_gusts

    cases = case_set("single-15")
    venv = GustLiftVectorEnv(3, plant="linear")
    obs, info = venv.reset(seed=7, options={"gusts": [cases[0].gusts, None,
                                                      cases[2].gusts.to_list()]})
    single = GustLiftEnv(plant="linear")
    for i in (0, 2):
        o1, _ = single.reset(options={"gusts": cases[i].gusts})
        np.testing.assert_array_equal(obs[i], o1)
        assert info["gusts"][i] == cases[i].gusts.to_list()
    # the slot without gusts draws from its own generator, as seed 7 + 1 would
    import gymnasium

    rng, _ = gymnasium.utils.seeding.np_random(8)
    assert info["gusts"][1] == sample_gusts(1, rng).to_list()
    with pytest.raises(ValueError, match="one entry"):
        venv.reset(options={"gusts": [None]})
    with pytest.raises(ValueError, match="unknown key"):
        venv.reset(options={"wind": 1})


def test_vector_env_reset_mask_restarts_only_the_marked_slots_as_sync_vector_env_does():
    # gymnasium's vector convention: options["reset_mask"] (SyncVectorEnv over GustLiftEnv)
    n, actions = 3, np.array([[0.3], [-0.2], [0.5]], dtype=np.float32)
    venv = GustLiftVectorEnv(n, plant="linear", episode_steps=50)
    sync = gym.vector.SyncVectorEnv([lambda: GustLiftEnv(plant="linear", episode_steps=50)] * n)
    for env in (venv, sync):
        env.reset(seed=3)
        before, *_ = env.step(actions)
    mask = np.array([False, True, False])
    got = [env.reset(seed=[None, 11, None], options={"reset_mask": mask})
           for env in (venv, sync)]
    (obs, info), (want_obs, want_info) = got
    np.testing.assert_array_equal(obs, want_obs)
    np.testing.assert_array_equal(obs[[0, 2]], before[[0, 2]])  # kept their episode
    assert info["_gusts"].tolist() == want_info["_gusts"].tolist() == mask.tolist()
    assert info["gusts"][1] == want_info["gusts"][1]
    for _ in range(3):  # and both go on alike
        o, r, *_ = venv.step(actions)
        o2, r2, *_ = sync.step(actions)
        np.testing.assert_array_equal(o, o2)
        np.testing.assert_array_equal(r, r2)
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.zeros(n, dtype=bool)})
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": [True, True, True]})
    with pytest.raises(ValueError, match="first reset"):
        GustLiftVectorEnv(n, plant="linear").reset(options={"reset_mask": mask})


def test_trainer_uses_the_batched_plant_for_ibpm_by_default():
    envs = make_vector_env(EnvConfig(plant="ibpm", plant_kwargs=IBPM_COARSE,
                                     episode_steps=3), 2)
    assert isinstance(envs, GustLiftVectorEnv)
    assert envs.get_attr("plant_meta")[0]["window"] == 20
    envs.close()
    sync = make_vector_env(EnvConfig(plant="linear", episode_steps=3), 2)
    assert isinstance(sync, gym.vector.SyncVectorEnv)
    sync.close()


def test_precision_block_sets_the_default_and_the_plate_case_passes_in_float32():
    from gustctrl.flow.solver import precision
    from gustctrl.studies.validation import case_plate

    with precision("float32"):
        assert FlowSolver(COARSE, dt=0.012).state.omega.dtype is torch.float32
        rows = case_plate("coarse")
    assert FlowSolver(COARSE, dt=0.012).state.omega.dtype is torch.float64
    assert rows and all(r.passed for r in rows), [r for r in rows if not r.passed]


@pytest.mark.slow
def test_bench_plant_batch_prints_plate_steps_beside_the_single_plate(capsys):
    import json

    from gustctrl.cli import main

    assert main(["bench", "plant", "--batch", "2", "--steps", "1", "--repeats", "1",
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["dtype"] == "float32" and res["single_float64_ms_per_step"] > 0
    (row,) = res["batched"]
    assert row["batch"] == 2 and row["plate_steps_per_s"] > 0
    assert row["ratio_to_single_float64"] == pytest.approx(
        row["ms_per_plate_step"] / res["single_float64_ms_per_step"])
    if not torch.cuda.is_available():
        with pytest.raises(SystemExit) as exit_:
            main(["bench", "plant", "--batch", "2", "--device", "cuda"])
        assert exit_.value.code == 2
        assert "no CUDA device" in capsys.readouterr().err


# -- closed-loop runs on a batch -----------------------------------------------------------
def _cases(n, n_gusts=1):
    from gustctrl.evaluation import case_set

    return [c.gusts for c in case_set(f"n{n_gusts}-{n}")]


def test_simulate_batch_on_a_plant_list_is_simulate_bit_for_bit():
    from gustctrl.controllers import PID
    from gustctrl.plant.factory import make_plant, make_plant_batch
    from gustctrl.sim import simulate, simulate_batch

    gusts = _cases(7)
    ctrl = PID(kp=8.0, ki=2.0, kd=0.1)  # stateful: a shared object must be copied
    # 3 slots for 7 runs of different lengths: slots are refilled as runs end
    steps = [100, 40, 100, 7, 60, 100, 33]
    got = simulate_batch(make_plant_batch("linear", "quarter", 3), ctrl, gusts, n_steps=steps)
    plant = make_plant("linear", "quarter")
    for g, n, traj in zip(gusts, steps, got, strict=True):
        ref = simulate(plant, ctrl, g, n_steps=n)
        assert traj.n_steps == n
        for name in ("cl", "alpha", "applied", "commanded", "rewards", "cdp"):
            np.testing.assert_array_equal(getattr(traj, name), getattr(ref, name))
        assert traj.meta == ref.meta


@pytest.mark.slow
def test_simulate_batch_on_the_batched_ibpm_plant_follows_the_single_plate():
    from gustctrl.controllers import P
    from gustctrl.sim import simulate, simulate_batch

    gusts = _cases(3)
    ctrls = [P(kp=2.0), P(kp=3.0), P(kp=2.0)]
    got = simulate_batch(BatchedIBPMPlant(batch=2, pivot="quarter", grid=COARSE), ctrls,
                         gusts, n_steps=6)
    single = IBPMPlant(pivot="quarter", grid=COARSE)
    for g, c, traj in zip(gusts, ctrls, got, strict=True):
        ref = simulate(single, c, g, n_steps=6)
        np.testing.assert_allclose(traj.cl, ref.cl, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(traj.applied, ref.applied, rtol=1e-10, atol=1e-12)


def test_simulate_batch_checks_its_arguments():
    from gustctrl.controllers import P
    from gustctrl.plant.factory import make_plant_batch
    from gustctrl.sim import simulate_batch

    plants = make_plant_batch("linear", "mid", 2)
    with pytest.raises(ValueError, match="one controller per run"):
        simulate_batch(plants, [P(kp=1.0)], _cases(2))
    with pytest.raises(ValueError, match="one n_steps per run"):
        simulate_batch(plants, P(kp=1.0), _cases(2), n_steps=[5])
    with pytest.raises(ValueError, match="batch must be a positive integer"):
        make_plant_batch("linear", "mid", 0)


def test_expert_episodes_on_the_batched_ibpm_plant_match_the_single_plant():
    from gustctrl.controllers import PID
    from gustctrl.rl.pretrain import collect_expert_data

    cfg = EnvConfig(plant="ibpm", plant_kwargs=IBPM_COARSE, episode_steps=3)
    single, vec = cfg.make(), make_vector_env(cfg, 2)
    expert = PID(20.0, 50.0, 0.5)
    a = collect_expert_data(single, expert, [3, 8, 9])  # two batches, the second padded
    b = collect_expert_data(vec, expert, [3, 8, 9])
    assert b.obs.shape == a.obs.shape == (9, 20, 12)
    np.testing.assert_allclose(b.obs, a.obs, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(b.actions, a.actions, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(b.episode_rewards, a.episode_rewards, rtol=1e-9)
    vec.close()
