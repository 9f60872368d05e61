"""Damaged files on disk are detected on next use: every cache kind and exported ONNX models.

Each cache entry kind (LGF table, developed flow, recorded response, evaluation metrics)
is truncated, bit-flipped or edited and then used again: it must be recomputed, with a
`CacheWarning` naming the file, and give the undamaged result. An ONNX file with a flipped
weight byte or a truncation is refused in one line. Also: the shared cache root, the lock
that makes a second evaluation wait for the first, and the runtime part of the key.
"""

import shutil
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import onnx
import pytest

from gustctrl import cache
from gustctrl.cache import CacheWarning
from gustctrl.evaluation import Evaluator, PlantSpec, evaluate
from gustctrl.flow import Grid
from gustctrl.flow.lgf import lgf_table
from gustctrl.plant.ibpm import developed_flow
from gustctrl.plant.linear import LinearPlant
from gustctrl.studies.responses import record

TOY = PlantSpec("test_sim_plants:toy_factory", "mid")
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def root(tmp_path, monkeypatch):
    monkeypatch.setenv("GUSTCTRL_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _flip(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) * 2 // 3] ^= 0x10  # inside the payload, past the header
    path.write_bytes(bytes(data))


DAMAGE = {"truncate": _truncate, "flip": _flip}


def _only(folder: Path, pattern: str) -> Path:
    (path,) = folder.glob(pattern)
    return path


def _used_again(path: Path, use):
    """``use()`` after damage: it must warn once, naming ``path``."""
    with pytest.warns(CacheWarning, match=path.name) as caught:
        value = use()
    assert len([w for w in caught if issubclass(w.category, CacheWarning)]) == 1
    return value


def test_one_root_with_named_subfolders(root, monkeypatch):
    assert cache.cache_dir() == root and cache.cache_dir("lgf") == root / "lgf"
    monkeypatch.delenv("GUSTCTRL_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(root.parent / "xdg"))
    assert cache.cache_dir("evaluation") == root.parent / "xdg" / "gustctrl" / "evaluation"
    from gustctrl.cli._common import default_cache_dir
    from gustctrl.flow.lgf import cache_dir

    assert default_cache_dir() == cache.cache_dir("evaluation") and cache_dir() == cache.cache_dir()
    with pytest.raises(ValueError, match="unknown cache subfolder"):
        cache.cache_dir("nope")


@pytest.mark.parametrize("damage", DAMAGE)
def test_lgf_table(root, damage):
    fresh = lgf_table(24, 24)
    path = _only(root / "lgf", "*.npz")
    DAMAGE[damage](path)
    np.testing.assert_array_equal(_used_again(path, lambda: lgf_table(24, 24)), fresh)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CacheWarning)  # rewritten: the next read is clean
        np.testing.assert_array_equal(lgf_table(24, 24), fresh)


@pytest.mark.slow
@pytest.mark.parametrize("damage", DAMAGE)
def test_developed_flow(root, damage):
    kw = dict(grid=Grid((-1.0, 1.5), (-0.6, 0.6), 0.05), dt=0.025, warmup_time=1.05)
    state, report = developed_flow(**kw)
    path = _only(root / "developed", "*.npz")
    DAMAGE[damage](path)
    again, report2 = _used_again(path, lambda: developed_flow(**kw))
    np.testing.assert_array_equal(again.omega, state.omega)
    assert report2 == report and len(report["state_sha256"]) == 64


def test_developed_flow_from_an_old_plain_npz_is_not_trusted(root):
    kw = dict(grid=Grid((-1.0, 1.5), (-0.6, 0.6), 0.05), dt=0.025, warmup_time=1.05)
    state, _ = developed_flow(**kw)
    path = _only(root / "developed", "*.npz")
    state.save(path)  # a valid flow state, but without the checksum header
    np.testing.assert_array_equal(_used_again(path, lambda: developed_flow(**kw))[0].omega,
                                  state.omega)


@pytest.mark.parametrize("damage", DAMAGE)
def test_recorded_response(root, damage):
    plant = LinearPlant()
    actions = np.sin(np.arange(40) / 5.0)
    first = record(plant, actions, use_cache=True)
    path = _only(root / "responses", "*.npz")
    DAMAGE[damage](path)
    again = _used_again(path, lambda: record(plant, actions, use_cache=True))
    np.testing.assert_array_equal(again.cl, first.cl)


def _edit_reward(path: Path) -> None:
    # a record that still parses, with a checksum header, but a changed value
    text = path.read_text()
    path.write_text(text.replace('"reward": ', '"reward": 1', 1))


EVAL_DAMAGE = {
    **DAMAGE,
    "edited-reward": _edit_reward,
    "empty-metrics": lambda p: p.write_text('{"metrics": {}}'),
    "valid-header-wrong-schema": lambda p: cache.write_entry(p, cache.encode_json(
        {"metrics": {}})),
}


@pytest.mark.parametrize("damage", EVAL_DAMAGE)
def test_evaluation_entry(root, damage):
    kw = dict(n_workers=1, cache_dir=root / "evaluation", progress=False)
    first = evaluate("p:kp=5", "single-1", TOY, **kw)
    assert first.n_simulated == 1
    path = _only(root / "evaluation", "*/*.json")
    EVAL_DAMAGE[damage](path)
    again = _used_again(path, lambda: evaluate("p:kp=5", "single-1", TOY, **kw))
    assert again.n_simulated == 1 and again.per_case == first.per_case
    assert evaluate("p:kp=5", "single-1", TOY, **kw).n_simulated == 0


def test_a_second_evaluation_waits_for_the_first_and_reads_its_result(root):
    kw = dict(n_workers=1, cache_dir=root / "evaluation", progress=False)
    first = evaluate("p:kp=5", "single-2", TOY, **kw)
    entries = {p: p.read_bytes() for p in (root / "evaluation").glob("*/*.json")}
    assert len(entries) == 2
    # Play the first evaluation: hold the entries' locks with the entries not yet written.
    for p in entries:
        p.unlink()
    locks = [cache.entry_lock(p) for p in entries]
    for lock in locks:
        lock.acquire()
    out = {}
    second = threading.Thread(target=lambda: out.update(
        r=evaluate("p:kp=5", "single-2", TOY, **kw)))
    second.start()
    time.sleep(0.5)
    assert second.is_alive()  # waiting for the locks, not simulating
    for p, data in entries.items():
        p.write_bytes(data)
    for lock in locks:
        lock.release()
    second.join(30)
    assert out["r"].n_simulated == 0 and out["r"].per_case == first.per_case


def test_the_key_holds_the_thread_settings(root, monkeypatch):
    kw = dict(n_workers=1, cache_dir=root / "evaluation", progress=False)
    with Evaluator(TOY, **kw) as ev:
        key = ev.runtime_key
    assert {"machine", "threads", "cpus"} <= set(key)
    assert evaluate("p:kp=5", "single-1", TOY, **kw).n_simulated == 1
    monkeypatch.setenv("OMP_NUM_THREADS", "7")
    assert evaluate("p:kp=5", "single-1", TOY, **kw).n_simulated == 1


# -- exported ONNX --------------------------------------------------------------------------
@pytest.fixture
def model(tmp_path):
    path = tmp_path / "model.onnx"
    shutil.copy(REPO / "exported" / "linear_mid_single.onnx", path)
    return path


def _flip_a_weight(path: Path) -> None:
    proto = onnx.load(str(path))
    weight = max(proto.graph.initializer, key=lambda t: len(t.raw_data)).raw_data
    data = bytearray(path.read_bytes())
    at = bytes(data).index(weight) + len(weight) // 2
    data[at] ^= 0x01
    path.write_bytes(bytes(data))


def test_shipped_models_carry_a_graph_digest(model):
    from gustctrl.deploy.metadata import DIGEST_KEY, graph_sha256

    for path in sorted((REPO / "exported").glob("*.onnx")):
        proto = onnx.load(str(path))
        meta = {p.key: p.value for p in proto.metadata_props}
        assert meta[DIGEST_KEY] == graph_sha256(proto), path.name


@pytest.mark.parametrize("damage", ["flip-weight", "truncate"])
def test_damaged_onnx_is_refused_in_one_line(model, damage, capsys):
    from gustctrl.cli import main
    from gustctrl.deploy.runtime import OnnxController, OnnxModelError

    OnnxController(model)
    (_flip_a_weight if damage == "flip-weight" else _truncate)(model)
    if damage == "flip-weight":
        onnx.checker.check_model(onnx.load(str(model)), full_check=True)  # still "valid"
    with pytest.raises(OnnxModelError, match=r"model\.onnx"):
        OnnxController(model)
    rc = main(["simulate", "--plant", "linear", "--controller", f"onnx:path={model}",
               "--out", str(model.parent / "out"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "Traceback" not in err and len(err.splitlines()) == 1
    assert "model.onnx" in err


def test_onnx_without_a_digest_is_refused_unless_trusted(model, monkeypatch):
    from gustctrl.deploy.metadata import DIGEST_KEY
    from gustctrl.deploy.runtime import OnnxController, OnnxModelError

    proto = onnx.load(str(model))
    keep = [p for p in proto.metadata_props if p.key != DIGEST_KEY]
    del proto.metadata_props[:]
    proto.metadata_props.extend(keep)
    onnx.save_model(proto, str(model))
    monkeypatch.delenv("GUSTCTRL_TRUST_UNSIGNED", raising=False)
    with pytest.raises(OnnxModelError, match=f"no {DIGEST_KEY}.*--trust-unsigned"):
        OnnxController(model)
    with pytest.warns(UserWarning, match=f"no {DIGEST_KEY}"):
        OnnxController(model, trust_unsigned=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        OnnxController(model, trust_unsigned=True)  # once per file
    monkeypatch.setenv("GUSTCTRL_TRUST_UNSIGNED", "1")  # what --trust-unsigned sets
    OnnxController(model)
    with pytest.raises(OnnxModelError, match="no "):
        OnnxController(model, trust_unsigned=False)  # an explicit False wins
