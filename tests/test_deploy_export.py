"""ONNX export of every encoder, the exported graph and metadata, and OnnxController's checks."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import onnx
import pytest
import torch

from gustctrl.controllers import controller_from_spec
from gustctrl.deploy.export import ExportError, export_checkpoint, export_policy, to_onnx
from gustctrl.deploy.metadata import (
    INPUT_NAME,
    OUTPUT_NAME,
    REQUIRED_KEYS,
    MetadataError,
    config_hash,
)
from gustctrl.deploy.runtime import OnnxController, OnnxModelError
from gustctrl.plant.base import DEFAULT_SENSORS, Measurement
from gustctrl.plant.linear import LinearPlant
from gustctrl.rl.checkpoint import save_checkpoint
from gustctrl.rl.config import NetworkConfig, TrainConfig
from gustctrl.rl.networks import ActorCritic
from gustctrl.rl.ppo import policy_state

WINDOW = 8
META = {"dt_control": 0.03, "action_limits": [-10.0, 10.0], "pivot": 0.0,
        "sensor_positions": list(DEFAULT_SENSORS), "observation_size": 12, "window": WINDOW,
        "alpha_limit": math.pi / 4}
TINY = {
    "transformer": NetworkConfig(encoder="transformer", d_model=8, n_layers=1, n_heads=2,
                                 dim_feedforward=16, head_hidden=(16,)),
    "lstm": NetworkConfig(encoder="lstm", lstm_hidden=8, head_hidden=(16,)),
    "mlp": NetworkConfig(encoder="mlp", mlp_hidden=(16, 8), head_hidden=(16,)),
    # Less common options that change the graph.
    "transformer_learned_pos": NetworkConfig(encoder="transformer", d_model=8, n_layers=2,
                                             n_heads=4, dim_feedforward=16, head_hidden=(16,),
                                             positional="learned", shared_encoder=False),
    "lstm_2_layers": NetworkConfig(encoder="lstm", lstm_hidden=8, lstm_layers=2,
                                   head_hidden=(16,)),
    "mlp_raw_obs": NetworkConfig(encoder="mlp", mlp_hidden=(16,), head_hidden=(16,),
                                 normalize_obs=False),
}


def _policy(encoder: str, seed: int = 0) -> ActorCritic:
    """A random policy whose actions span the limits (so that the clip is exercised)."""
    torch.manual_seed(seed)
    policy = ActorCritic(WINDOW, 12, TINY[encoder])
    rng = np.random.default_rng(seed)
    policy.normalizer.update(rng.normal([0.5] * 10 + [0.2, 0.01], [0.3] * 10 + [0.2, 0.05],
                                        (500, 12)))
    with torch.no_grad():
        policy.actor_mean[-1].weight.mul_(30.0)
    return policy.eval()


def _windows(batch: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(0.3, 0.5, (batch, WINDOW, 12)).astype(np.float32)


def _measurement(k: int, rng: np.random.Generator) -> Measurement:
    obs = rng.normal(0.3, 0.5, 12)
    return Measurement(t=0.03 * k, cdp=obs[:10], cl=obs[10], cd=0.0, alpha=obs[11],
                       alpha_dot=0.0)


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> dict:
    """Each encoder's policy, exported once."""
    out = {}
    root = tmp_path_factory.mktemp("onnx")
    for enc in TINY:
        policy = _policy(enc)
        path = export_policy(policy, root / f"{enc}.onnx", META, {"name": enc, "seed": 3})
        out[enc] = (policy, path)
    return out


