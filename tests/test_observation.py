"""The observation contract (`gustctrl.plant.observation`): one layout for the vector, its
feature table, the plant record and the window, and one home for each."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from gustctrl.envs.single import GustLiftEnv
from gustctrl.gusts import sample_gusts
from gustctrl.plant.linear import LinearPlant
from gustctrl.plant.observation import (
    OBSERVATION_EXTRAS,
    ObservationWindow,
    feature_table,
    n_features,
    observation_vector,
    plant_meta,
)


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
