"""The exported controller behaves exactly as the trained torch policy, without torch.

A small transformer policy is pretrained from a P expert on the linear plant, exported,
and run in closed loop next to its torch `PolicyController` on the linear plant and on a
coarse IBPM plant.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from gustctrl.controllers import controller_from_spec
from gustctrl.deploy.export import export_checkpoint
from gustctrl.deploy.runtime import OnnxController
from gustctrl.evaluation import Evaluator, PlantSpec
from gustctrl.flow import Grid
from gustctrl.gusts import GustSequence, sample_gusts
from gustctrl.plant.ibpm import IBPMPlant
from gustctrl.plant.linear import LinearPlant
from gustctrl.rl.config import TrainConfig
from gustctrl.rl.policy_controller import PolicyController
from gustctrl.rl.training import PRETRAINED_NAME, pretrain
from gustctrl.sim import simulate

COARSE = Grid((-1.395, 2.175), (-0.885, 0.885), 0.03)
ACTION_ATOL = 1e-5


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """(checkpoint, onnx path) of a policy imitating P(Kp=20) on the linear plant."""
    out = tmp_path_factory.mktemp("run")
    cfg = TrainConfig.from_dict({
        "name": "parity", "seed": 5,
        "env": {"plant": "linear", "pivot": "mid", "n_gusts": 1},
        "network": {"d_model": 16, "n_layers": 1, "n_heads": 2, "dim_feedforward": 32,
                    "head_hidden": [16]},
        "pretrain": {"expert": "p:kp=20", "episodes": 4, "epochs": 15, "batch_size": 64,
                     "learning_rate": 0.003, "fit_value": False},
    })
    pretrain(cfg, out, eval_episodes=0)
    ckpt = out / PRETRAINED_NAME
    return ckpt, export_checkpoint(ckpt, out / "policy.onnx")


def _lockstep(plant, torch_ctrl, onnx_ctrl, gusts, n_steps):
    """Drive the plant with the torch policy; ask the ONNX controller the same questions."""
    torch_ctrl.bind(plant)
    onnx_ctrl.bind(plant)
    torch_ctrl.reset()
    onnx_ctrl.reset()
    m = plant.reset(gusts)
    a_torch, a_onnx = [], []
    for _ in range(n_steps):
        a_torch.append(torch_ctrl(m))
        a_onnx.append(onnx_ctrl(m))
        m, cut = plant.step(a_torch[-1])
        if cut:
            break
    return np.array(a_torch), np.array(a_onnx)


def _assert_same_run(plant, ckpt, onnx_path, gusts, n_steps):
    torch_ctrl = PolicyController.from_checkpoint(ckpt)
    onnx_ctrl = OnnxController(onnx_path)
    a_torch, a_onnx = _lockstep(plant, torch_ctrl, onnx_ctrl, gusts, n_steps)
    assert len(a_torch) == n_steps
    assert np.max(np.abs(a_torch - a_onnx)) <= ACTION_ATOL
    assert np.std(a_torch) > 0.05, "a policy that barely acts would make parity trivial"
    # Each controller in its own closed loop: the same trajectory.
    runs = [simulate(plant, c, gusts, n_steps=n_steps) for c in (torch_ctrl, onnx_ctrl)]
    assert [r.cut for r in runs] == [False, False]
    assert len(runs[0].applied) == len(runs[1].applied) == n_steps
    np.testing.assert_allclose(runs[1].applied, runs[0].applied, rtol=0, atol=ACTION_ATOL)
    for series in ("cl", "alpha", "alpha_dot"):
        np.testing.assert_allclose(getattr(runs[1], series), getattr(runs[0], series),
                                   rtol=0, atol=1e-5)
    np.testing.assert_allclose(runs[1].cdp, runs[0].cdp, rtol=0, atol=1e-4)
    np.testing.assert_allclose(runs[1].rewards.sum(), runs[0].rewards.sum(), atol=1e-4)
    return runs


def test_parity_on_the_linear_plant(trained):
    ckpt, onnx_path = trained
    gusts = sample_gusts(1, np.random.default_rng(11))
    runs = _assert_same_run(LinearPlant("mid"), ckpt, onnx_path, gusts, 100)
    # The imitation worked well enough to regulate: far better than no control.
    free = simulate(LinearPlant("mid"), controller_from_spec("none"), gusts, n_steps=100)
    assert runs[1].rewards.sum() > free.rewards.sum() + 5


@pytest.mark.slow
def test_parity_on_a_coarse_ibpm_plant(trained):
    ckpt, onnx_path = trained
    # An early gust, so that it reaches the plate within the 20 steps (t = 0.6).
    gusts = sample_gusts(1, np.random.default_rng(2))
    gusts = GustSequence(tuple(dataclasses.replace(g, t0=0.1) for g in gusts.gusts))
    # trained on the linear plant: both controllers say so when bound to the IBPM plant
    with pytest.warns(UserWarning, match="trained on the linear plant") as caught:
        _assert_same_run(IBPMPlant("mid", grid=COARSE), ckpt, onnx_path, gusts, 20)
    assert len({str(w.message) for w in caught}) == 2  # the torch policy and the ONNX file


@pytest.mark.slow
def test_the_runtime_path_never_imports_torch(trained):
    _, onnx_path = trained
    code = f"""
import sys, json
import numpy as np
from gustctrl.controllers import controller_from_spec
import gustctrl.deploy
from gustctrl.deploy.runtime import OnnxController
from gustctrl.gusts import GustSequence, sample_gusts
from gustctrl.plant.linear import LinearPlant
from gustctrl.sim import simulate
ctrl = controller_from_spec({{"type": "onnx", "path": {str(onnx_path)!r}}})
traj = simulate(LinearPlant("mid"), ctrl, sample_gusts(1, np.random.default_rng(11)))
print(json.dumps({{"torch": "torch" in sys.modules, "reward": float(traj.rewards.sum())}}))
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    out = json.loads(res.stdout.strip().splitlines()[-1])
    # gymnasium is loaded (import gustctrl registers the task with it), torch is not
    assert out["torch"] is False
    here = simulate(LinearPlant("mid"), OnnxController(onnx_path),
                    sample_gusts(1, np.random.default_rng(11)))
    assert out["reward"] == pytest.approx(float(here.rewards.sum()), abs=1e-9)


@pytest.mark.slow
def test_onnx_specs_run_in_spawned_workers(trained):
    _, onnx_path = trained
    spec = {"type": "onnx", "path": str(onnx_path)}
    with Evaluator(PlantSpec("linear", "mid"), n_workers=2, progress=False,
                   min_pool_work=0.0) as pool:
        parallel = pool.evaluate(spec, "single-15:0,1,2,3")
        assert pool.n_simulated == 4
    with Evaluator(PlantSpec("linear", "mid"), n_workers=1, progress=False) as local:
        serial = local.evaluate(spec, "single-15:0,1,2,3")
    got = [c["reward"] for c in parallel.per_case]
    want = [c["reward"] for c in serial.per_case]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
