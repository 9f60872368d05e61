"""The observation contract (`gustctrl.plant.observation`): one layout for the vector, its
feature table, the plant record and the window, each with one home; and the observation
extras (pitch rate, last applied action) beyond the paper's observation.

The same extras reach the environment, the vector environment, the training config, the
torch policy controller and the exported ONNX controller; each appends the same values in
the same order, and exported metadata whose extras disagree with its input width is refused.
"""

from __future__ import annotations

import importlib
import json

import numpy as np
import pytest

from gustctrl.deploy.export import export_checkpoint
from gustctrl.deploy.metadata import MetadataError, ModelInfo
from gustctrl.deploy.runtime import OnnxController
from gustctrl.envs.single import GustLiftEnv
from gustctrl.envs.vector import GustLiftVectorEnv
from gustctrl.gusts import sample_gusts
from gustctrl.plant.linear import LinearPlant
from gustctrl.plant.observation import (
    OBSERVATION_EXTRAS,
    ObservationWindow,
    check_observation_extras,
    feature_table,
    n_features,
    observation_vector,
    plant_meta,
)
from gustctrl.rl.config import TrainConfig
from gustctrl.rl.policy_controller import PolicyController
from gustctrl.rl.training import PRETRAINED_NAME, pretrain

EXTRAS = ["alpha_dot", "action"]


def test_env_appends_the_extras_after_the_paper_observation():
    env = GustLiftEnv(pivot="mid", n_gusts=1, plant="linear", observation_extras=EXTRAS)
    plain = GustLiftEnv(pivot="mid", n_gusts=1, plant="linear")
    obs, info = env.reset(seed=3)
    obs0, _ = plain.reset(seed=3)
    assert obs.shape == (20, plain.plant.observation_size + 2)
    assert env.plant_meta["observation_size"] == plain.plant.observation_size + 2
    assert env.plant_meta["observation_extras"] == EXTRAS
    assert plain.plant_meta["observation_extras"] == []
    rng = np.random.default_rng(0)
    for _ in range(6):
        a = rng.uniform(-1.5, 1.5, size=1).astype(np.float32)  # some saturate
        obs, _, _, _, info = env.step(a)
        obs0, _, _, _, _ = plain.step(a)
        np.testing.assert_array_equal(obs[:, :-2], obs0)
        assert obs[-1, -2] == np.float32(info["alpha_dot"])
        assert obs[-1, -1] == np.float32(info["action"])  # applied, after saturation
    assert abs(info["action"]) <= 10.0


def test_vector_env_matches_the_single_env_with_extras():
    vec = GustLiftVectorEnv(2, pivot="mid", n_gusts=1, plant="linear",
                            observation_extras=EXTRAS)
    single = GustLiftEnv(pivot="mid", n_gusts=1, plant="linear", observation_extras=EXTRAS)
    obs, _ = vec.reset(seed=11)
    o1, _ = single.reset(seed=12)
    np.testing.assert_allclose(obs[1], o1, rtol=0, atol=1e-6)
    for k in range(5):
        a = np.array([[0.3], [-0.2 * k]], dtype=np.float32)
        obs, r, *_ = vec.step(a)
        o1, r1, *_ = single.step(a[1])
        np.testing.assert_allclose(obs[1], o1, rtol=0, atol=1e-6)
        assert r[1] == pytest.approx(r1, abs=1e-9)
    assert vec.plant_meta["observation_extras"] == EXTRAS


@pytest.mark.parametrize("bad, word", [("action", "list"), (["alpha_ddot"], "alpha_ddot"),
                                       (["action", "action"], "twice")])
def test_bad_extras_are_refused_with_their_name(bad, word):
    with pytest.raises(ValueError, match=word):
        check_observation_extras(bad)
    with pytest.raises(ValueError, match="observation_extras"):
        GustLiftEnv(plant="linear", observation_extras=bad)
    with pytest.raises(ValueError, match=r"env\.observation_extras"):
        TrainConfig.from_dict({"env": {"plant": "linear", "observation_extras": bad}})


def test_every_extra_is_a_measurement_attribute():
    m = LinearPlant("mid").reset(sample_gusts(1, np.random.default_rng(0)))
    vec = m.observation(tuple(OBSERVATION_EXTRAS))
    assert vec.shape == (len(m.cdp) + 2 + len(OBSERVATION_EXTRAS),)
    np.testing.assert_array_equal(vec[-len(OBSERVATION_EXTRAS):],
                                  [getattr(m, name) for name in OBSERVATION_EXTRAS])


