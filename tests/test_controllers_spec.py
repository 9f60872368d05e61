"""Controller specs: parsing, serialisation round trips, the registry, canonical forms."""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
from test_sim_plants import ToyPlant

from gustctrl.controllers import (
    PID,
    LinearController,
    OpenLoop,
    P,
    canonical_spec,
    controller_from_spec,
    format_spec,
    parse_spec,
    register_controller,
    registered_types,
)
from gustctrl.controllers.basic import NoControl
from gustctrl.gusts import Gust, GustSequence
from gustctrl.sim import simulate

GUSTS = GustSequence((Gust(Dy=0.7, t0=0.5),))


def test_parse_compact_strings():
    assert parse_spec("p:kp=60") == {"type": "p", "kp": 60}
    assert parse_spec(" PID : kp=1.5, ki=2e-1 ,bumpless=false,limits=none") == {
        "type": "pid", "kp": 1.5, "ki": 0.2, "bumpless": False, "limits": None}
    assert parse_spec("openloop:actions=0;1.5;-2") == {"type": "openloop",
                                                        "actions": [0, 1.5, -2]}
    assert parse_spec("none") == {"type": "none"}
    assert parse_spec('{"type": "p", "kp": 3}') == {"type": "p", "kp": 3}
    with pytest.raises(ValueError, match="key=value"):
        parse_spec("p:kp")
    with pytest.raises(ValueError, match="type"):
        parse_spec({"kp": 1})
    with pytest.raises(ValueError, match="JSON"):
        parse_spec("{not json")


def test_spec_file(tmp_path):
    path = tmp_path / "ctrl.json"
    path.write_text(json.dumps({"controller": {"type": "p", "kp": 4}}))
    assert controller_from_spec(f"@{path}").kp == 4.0
    assert controller_from_spec(str(path)).kp == 4.0
    with pytest.raises(ValueError, match="cannot read"):
        controller_from_spec(str(tmp_path / "missing.json"))


@pytest.mark.parametrize("controller", [
    NoControl(),
    P(60.0),
    P(3.0, cl_ref=[0.0, 0.1, 0.2], dt_control=0.03),
    PID(12.5, ki=3.0, kd=0.25, tf=0.05, cl_ref=0.1),
    PID(1.0, ki=1.0, limits=(-5.0, 5.0), bumpless=False),
    OpenLoop([1.0, 2.0, -0.5], fill=0.25),
    LinearController(control.tf([0.5, 0.1], [1.0, -0.8], 0.03), inputs=["error"]),
    LinearController(control.ss([[0.5]], [[1.0, 0.0]], [[2.0]], [[0.0, 1.0]], 0.03),
                     inputs=["cl", "alpha"]),
])
def test_round_trip_builds_the_same_controller(controller):
    spec = controller.spec()
    text = json.dumps(spec)  # serialisable
    rebuilt = controller_from_spec(json.loads(text))
    assert rebuilt.spec() == spec
    string = format_spec(controller)
    assert controller_from_spec(string).spec() == spec
    a = simulate(ToyPlant(), controller, GUSTS)
    b = simulate(ToyPlant(), rebuilt, GUSTS)
    assert np.array_equal(a.commanded, b.commanded)


def test_canonical_spec_identifies_equivalent_forms():
    assert canonical_spec("p:kp=60") == canonical_spec({"type": "p", "kp": 60.0})
    assert canonical_spec("pid:kp=2,ki=1") == canonical_spec(PID(2.0, ki=1.0))
    assert canonical_spec("p:kp=60") != canonical_spec("p:kp=61")
    assert format_spec({"type": "p", "kp": 60.0, "cl_ref": 0.0, "dt_control": None}) == \
        "p:kp=60,cl_ref=0"


def test_transfer_function_spec_form():
    c = controller_from_spec({"type": "linear", "num": [0.5], "den": [1.0, -0.5], "dt": 0.03})
    assert isinstance(c, LinearController)
    assert c.dt_control == 0.03
    with pytest.raises(ValueError, match="num, den"):
        controller_from_spec({"type": "linear", "num": [1.0], "D": [[1.0]], "A": [[1.0]],
                              "dt": 0.03})


def test_unknown_type_and_bad_parameters():
    with pytest.raises(ValueError, match="known types"):
        controller_from_spec("nonsense:kp=1")
    with pytest.raises(ValueError, match="bad parameters"):
        controller_from_spec("p:gain=1")
    with pytest.raises(ValueError, match="kp"):
        controller_from_spec("p:kp=nan")


def test_callable_reference_is_not_serialisable():
    with pytest.raises(TypeError, match="callable cl_ref"):
        P(1.0, cl_ref=lambda t: 0.1 * t).spec()


class _Doubler(P):
    type_name = "doubled_p_test"

    def __init__(self, kp: float) -> None:
        super().__init__(2 * kp)
        self._given = kp

    def spec(self):
        return {"type": self.type_name, "kp": self._given}


def test_registry_accepts_new_types_eagerly_and_lazily():
    register_controller("doubled_p_test", _Doubler, aliases=("dpt",))
    assert "doubled_p_test" in registered_types()
    assert controller_from_spec("dpt:kp=3").kp == 6.0
    register_controller("lazy_p_test", "gustctrl.controllers.basic:P")
    assert controller_from_spec("lazy_p_test:kp=2").kp == 2.0
    with pytest.raises(ValueError, match="already registered"):
        register_controller("p", P)
    register_controller("broken_test", "gustctrl.no_such_module:Thing")
    with pytest.raises(ValueError, match="cannot be imported"):
        controller_from_spec("broken_test")
    with pytest.raises(ValueError, match="plain word"):
        register_controller("bad:name", P)


def test_positional_first_value_for_file_types():
    # "onnx:FILE" and "policy:FILE" name the file without its key; the value stays a
    # string (a file called "1e3" is not a number), and only the first item may be bare.
    assert parse_spec("onnx:exported/m.onnx,threads=2") == {
        "type": "onnx", "path": "exported/m.onnx", "threads": 2}
    assert parse_spec("policy:1e3") == {"type": "policy", "checkpoint": "1e3"}
    assert parse_spec("policy:checkpoint=run/c.pt") == {"type": "policy",
                                                        "checkpoint": "run/c.pt"}
    with pytest.raises(ValueError, match="only first, for path"):
        parse_spec("onnx:threads=2,m.onnx")
    with pytest.raises(ValueError, match="key=value"):
        parse_spec("p:60")  # P has no positional parameter
    register_controller("positional_test", lambda name: NoControl(), positional="name")
    assert parse_spec("positional_test:x.bin") == {"type": "positional_test", "name": "x.bin"}
    assert isinstance(controller_from_spec("positional_test:x.bin"), NoControl)
