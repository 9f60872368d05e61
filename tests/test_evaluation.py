"""Evaluation: seeded case sets, parallel determinism, the on-disk cache, sweeps and the tuner."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from test_sim_plants import ToyPlant

import gustctrl.evaluation as ev
from gustctrl.controllers import P, register_controller
from gustctrl.evaluation import (
    EVAL_ENTROPY,
    KNOWN_DIGESTS,
    Evaluator,
    PlantSpec,
    case_digest,
    case_set,
    check_training_cases,
    evaluate,
    make_plant,
    parse_cases,
    sweep_kp,
    training_rng,
    tune_pid,
)
from gustctrl.gusts import sample_gusts
from gustctrl.reward import RewardConfig

TOY = PlantSpec("test_sim_plants:toy_factory", "mid")
# A sharp gust bump excites the fast (Nyquist-frequency) mode of the sampled P loop.
TOY_Q = PlantSpec("test_sim_plants:toy_factory", "quarter", {"gust_width": 0.05})


# -- case sets ------------------------------------------------------------------------
def test_case_sets_are_seeded_nested_and_named():
    a, b = case_set("single-15"), case_set("single-15")
    assert [c.gusts for c in a] == [c.gusts for c in b]
    assert [c.gusts for c in case_set("single-30")[:15]] == [c.gusts for c in a]
    assert a[3].name == "single-15:3" and len(a) == 15
    assert all(len(c.gusts) == 3 for c in case_set("three-5"))
    assert all(len(c.gusts) == 5 for c in case_set("n5-2"))
    assert len({c.gusts for c in a}) == 15
    # a case never depends on the gust count of its neighbours' sets
    assert case_set("two-3")[0].gusts != case_set("three-3")[0].gusts


def test_standard_sets_match_the_recorded_digests():
    # Guards reproducibility across numpy versions: the numbers in docs/evaluation.md were
    # computed on exactly these cases.
    for name, digest in KNOWN_DIGESTS.items():
        assert case_digest(case_set(name)) == digest


def test_parse_cases_forms(tmp_path):
    assert [c.name for c in parse_cases("single-15:3")] == ["single-15:3"]
    assert [c.name for c in parse_cases("single-15:0,4")] == ["single-15:0", "single-15:4"]
    assert len(parse_cases("single-2+three-1")) == 3
    train = parse_cases("train:single-4")
    assert train[0].name == "train:single-4:0"
    assert parse_cases("train@7:single-2")[0].gusts != train[0].gusts
    path = tmp_path / "cases.json"
    path.write_text(json.dumps([case_set("two-1")[0].gusts.to_list()]))
    assert parse_cases(str(path))[0].gusts == case_set("two-1")[0].gusts
    for bad, msg in (("single", "<name>-<count>"), ("twelve-3", "case-set name"),
                     ("single-15:15", "out of range"), ("single-3:x", "0-based")):
        with pytest.raises(ValueError, match=msg):
            parse_cases(bad)


def test_training_cases_are_disjoint_from_evaluation_cases():
    train = [c.gusts for c in case_set("single-50", split="train")]
    check_training_cases(train)
    rng = training_rng(EVAL_ENTROPY)  # even the evaluation entropy gives other draws
    check_training_cases([sample_gusts(1, rng) for _ in range(20)])
    with pytest.raises(ValueError, match="evaluation case"):
        check_training_cases([*train[:3], case_set("single-15")[7].gusts])
    with pytest.raises(ValueError, match="seed"):
        training_rng(-1)


# -- plants ---------------------------------------------------------------------------
def test_make_plant(monkeypatch):
    plant = make_plant("linear", "quarter")
    assert type(plant).__name__ == "LinearPlant" and plant.pivot == -0.25
    assert isinstance(make_plant("test_sim_plants:toy_factory", "mid"), ToyPlant)
    with pytest.raises(ValueError, match="plant kind"):
        make_plant("cfd")
    monkeypatch.setitem(sys.modules, "gustctrl.plant.ibpm", None)
    with pytest.raises(RuntimeError, match=r"gustctrl\.plant\.ibpm"):
        make_plant("ibpm", "mid")


# -- evaluate -------------------------------------------------------------------------
@pytest.mark.slow
def test_parallel_evaluation_equals_serial_and_is_deterministic():
    spec = "pid:kp=8,ki=2,kd=0.1"
    serial = evaluate(spec, "single-6", TOY, n_workers=1, progress=False)
    with Evaluator(TOY, n_workers=2, progress=False, min_pool_work=0.0) as e:
        parallel = e.evaluate(spec, "single-6")
        assert e._pool is not None  # the cases really ran in worker processes
    assert parallel.per_case == serial.per_case
    assert parallel.cases == serial.cases
    assert serial.mean["reward"] == pytest.approx(np.mean(serial.values("reward")))
    assert serial.std["reward"] == pytest.approx(np.std(serial.values("reward")))


@pytest.mark.parametrize("n_workers", [1, pytest.param(2, marks=pytest.mark.slow)])
def test_batched_evaluation_equals_per_case_and_has_its_own_cache_key(tmp_path, n_workers):
    specs = ["pid:kp=8,ki=2,kd=0.1", "p:kp=5"]
    per_case = Evaluator(TOY, n_workers=1, progress=False).evaluate_many(specs, "single-7")
    with Evaluator(TOY, n_workers=n_workers, progress=False, batch=3,
                   cache_dir=tmp_path) as e:
        batched = e.evaluate_many(specs, "single-7")
        assert (e._pool is not None) == (n_workers > 1)
        assert e.evaluate_many(specs, "single-7")[0].n_simulated == 0  # cached
    for a, b in zip(per_case, batched, strict=True):
        assert a.per_case == b.per_case  # the toy plant is a PlantList: bit for bit
    # an unbatched evaluation does not take the batched results from the cache
    again = Evaluator(TOY, n_workers=1, progress=False, cache_dir=tmp_path).evaluate(
        specs[1], "single-7")
    assert again.n_simulated == 7
    with pytest.raises(ValueError, match="batch must be a positive integer"):
        Evaluator(TOY, batch=0)


def test_cache_makes_a_rerun_free(tmp_path, monkeypatch):
    first = evaluate("p:kp=5", "single-5", TOY, n_workers=1, cache_dir=tmp_path, progress=False)
    assert first.n_simulated == 5
    n_files = len(list(tmp_path.rglob("*.json")))
    assert n_files == 5

    def boom(*a, **k):
        raise AssertionError("re-simulated a cached case")

    monkeypatch.setattr(ev.evaluator, "_iter_batch_cases", boom)
    again = evaluate({"type": "p", "kp": 5.0}, "single-5", TOY, n_workers=2,
                     cache_dir=tmp_path, progress=False)
    assert again.n_simulated == 0 and again.per_case == first.per_case
    # a different reward, controller or plant misses the cache
    for kw in ({"reward": RewardConfig(cl_scale=0.5)}, {"controller": "p:kp=6"},
               {"plant": TOY_Q}):
        args = {"controller": "p:kp=5", "cases": "single-5", "plant": TOY, **kw}
        with pytest.raises(AssertionError, match="re-simulated"):
            evaluate(args.pop("controller"), args.pop("cases"), args.pop("plant"),
                     n_workers=1, cache_dir=tmp_path, progress=False, **args)


class _GainFromFile(P):
    type_name = "gain_file_test"

    def __init__(self, path: str) -> None:
        super().__init__(float(open(path).read()))
        self.path = path

    def spec(self):
        return {"type": self.type_name, "path": self.path}


def test_cache_key_follows_the_content_of_named_files(tmp_path):
    register_controller("gain_file_test", _GainFromFile, replace=True)
    gain = tmp_path / "gain.txt"
    gain.write_text("4.0")
    spec = {"type": "gain_file_test", "path": str(gain)}
    cache = tmp_path / "cache"
    kw = dict(n_workers=1, cache_dir=cache, progress=False)
    a = evaluate(spec, "single-2", TOY, **kw)
    assert evaluate(spec, "single-2", TOY, **kw).n_simulated == 0
    gain.write_text("9.0")
    b = evaluate(spec, "single-2", TOY, **kw)
    assert b.n_simulated == 2 and b.per_case != a.per_case


def test_evaluator_refuses_a_mismatched_control_step():
    with Evaluator(PlantSpec("test_sim_plants:toy_factory", "mid", {"dt_control": 0.05}),
                   n_workers=1, progress=False) as e:
        with pytest.raises(ValueError, match="dt_control"):
            e.evaluate("pid:kp=1", "single-2")
    with pytest.raises(ValueError, match="n_workers"):
        Evaluator(TOY, n_workers=0)


# -- studies --------------------------------------------------------------------------
@pytest.mark.slow
def test_kp_sweep_shows_the_quarter_chord_delay_instability():
    # With the one-step delay and the -pi/8 feedthrough, the sampled P loop has the pole
    # -pi Kp / 8, so it turns unstable at Kp = 8/pi = 2.55 (paper: between 2 and 3).
    res = sweep_kp([0, 1, 2, 3, 4], "single-4", TOY_Q, n_workers=2, progress=False,
                   min_pool_work=0.0)
    assert res.values.tolist() == [0, 1, 2, 3, 4]
    assert res.matrix.shape == (5, 4)
    assert res.mean == pytest.approx(res.matrix.mean(axis=1))
    assert res.mean[3] < res.mean[2] - 100 and res.mean[4] < res.mean[3] - 100
    assert res.best[0] in (1.0, 2.0)
    text = res.to_csv()
    assert text.splitlines()[0] == "kp,mean_reward,std_reward,cut_fraction"
    assert len(text.splitlines()) == 6


def test_pid_tuner_respects_its_budget_and_is_reproducible():
    kw = dict(cases="train:single-3", plant=TOY, max_evals=22, n_workers=1, progress=False)
    a = tune_pid(**kw)
    b = tune_pid(**kw)
    assert a.spec == b.spec and a.mean_reward == b.mean_reward
    assert a.n_evaluations <= 22 and len(a.history) == a.n_evaluations
    assert a.spec["type"] == "pid"
    assert a.mean_reward == pytest.approx(max(h["reward"] for h in a.history))
    start = max(h["reward"] for h in a.history[:15])  # the 15-point start grid
    assert a.mean_reward >= start
    assert a.n_simulations <= 3 * a.n_evaluations
    # the tuned gains are confirmed by an independent evaluation on the same cases
    check = evaluate(a.spec, "train:single-3", TOY, n_workers=1, progress=False)
    assert check.mean["reward"] == pytest.approx(a.mean_reward)
    r = tune_pid(method="random", seed=1, x0=(5.0, 1.0, 0.1), **{**kw, "max_evals": 5})
    assert r.n_evaluations == 5 and r.history[0]["kp"] == pytest.approx(5.0)
    with pytest.raises(ValueError, match="no budget"):
        tune_pid(**{**kw, "max_evals": 15})


def test_pid_tuner_rejects_gains_unstable_on_a_linear_model():
    from gustctrl.linear.analysis import loop_spectral_radius, pid_statespace

    kw = dict(cases="train:single-2", plant=TOY_Q, max_evals=20, n_workers=1, progress=False)
    res = tune_pid(stable_on="classical", **kw)
    assert res.stable_on == "classical" and res.n_rejected > 0
    assert 0 < res.n_evaluations <= 20
    for h in res.history:  # only stable gains were simulated
        ss = pid_statespace(h["kp"], h["ki"], h["kd"])
        assert loop_spectral_radius(ss, "quarter", "classical") < 1.0
    assert res.to_dict()["n_rejected"] == res.n_rejected
    with pytest.raises(ValueError, match="not a stable loop"):
        tune_pid(stable_on="classical", x0=(5.85, 304.0, 0.035), **kw)
    with pytest.raises(ValueError, match="model"):
        tune_pid(stable_on="nonsense", **kw)


def test_cancel_on_error_cancels_the_runs_not_started():
    import concurrent.futures as cf
    import threading

    from gustctrl.runners import cancel_on_error

    gate = threading.Event()
    with cf.ThreadPoolExecutor(max_workers=1) as pool:
        futures = [pool.submit(gate.wait, 10)] + [pool.submit(lambda: 1) for _ in range(3)]
        with pytest.raises(RuntimeError, match="boom"), cancel_on_error(futures):
            raise RuntimeError("boom")
        gate.set()
    assert not futures[0].cancelled() and all(f.cancelled() for f in futures[1:])
