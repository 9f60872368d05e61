"""One evaluation path: a case of ``batch=1`` runs on a one-slot plant batch, and the
two one-slot batches of the IBPM plant give the same numbers bit for bit.

`Evaluator` runs every case through `gustctrl.evaluation.evaluator._iter_batch_cases`
on a plant batch: in this process the evaluator's own plant as a one-slot `PlantList`
(an `IBPMPlant`, whose solver is a `FlowSolver`), in a worker the one-slot
`BatchedIBPMPlant` that `make_plant_batch` builds (a `BatchedFlowSolver` of one plate).
The cache does not tell them apart, so they must agree exactly: here on every shipped
controller and the classical P and PID, on one case per pivot (coarse grid, 15 steps).
"""

import warnings

import engine_reference as ref
import numpy as np
import pytest

import gustctrl
from gustctrl.controllers import controller_from_spec
from gustctrl.deploy.registry import load_registry
from gustctrl.evaluation import evaluator as ev
from gustctrl.plant.factory import make_plant, make_plant_batch

pytestmark = pytest.mark.slow
STEPS = 15


def _controllers(pivot: str) -> dict[str, str | dict]:
    out = dict(ref.CLASSICAL)
    for e in load_registry():
        if abs(e.pivot_offset - gustctrl.plant.base.pivot_offset(pivot)) < 1e-12:
            out[e.name] = {"type": "onnx", "path": str(e.onnx)}
    return out


@pytest.mark.parametrize("pivot", ["mid", "quarter"])
def test_a_case_on_either_one_slot_ibpm_batch_is_the_same_bit_for_bit(pivot):
    single = make_plant("ibpm", pivot, **ref.IBPM_COARSE)
    batched = make_plant_batch("ibpm", pivot, 1, **ref.IBPM_COARSE)
    assert type(batched).__name__ == "BatchedIBPMPlant" and batched.batch == 1
    controllers = _controllers(pivot)
    assert len(controllers) >= 4  # P, PID and at least two shipped controllers
    gusts = ref._gusts(pivot, 3 if pivot == "mid" else 1)
    for name, spec in controllers.items():
        with warnings.catch_warnings():  # the linear-trained policy on the IBPM plant
            warnings.simplefilter("ignore", UserWarning)
            a = gustctrl.simulate(single, controller_from_spec(spec), gusts, n_steps=STEPS)
            (b,) = gustctrl.simulate_batch(batched, controller_from_spec(spec), [gusts],
                                           n_steps=STEPS)
        assert a.n_steps == b.n_steps == STEPS, name
        for key in ("t", "cl", "cd", "alpha", "alpha_dot", "commanded", "applied",
                    "rewards", "cdp"):
            assert np.array_equal(getattr(a, key), getattr(b, key)), (name, key)
        assert a.metrics() == b.metrics(), name


def test_the_evaluator_runs_a_case_in_this_process_on_its_own_plant(monkeypatch):
    # in this process the cases are one chunk on one plant batch: with batch 1 the
    # evaluator's own plant as a one-slot batch, with batch 2 a batch of two
    seen = []
    real = ev._iter_batch_cases

    def spy(factory, plant_key, slots, items):
        seen.append((slots, len(items)))
        yield from real(factory, plant_key, slots, items)

    monkeypatch.setattr(ev, "_iter_batch_cases", spy)
    with gustctrl.Evaluator(gustctrl.PlantSpec("linear", "mid"), n_workers=1,
                            progress=False) as e:
        one = e.evaluate("p:kp=20", "single-5")
        assert ev._WORKER_PLANTS[ev._slot_key(e.plant_key, 1)].plants == [e.plant]
    with gustctrl.Evaluator(gustctrl.PlantSpec("linear", "mid"), n_workers=1,
                            progress=False, batch=2) as e:
        two = e.evaluate("p:kp=20", "single-5")
    assert seen == [(1, 5), (2, 5)]
    assert one.per_case == two.per_case  # the linear batch is a PlantList: bit for bit