@pytest.fixture(scope="module")
def extras_policy(tmp_path_factory):
    """(checkpoint, onnx) of a small policy pretrained with the extras on the linear plant."""
    out = tmp_path_factory.mktemp("extras")
    cfg = TrainConfig.from_dict({
        "name": "extras", "seed": 2,
        "env": {"plant": "linear", "pivot": "mid", "n_gusts": 1, "observation_extras": EXTRAS},
        "network": {"d_model": 16, "n_layers": 1, "n_heads": 2, "dim_feedforward": 32,
                    "head_hidden": [16]},
        "pretrain": {"expert": "pid:kp=20,ki=400,kd=0.5", "episodes": 3, "epochs": 5,
                     "batch_size": 64, "fit_value": False},
    })
    pretrain(cfg, out, eval_episodes=0)
    ckpt = out / PRETRAINED_NAME
    return ckpt, export_checkpoint(ckpt, out / "policy.onnx")


def test_policy_and_onnx_read_the_extras_they_were_trained_with(extras_policy):
    ckpt, onnx_path = extras_policy
    torch_ctrl = PolicyController.from_checkpoint(ckpt)
    onnx_ctrl = OnnxController(onnx_path)
    assert torch_ctrl.observation_extras == tuple(EXTRAS)
    assert onnx_ctrl.info.observation_extras == tuple(EXTRAS)
    assert [f["name"] for f in onnx_ctrl.info.features][-2:] == EXTRAS
    plant = LinearPlant("mid")
    torch_ctrl.bind(plant)
    onnx_ctrl.bind(plant)
    torch_ctrl.reset()
    onnx_ctrl.reset()
    m = plant.reset(sample_gusts(1, np.random.default_rng(4)))
    for _ in range(15):
        a = torch_ctrl(m)
        assert onnx_ctrl(m) == pytest.approx(a, abs=1e-5)
        m, _ = plant.step(a)
    # the policy does read the extras: zeroing them changes its action
    window = torch_ctrl._window.push(m.observation(tuple(EXTRAS)))
    changed = window.copy()
    changed[:, -2:] = 0.0
    assert not np.allclose(onnx_ctrl.predict(window), onnx_ctrl.predict(changed))


def test_metadata_that_disagrees_with_its_extras_is_refused(extras_policy):
    _, onnx_path = extras_policy
    meta = dict(OnnxController(onnx_path).metadata)
    plant_meta = json.loads(meta["plant_meta"])
    plant_meta["observation_extras"] = ["action"]
    meta["plant_meta"] = json.dumps(plant_meta)
    with pytest.raises(MetadataError, match="n_features"):
        ModelInfo.from_metadata(meta)
    plant_meta["observation_extras"] = ["alpha_dot", "jerk"]
    meta["plant_meta"] = json.dumps(plant_meta)
    with pytest.raises(MetadataError, match="jerk"):
        ModelInfo.from_metadata(meta)


# -- the contract in one module ---------------------------------------------------------
@pytest.mark.parametrize("extras", [(), ("action",), ("alpha_dot", "action")])
def test_the_vector_the_feature_table_and_the_plant_record_agree(extras):
    plant = LinearPlant("quarter")
    plant.reset(sample_gusts(1, np.random.default_rng(0)))
    m, _ = plant.step(3.0)
    vec = observation_vector(m, extras)
    names = [row["name"] for row in feature_table(plant.sensor_positions, extras)]
    meta = plant_meta(plant, 20, extras)
    assert len(vec) == len(names) == n_features(plant.n_sensors, extras) \
        == meta["observation_size"] == plant.observation_size + len(extras)
    assert vec[names.index("cl")] == m.cl and vec[names.index("alpha")] == m.alpha
    np.testing.assert_array_equal(vec[:plant.n_sensors], m.cdp)
    for name in extras:
        assert vec[names.index(name)] == getattr(m, name)
    np.testing.assert_array_equal(m.observation(extras), vec)
    assert meta["observation_extras"] == list(extras) and meta["window"] == 20


def test_the_environment_observes_through_the_contract():
    env = GustLiftEnv(plant="linear", window=4, observation_extras=["alpha_dot"])
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs, np.repeat(
        observation_vector(env.measurement, ("alpha_dot",))[None].astype(np.float32), 4, 0))
    obs, *_ = env.step(np.array([0.4], dtype=np.float32))
    np.testing.assert_array_equal(
        obs[-1], observation_vector(env.measurement, ("alpha_dot",)).astype(np.float32))
    assert env.plant_meta == plant_meta(env.plant, 4, ("alpha_dot",))
    assert set(OBSERVATION_EXTRAS) == {"alpha_dot", "action"}


def test_the_contract_has_one_home():
    import gustctrl
    from gustctrl.deploy import runtime
    from gustctrl.envs import task
    from gustctrl.rl import policy_controller

    for module in (task, runtime, policy_controller):
        assert module.ObservationWindow is ObservationWindow
    assert gustctrl.OBSERVATION_EXTRAS is OBSERVATION_EXTRAS
    for old in ("gustctrl.controllers.window", "gustctrl.env", "gustctrl.vector_env"):
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(old)
    with pytest.raises(ValueError, match="window expects 3"):
        ObservationWindow(2, 3).reset(np.zeros(4))