@pytest.mark.parametrize("encoder", list(TINY))
def test_every_encoder_exports_to_one_checked_file_with_a_symbolic_batch(exported, encoder):
    policy, path = exported[encoder]
    assert sorted(p.name for p in path.parent.iterdir()) == sorted(f"{e}.onnx" for e in TINY)
    model = onnx.load(str(path))
    onnx.checker.check_model(model, full_check=True)
    assert all(t.data_location != onnx.TensorProto.EXTERNAL for t in model.graph.initializer)
    dims = model.graph.input[0].type.tensor_type.shape.dim
    assert dims[0].dim_param and [d.dim_value for d in dims[1:]] == [WINDOW, 12]
    ctrl = OnnxController(path)
    for batch in (1, 7):
        x = _windows(batch)
        got = ctrl.predict(x)
        want = policy(torch.from_numpy(x)).detach().numpy()
        assert got.shape == (batch, 1)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-5)


@pytest.mark.parametrize("encoder", list(TINY))
def test_the_graph_holds_normalisation_and_the_clip(exported, encoder, tmp_path):
    import copy

    policy, path = exported[encoder]
    x = _windows(64, seed=5)
    # Shift the policy mean so that about half of these windows ask for more than the limit.
    clipped = copy.deepcopy(policy)
    with torch.no_grad():
        mean = clipped.action_mean(torch.from_numpy(x))[:, 0]
        clipped.actor_mean[-1].bias.add_(1.0 - float(mean.median()))
    ctrl = OnnxController(export_policy(clipped, tmp_path / "clipped.onnx", META))
    got = ctrl.predict(x)[:, 0]
    assert np.all(got <= 10.0) and np.all(got >= -10.0)
    assert 10 < np.sum(got == 10.0) < 54, "the clip must bind on some windows, not all"
    np.testing.assert_allclose(got, clipped(torch.from_numpy(x)).detach().numpy()[:, 0], atol=1e-5)
    # The normaliser is inside: shifting its statistics changes the exported answers.
    shifted = copy.deepcopy(policy)
    with torch.no_grad():
        shifted.normalizer.shift.add_(1.0)
    other = OnnxController(export_policy(shifted, tmp_path / "shifted.onnx", META))
    base = OnnxController(path)
    changed = not np.allclose(other.predict(x), base.predict(x), atol=1e-3)
    assert changed == policy.normalizer.enabled
    np.testing.assert_allclose(other.predict(x), shifted(torch.from_numpy(x)).detach().numpy(),
                               atol=1e-5)


def test_metadata_says_what_the_controller_expects(exported):
    _, path = exported["transformer"]
    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    assert set(REQUIRED_KEYS) <= set(meta)
    assert int(meta["window"]) == WINDOW and int(meta["n_features"]) == 12
    features = json.loads(meta["features"])
    assert [f["name"] for f in features] == [f"cdp_{i}" for i in range(1, 11)] + ["cl", "alpha"]
    assert [f["x"] for f in features[:10]] == list(DEFAULT_SENSORS)
    assert float(meta["pivot"]) == 0.0 and float(meta["dt_control"]) == 0.03
    assert json.loads(meta["action_limits"]) == [-10.0, 10.0]
    assert json.loads(meta["training_config"]) == {"name": "transformer", "seed": 3}
    assert meta["training_config_sha256"] == config_hash({"name": "transformer", "seed": 3})
    from gustctrl import __version__

    assert meta["gustctrl.version"] == __version__ and meta["encoder"] == "transformer"


def test_export_is_deterministic(exported, tmp_path):
    policy, path = exported["lstm"]
    again = export_policy(policy, tmp_path / "again.onnx", META, {"name": "lstm", "seed": 3})
    assert again.read_bytes() == path.read_bytes()


def test_export_checkpoint_takes_plant_and_config_from_the_checkpoint(tmp_path):
    policy = _policy("mlp", seed=4)
    cfg = TrainConfig.from_dict({"name": "tiny",
                                 "env": {"plant": "linear", "pivot": "mid", "window": WINDOW}})
    ckpt = save_checkpoint(tmp_path / "run" / "checkpoint.pt",
                           policy_state(policy, META, cfg, iteration=7))
    path = export_checkpoint(tmp_path / "run", tmp_path / "m.onnx")  # a run directory works
    ctrl = OnnxController(path)
    assert ctrl.info.training_config == json.loads(json.dumps(cfg.to_dict()))
    assert ctrl.metadata["training_iteration"] == "7"
    import hashlib

    assert ctrl.metadata["source_checkpoint_sha256"] == hashlib.sha256(
        ckpt.read_bytes()).hexdigest()
    assert ctrl.info.trained_on()["plant"] == "linear"


