"""The typed plant settings travel unchanged from a config file to the solver, the
checkpoint and the ONNX metadata, and are read back from them.

`EnvConfig.plant_kwargs` is checked through `IBPMConfig` (unknown or invalid keys refused
by name, before any plant is built); the plant the environment builds holds exactly that
`IBPMConfig`, its solver the `FlowConfig` it gives; ``plant_meta["plant"]`` records it as
a `PlantSpec` dict (`plant_record`), which a checkpoint and an exported controller carry
and `trained_plant` reads back. Files written before the record existed still load.
"""

import json

import pytest
from solver_reference import COARSE

from gustctrl.deploy.metadata import MetadataError, build_metadata
from gustctrl.plant.factory import PlantSpec, plant_record, plant_settings
from gustctrl.plant.ibpm_config import IBPMConfig
from gustctrl.rl.config import TrainConfig, load_config

KWARGS = {"grid": COARSE.to_dict(), "dtype": "float32", "substeps": 4,
          "action_limits": [-8.0, 8.0]}
TAPS = [-0.3, 0.0, 0.3]
WANT = IBPMConfig(pivot="quarter", grid=COARSE, dtype="float32", substeps=4,
                  action_limits=(-8.0, 8.0), sensor_positions=tuple(TAPS))


@pytest.mark.parametrize("env, match", [
    ({"plant_kwargs": {"substep": 3}}, r"env.plant_kwargs: unknown key\(s\) \['substep'\]"),
    ({"plant_kwargs": {"dtype": "float16"}}, "env.plant_kwargs: ibpm plant: dtype must be"),
    ({"plant_kwargs": {"dt": 0.1}}, "env.plant_kwargs: ibpm plant: dt = 0.1 gives a Courant"),
    ({"plant_kwargs": {"Re": -1.0}}, "env.plant_kwargs: ibpm plant: Re must be"),
    ({"plant_kwargs": {"pivot": "mid"}}, "env.plant_kwargs.pivot: set env.pivot instead"),
    ({"plant_kwargs": [1]}, "env.plant_kwargs must be a table"),
    ({"plant": "linear", "plant_kwargs": {"modle": "fitted"}},
     r"unknown key\(s\) \['modle'\] for the linear plant"),
    ({"plant": "linear", "plant_kwargs": {"model": "nope"}},
     "env.plant_kwargs: linear plant: model must be one of"),
])
def test_plant_kwargs_are_checked_through_the_typed_settings(env, match):
    with pytest.raises(ValueError, match=match):
        TrainConfig.from_dict({"env": env})


def test_every_shipped_and_lab_config_passes_the_check():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    paths = [*sorted((root / "configs").glob("*.json")),
             *sorted((root / "lab" / "configs").glob("*.json"))]
    assert len(paths) > 10
    for path in paths:
        cfg = load_config(path)
        settings = cfg.env.plant_spec().settings()
        assert (settings is None) == (cfg.env.plant != "ibpm"), path


def test_the_settings_travel_from_a_config_file_to_solver_checkpoint_and_onnx(tmp_path):
    from gustctrl.deploy.export import export_checkpoint
    from gustctrl.deploy.runtime import OnnxController
    from gustctrl.envs.vector import GustLiftVectorEnv
    from gustctrl.rl.checkpoint import save_checkpoint, trained_plant
    from gustctrl.rl.networks import ActorCritic
    from gustctrl.rl.policy_controller import PolicyController
    from gustctrl.rl.ppo import policy_state

    path = tmp_path / "run.json"
    path.write_text(json.dumps({"env": {"plant": "ibpm", "pivot": "quarter",
                                        "sensor_positions": TAPS, "plant_kwargs": KWARGS,
                                        "episode_steps": 4}}))
    cfg = load_config(path)
    assert cfg.env.plant_spec().settings() == WANT
    env = cfg.env.make()
    assert env.plant.settings == WANT and env.plant.solver.config == WANT.flow()
    meta = env.plant_meta
    assert PlantSpec.from_dict(meta["plant"]).settings() == WANT
    assert meta["plant"] == plant_record(env.plant) == {
        "kind": "ibpm", "pivot": "quarter",
        "options": {k: v for k, v in WANT.to_dict().items() if k != "pivot"}}
    # the vector environment (the trainer's, on one batched plant) records the same
    venv = GustLiftVectorEnv(2, **cfg.env.env_kwargs())
    assert venv.plants.settings == WANT and venv.plant_meta["plant"] == meta["plant"]

    policy = ActorCritic.for_plant(meta, cfg.network)
    checkpoint = save_checkpoint(tmp_path / "policy.pt", policy_state(policy, meta, cfg))
    assert trained_plant(checkpoint).settings() == WANT
    assert PolicyController.from_checkpoint(checkpoint).trained_plant == "ibpm"
    onnx = export_checkpoint(checkpoint, tmp_path / "policy.onnx")
    info = OnnxController(onnx).info
    assert info.plant_meta["plant"] == meta["plant"]  # through JSON, unchanged
    assert info.trained_plant.settings() == WANT and info.trained_on()["plant"] == "ibpm"
    # and it builds the plant again: the same settings as the one trained on
    assert info.trained_plant().settings == WANT


def test_files_without_the_record_still_load_and_verify():
    from gustctrl.deploy.registry import load_registry
    from gustctrl.deploy.runtime import OnnxController
    from gustctrl.rl.checkpoint import trained_plant
    from gustctrl.rl.policy_controller import PolicyController

    entries = load_registry()
    old = [e for e in entries if OnnxController(e.onnx).info.trained_plant is None]
    assert len(old) >= 2  # shipped before the record existed
    for e in entries:
        assert e.verify() == [], e.name
        info = OnnxController(e.onnx).info
        assert info.trained_on()["plant"] == e.trained_on["plant"]
        checkpoint = e.files["checkpoint"]
        if e in old:
            assert trained_plant(checkpoint) is None
        else:  # the newer files carry the record, in the ONNX metadata and the checkpoint
            assert info.trained_plant.kind == trained_plant(checkpoint).kind == "ibpm"
        assert PolicyController.from_checkpoint(checkpoint).trained_plant == e.trained_on["plant"]


def test_a_bad_record_is_refused_by_name():
    meta = {"dt_control": 0.03, "pivot": 0.0, "sensor_positions": [0.0], "window": 2,
            "plant": {"kind": "ibpm", "pivot": "mid", "options": {"substep": 3}}}
    with pytest.raises(MetadataError, match=r"plant_meta plant unknown key\(s\) \['substep'\]"):
        build_metadata(meta, 2, 3, (-10.0, 10.0), "mlp", None, "0")
    with pytest.raises(ValueError, match="a plant record needs 'kind'"):
        PlantSpec.from_dict({"pivot": "mid"})
    assert plant_settings("module:factory", "mid", anything=1) is None
