"""The typed settings of the flow solver (`FlowConfig`) and of the IBPM plant
(`IBPMConfig`): checks at construction, dict round trips, and the old keywords."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from gustctrl.flow import FlowSolver, Grid, OutflowSponge, StabilityError, cylinder
from gustctrl.flow.config import FlowConfig
from gustctrl.plant.ibpm_config import IBPMConfig

COARSE = Grid((-1.395, 2.175), (-0.885, 0.885), 0.03)


def test_flow_config_round_trips_through_json():
    for cfg in (FlowConfig(),
                FlowConfig(grid=COARSE, dt=0.012, pivot=-0.25, kernel="yang3", dtype="float32"),
                FlowConfig(grid=COARSE, body=cylinder(0.3, dx=0.03), Re=100.0, dt=0.01,
                           sponge=OutflowSponge(1.0, 5.0)),
                FlowConfig(grid=COARSE, body=None, freestream=0.0, dt=0.01)):
        back = FlowConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
        assert back.to_dict() == cfg.to_dict()
        assert back.grid == cfg.grid


def test_flow_config_refuses_bad_settings_when_made():
    with pytest.raises(ValueError, match="Re must be"):
        FlowConfig(Re=-1.0)
    with pytest.raises(ValueError, match="dt must be"):
        FlowConfig(dt=math.nan)
    with pytest.raises(StabilityError, match="Courant"):
        FlowConfig(grid=COARSE, dt=0.03)
    with pytest.raises(TypeError, match="sponge"):
        FlowConfig(sponge=2.0)
    with pytest.raises(TypeError, match="body"):
        FlowConfig(body="disc")
    with pytest.raises(TypeError, match="'Reynolds'"):
        FlowConfig.build(COARSE, Reynolds=100.0)
    with pytest.raises(ValueError, match="cannot be rebuilt"):
        FlowConfig.from_dict({"body": {"kind": "points", "params": {}, "n": 3}})


def test_a_solver_from_a_config_equals_one_from_keywords():
    cfg = FlowConfig(grid=COARSE, dt=0.012, pivot=-0.25)
    a, b = FlowSolver(cfg), FlowSolver(COARSE, dt=0.012, pivot=-0.25)
    assert a.config == b.config
    a.step(3)
    b.step(3)
    np.testing.assert_array_equal(a.omega, b.omega)
    # a config and keywords together: the keywords replace its fields
    assert FlowSolver(cfg, Re=100.0).config.Re == 100.0


def test_ibpm_config_takes_plant_kwargs_and_round_trips():
    kwargs = {"grid": COARSE.to_dict(), "substeps": 4, "dtype": "float32",
              "sensor_positions": [-0.3, 0.0, 0.3], "pivot": "quarter"}
    cfg = IBPMConfig.from_dict(kwargs)
    assert cfg.grid == COARSE and cfg.substeps == 4 and cfg.pivot_offset == -0.25
    assert cfg.dt_control == pytest.approx(4 * 0.006)
    assert IBPMConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    flow = cfg.flow()
    assert (flow.grid, flow.pivot, flow.dtype) == (COARSE, -0.25, "float32")
    np.testing.assert_array_equal(cfg.taps, [-0.3, 0.0, 0.3])


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"substeps": 0}, "substeps"), ({"action_limits": (1.0, -1.0)}, "action_limits"),
    ({"alpha_limit": 2.0}, "alpha_limit"), ({"sensor_positions": [0.7]}, "sensor_positions"),
    ({"pivot": "tail"}, "pivot"), ({"dtype": "float16"}, "dtype"), ({"device": "tpu"}, "device"),
])
def test_ibpm_config_refuses_bad_settings_before_any_set_up(kwargs, match):
    with pytest.raises(ValueError, match=match):
        IBPMConfig(**kwargs)


def test_ibpm_config_names_an_unknown_keyword():
    with pytest.raises(TypeError, match="'substep'"):
        IBPMConfig.build(substep=3)


def test_the_configurations_import_and_round_trip_without_torch():
    code = ("import json, sys\n"
            "from gustctrl.plant.ibpm_config import IBPMConfig\n"
            "cfg = IBPMConfig.from_dict({'pivot': 'quarter', 'dtype': 'float32'})\n"
            "d = cfg.flow().to_dict()\n"
            "print(json.dumps({'torch': 'torch' in sys.modules, 'pivot': d['pivot']}))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert json.loads(res.stdout) == {"torch": False, "pivot": -0.25}


def test_a_grid_may_come_as_its_dict_and_nothing_else():
    assert FlowConfig(grid=COARSE.to_dict()).grid == COARSE
    assert IBPMConfig(grid=COARSE.to_dict()).flow().grid == COARSE
    with pytest.raises(TypeError, match="grid must be"):
        FlowConfig(grid=0.03)