def test_export_refuses_bad_requests(tmp_path):
    policy = _policy("mlp")
    with pytest.raises(ValueError, match=r"\.onnx"):
        export_policy(policy, tmp_path / "m.bin", META)
    with pytest.raises(ValueError, match="pivot"):
        to_onnx(policy, {k: v for k, v in META.items() if k != "pivot"})
    with pytest.raises(ValueError, match="features"):
        to_onnx(policy, {**META, "sensor_positions": [0.0, 0.1]})
    with pytest.raises(ValueError, match="opset"):
        to_onnx(policy, META, opset=9)
    with pytest.raises(TypeError, match="ActorCritic"):
        to_onnx(torch.nn.Linear(2, 2), META)
    save_checkpoint(tmp_path / "nometa.pt", {**policy_state(policy, {}, None)})
    with pytest.raises(ValueError, match="plant_meta"):
        export_checkpoint(tmp_path / "nometa.pt", tmp_path / "m.onnx")
    assert not list(tmp_path.glob("*.onnx"))
    assert issubclass(ExportError, RuntimeError)


# -- OnnxController --------------------------------------------------------------------------
def test_controller_window_is_padded_like_the_environment(exported):
    _, path = exported["transformer"]
    ctrl = OnnxController(path)
    rng = np.random.default_rng(3)
    ms = [_measurement(k, rng) for k in range(WINDOW + 3)]
    obs = np.array([m.observation() for m in ms], dtype=np.float32)
    first = ctrl(ms[0])
    assert first == pytest.approx(float(ctrl.predict(np.repeat(obs[:1], WINDOW, 0))[0, 0]),
                                  abs=1e-6)
    for k in range(1, len(ms)):
        got = ctrl(ms[k])
        rows = obs[np.maximum(0, np.arange(k - WINDOW + 1, k + 1))]  # oldest first
        assert got == pytest.approx(float(ctrl.predict(rows)[0, 0]), abs=1e-6)
    ctrl.reset()
    assert ctrl(ms[0]) == first


def test_a_copy_runs_beside_the_original(exported):
    # gustctrl.sim.iter_batch gives each concurrent run a deepcopy of one controller:
    # the copy has its own window and shares the session (which cannot be copied)
    _, path = exported["transformer"]
    ctrl = OnnxController(path)
    rng = np.random.default_rng(5)
    a, b = [_measurement(k, rng) for k in range(4)], [_measurement(k, rng) for k in range(4)]
    for m in a[:2]:
        ctrl(m)
    twin = copy.deepcopy(ctrl)
    assert twin.session is ctrl.session and twin._window is not ctrl._window
    twin.reset()
    fresh = OnnxController(path)
    for m in b:  # the copy runs another episode; the original's window is untouched
        assert twin(m) == fresh(m)
    alone = OnnxController(path)
    for m in a[:2]:
        alone(m)
    assert [ctrl(m) for m in a[2:]] == [alone(m) for m in a[2:]]


def test_batched_runs_of_one_onnx_controller(exported):
    # the batched loop copies the controller per slot; the runs equal one-by-one runs
    from gustctrl.gusts import sample_gusts
    from gustctrl.plant.factory import make_plant_batch
    from gustctrl.sim import simulate, simulate_batch

    _, path = exported["mlp"]
    rng = np.random.default_rng(2)
    gusts = [sample_gusts(1, rng) for _ in range(3)]
    one = [simulate(LinearPlant(), OnnxController(path), g, n_steps=20).applied for g in gusts]
    batch = simulate_batch(make_plant_batch("linear", "mid", 3), OnnxController(path), gusts,
                           n_steps=20)
    for got, want in zip(batch, one, strict=True):
        np.testing.assert_allclose(got.applied, want, rtol=0, atol=1e-6)


def test_a_bad_measurement_is_refused_without_touching_the_window(exported):
    _, path = exported["mlp"]
    ctrl = OnnxController(path)
    rng = np.random.default_rng(0)
    ms = [_measurement(k, rng) for k in range(3)]
    ref = OnnxController(path)
    for m in ms[:2]:
        ctrl(m)
        ref(m)
    bad = Measurement(t=0.1, cdp=np.full(10, np.nan), cl=0.0, cd=0.0, alpha=0.0, alpha_dot=0.0)
    with pytest.raises(ValueError, match="NaN"):
        ctrl(bad)
    short = Measurement(t=0.1, cdp=np.zeros(4), cl=0.0, cd=0.0, alpha=0.0, alpha_dot=0.0)
    with pytest.raises(ValueError, match="12"):
        ctrl(short)
    assert ctrl(ms[2]) == ref(ms[2])


def test_predict_refuses_a_wrong_shape(exported):
    ctrl = OnnxController(exported["mlp"][1])
    for shape in [(1, WINDOW, 11), (2, WINDOW + 1, 12), (WINDOW * 12,), (0, WINDOW, 12)]:
        with pytest.raises(ValueError, match=rf"\(batch, {WINDOW}, 12\)"):
            ctrl.predict(np.zeros(shape))


def test_spec_round_trip_and_threads(exported):
    _, path = exported["mlp"]
    ctrl = controller_from_spec(f"onnx:path={path},threads=2")
    assert isinstance(ctrl, OnnxController) and ctrl.threads == 2
    assert ctrl.spec() == {"type": "onnx", "path": str(path)}
    again = controller_from_spec(ctrl.spec())
    x = _windows(3)
    np.testing.assert_array_equal(again.predict(x), ctrl.predict(x))
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="threads"):
            OnnxController(path, threads=bad)


def test_check_plant_refuses_mismatched_plants(exported):
    ctrl = OnnxController(exported["mlp"][1])
    ctrl.check_plant(LinearPlant("mid"))
    cases = [
        (LinearPlant("quarter"), "pivot"),
        (LinearPlant("mid", dt_control=0.06), "dt_control"),
        (LinearPlant("mid", action_limits=(-5.0, 5.0)), "action_limits"),
        (LinearPlant("mid", sensor_positions=[x + 0.01 for x in DEFAULT_SENSORS]),
         "sensor_positions"),
        (LinearPlant("mid", sensor_positions=DEFAULT_SENSORS[:8]), "observation features"),
    ]
    for plant, word in cases:
        with pytest.raises(ValueError, match=word):
            ctrl.bind(plant)


def test_unreadable_files_give_clear_errors(exported, tmp_path):
    good = exported["transformer"][1].read_bytes()
    with pytest.raises(OnnxModelError, match="does not exist"):
        OnnxController(tmp_path / "missing.onnx")
    (tmp_path / "cut.onnx").write_bytes(good[: len(good) // 2])
    with pytest.raises(OnnxModelError, match="truncated or corrupt"):
        OnnxController(tmp_path / "cut.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"not a model at all")
    with pytest.raises(OnnxModelError, match=r"junk\.onnx"):
        OnnxController(tmp_path / "junk.onnx")


def _edited(path, tmp_path, name, edit, restamp: bool = True) -> str:
    """``path`` changed by ``edit``; re-stamped with its new digest (default), so that the
    checks behind the digest are reached, as for a file someone edited and re-signed."""
    from gustctrl.deploy.metadata import stamp_digest

    model = onnx.load(str(path))
    edit(model)
    if restamp:
        stamp_digest(model)
    out = tmp_path / name
    onnx.save_model(model, str(out))
    return out


def test_any_edit_without_a_new_digest_is_refused_first(exported, tmp_path):
    path = exported["mlp"][1]

    def rewindow(model):
        for p in model.metadata_props:
            if p.key == "window":
                p.value = str(WINDOW + 2)

    def gemm_alpha(model):  # onnx.checker and onnxruntime take it; the answers change
        gemm = next(n for n in model.graph.node if n.op_type == "Gemm")
        kept = [a for a in gemm.attribute if a.name != "alpha"]
        del gemm.attribute[:]
        gemm.attribute.extend([*kept, onnx.helper.make_attribute("alpha", 2.0)])

    for edit in (rewindow, gemm_alpha):
        with pytest.raises(OnnxModelError, match=r"does not match the gustctrl\.graph_sha256"):
            OnnxController(_edited(path, tmp_path, "e.onnx", edit, restamp=False))


def test_missing_or_edited_metadata_gives_clear_errors(exported, tmp_path):
    path = exported["mlp"][1]

    def drop(key):
        def edit(model):
            keep = [p for p in model.metadata_props if p.key != key]
            del model.metadata_props[:]
            model.metadata_props.extend(keep)
        return edit

    for key in ("pivot", "dt_control", "window", "training_config_sha256"):
        with pytest.raises(MetadataError, match=rf"lacks metadata key\(s\) \['{key}'\]"):
            OnnxController(_edited(path, tmp_path, f"no_{key}.onnx", drop(key)))

    def retune(model):
        for p in model.metadata_props:
            if p.key == "training_config":
                p.value = json.dumps({"name": "other"})

    with pytest.raises(MetadataError, match="sha256"):
        OnnxController(_edited(path, tmp_path, "edited.onnx", retune))

    def rewindow(model):
        for p in model.metadata_props:
            if p.key == "window":
                p.value = str(WINDOW + 2)

    with pytest.raises(OnnxModelError, match=rf"expected float32 \(batch, {WINDOW + 2}, 12\)"):
        OnnxController(_edited(path, tmp_path, "rewindow.onnx", rewindow))


def test_a_static_batch_or_wrong_output_is_refused(exported, tmp_path):
    path = exported["mlp"][1]

    def static_batch(model):
        model.graph.input[0].type.tensor_type.shape.dim[0].dim_value = 1

    with pytest.raises(OnnxModelError, match="symbolic batch"):
        OnnxController(_edited(path, tmp_path, "static.onnx", static_batch))
    # A model with the right metadata but a 2-wide output.
    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    from onnx import TensorProto, helper

    from gustctrl.deploy.metadata import stamp_digest

    graph = helper.make_graph(
        [helper.make_node("ReduceMean", [INPUT_NAME], [OUTPUT_NAME], axes=[1], keepdims=0)],
        "g", [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["b", WINDOW, 12])],
        [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, ["b", 12])])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    helper.set_model_props(model, meta)
    stamp_digest(model)
    onnx.save_model(model, str(tmp_path / "wide.onnx"))
    with pytest.raises(OnnxModelError, match=r"expected float32 \(batch, 1\)"):
        OnnxController(tmp_path / "wide.onnx")


def test_a_policy_with_an_asymmetric_critic_exports_its_actor_alone(tmp_path):
    torch.manual_seed(5)
    policy = ActorCritic(WINDOW, 12, NetworkConfig(encoder="mlp"),
                         variants={"critic": {"state": True}})
    cfg = TrainConfig.from_dict({"name": "cs",
                                 "env": {"plant": "linear", "pivot": "mid", "window": WINDOW},
                                 "network": {"encoder": "mlp"},
                                 "variants": {"critic": {"state": True}}})
    save_checkpoint(tmp_path / "run" / "checkpoint.pt", policy_state(policy, META, cfg))
    ctrl = OnnxController(export_checkpoint(tmp_path / "run", tmp_path / "cs.onnx"))
    x = np.random.default_rng(0).normal(size=(3, WINDOW, 12)).astype(np.float32)
    with torch.no_grad():
        np.testing.assert_allclose(ctrl.predict(x), policy(torch.as_tensor(x)).numpy(),
                                   rtol=1e-5, atol=1e-6)
