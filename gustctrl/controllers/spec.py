"""Controller specs: the small serialisable descriptions that name a controller.

A spec is a dict ``{"type": NAME, **parameters}``. The CLI and config files also accept

- a compact string ``"NAME:key=value,key=value"`` (``"p:kp=60"``, ``"pid:kp=60,ki=5"``,
  ``"none"``); values are parsed as numbers, ``true``/``false``/``none``, or lists with
  ``;`` between items (``"openloop:actions=0;1;2"``);
- a JSON object as a string (``'{"type": "p", "kp": 60}'``);
- ``@path`` or a path ending in ``.json`` to a file holding such an object;
- for a type registered with a positional parameter, its value without the key first:
  ``"onnx:exported/ibpm_mid_three.onnx"`` is ``"onnx:path=exported/ibpm_mid_three.onnx"``
  and ``"policy:run/checkpoint.pt"`` is ``"policy:checkpoint=run/checkpoint.pt"``.

Controller types live in a registry; other modules add theirs with
`register_controller`, either eagerly (a factory) or lazily by import path
(``"package.module:Factory"``) so that, e.g., torch is imported only when a policy is
built. The factory receives the spec's parameters as keyword arguments.

A controller object whose own spec names no registered type (a user's class that follows
the `Controller` protocol) still has a spec, of type ``"object"`` (`object_spec`): the
object travels inside it, pickled, so evaluations can key their cache on it and run it in
worker processes; an object that cannot be pickled runs in this process only and is never
cached. Such specs come only from objects in Python: a spec string or file of type
``"object"`` is refused, since unpickling text from outside would run arbitrary code.
"""

from __future__ import annotations

import base64
import hashlib
import importlib
import json
import math
import pickle
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from gustctrl.controllers.base import Controller

__all__ = [
    "OBJECT_TYPE",
    "canonical_spec",
    "controller_factory",
    "controller_from_spec",
    "describe_spec",
    "format_spec",
    "object_spec",
    "parse_spec",
    "parse_value",
    "register_controller",
    "registered_types",
]

Factory = Callable[..., Controller]

_REGISTRY: dict[str, Factory | str] = {}
_ALIASES: dict[str, str] = {}
#: The parameter a bare first value of a compact spec stands for, per type.
_POSITIONAL: dict[str, str] = {}


def register_controller(name: str, factory: Factory | str | None = None, *,
                        aliases: tuple[str, ...] = (), replace: bool = False,
                        positional: str | None = None
                        ) -> Factory | str | Callable[[Factory | str], Factory | str]:
    """Register a controller type; usable as a decorator on a class or factory.

    Parameters
    ----------
    name : str
        The spec's ``type`` (lower case, no ``:`` or ``,``).
    factory : callable or str, optional
        Called with the spec's parameters as keyword arguments; a string
        ``"module:attr"`` is imported on first use.
    aliases : tuple of str
        Other names accepted for the same type.
    replace : bool
        Allow re-registering an existing name (otherwise ValueError).
    positional : str, optional
        The parameter that a compact spec may give as a bare first value
        (``"onnx:FILE"`` for ``"onnx:path=FILE"``).
    """
    key = _check_name(name)
    _ensure_builtin()  # so that a clash with a built-in name is caught, not silent

    def _register(obj: Factory | str) -> Factory | str:
        taken = [n for n in (key, *aliases) if n in _REGISTRY or n in _ALIASES]
        if taken and not replace:
            raise ValueError(f"controller type(s) {taken} already registered; pass replace=True")
        _REGISTRY[key] = obj
        if positional is not None:
            _POSITIONAL[key] = positional
        else:
            _POSITIONAL.pop(key, None)
        for alias in aliases:
            _ALIASES[_check_name(alias)] = key
        return obj

    if factory is None:
        return _register
    return _register(factory)


def registered_types() -> list[str]:
    """Names of the registered controller types (not counting aliases)."""
    _ensure_builtin()
    return sorted(_REGISTRY)


def parse_spec(spec: str | Mapping[str, Any] | Path) -> dict[str, Any]:
    """Turn any accepted spec form into a dict ``{"type": ..., **params}`` (not validated)."""
    if isinstance(spec, Path):
        return _refuse_object(_load_file(spec), spec)
    if isinstance(spec, Mapping):
        out = dict(spec)
        if "type" not in out:
            raise ValueError(f"a controller spec needs a 'type' key, got keys {sorted(out)}")
        return out
    if not isinstance(spec, str):
        raise TypeError(f"controller spec must be a str, dict or Path, got {type(spec).__name__}")
    text = spec.strip()
    if not text:
        raise ValueError("empty controller spec")
    if text.startswith("{"):
        try:
            return _refuse_object(parse_spec(json.loads(text)), spec)
        except json.JSONDecodeError as exc:
            raise ValueError(f"controller spec is not valid JSON: {exc}") from None
    if text.startswith("@") or text.endswith(".json"):
        return _refuse_object(_load_file(Path(text.lstrip("@"))), spec)
    name, _, rest = text.partition(":")
    out: dict[str, Any] = {"type": name.strip().lower()}
    _refuse_object(out, spec)
    _ensure_builtin()
    positional = _POSITIONAL.get(_ALIASES.get(out["type"], out["type"]))
    for i, item in enumerate(filter(None, (s.strip() for s in rest.split(",")))):
        key, eq, value = item.partition("=")
        if not eq and i == 0 and positional is not None:
            out[positional] = item  # a path stays a string, never a number
            continue
        if not eq or not key.strip():
            hint = (f" (a bare value is allowed only first, for {positional})"
                    if positional is not None else "")
            raise ValueError(f"controller spec {spec!r}: expected key=value, got {item!r}{hint}")
        out[key.strip()] = parse_value(value.strip())
    return out


def canonical_spec(spec: str | Mapping[str, Any] | Path | Controller) -> dict[str, Any]:
    """The full spec of the controller a spec builds (all defaults filled in).

    Two specs that build the same controller (``"p:kp=60"`` and ``{"type": "p",
    "kp": 60.0}``) have the same canonical spec; evaluation caches are keyed on it.
    """
    if _is_controller(spec):
        own = spec.spec()
        if not _is_registered(own):
            return object_spec(spec)
        return json.loads(json.dumps(own))
    return json.loads(json.dumps(controller_from_spec(spec).spec()))


#: The spec type of a controller object whose own spec names no registered type.
OBJECT_TYPE = "object"
# Objects that cannot be pickled, by reference: kept alive here, so their id is never
# reused while a spec naming it exists.
_LOCAL_OBJECTS: dict[str, Controller] = {}


def object_spec(controller: Controller) -> dict[str, Any]:
    """The ``"object"`` spec of a controller object (see the module docstring).

    Returns ``{"type": "object", "class": "module.Class", "spec": <its own spec>,
    "pickle": <base64>, "portable": bool}``; ``portable`` says whether a spawned worker can
    import the class (not one defined in ``__main__``). An object that cannot be pickled
    gets ``"ref"`` instead of ``"pickle"``: usable in this process only.
    """
    if not _is_controller(controller):
        raise TypeError(f"expected a controller (an object with __call__, reset and spec), "
                        f"got {type(controller).__name__}")
    cls = type(controller)
    try:
        own = json.loads(json.dumps(controller.spec(), default=str))
    except (TypeError, ValueError):
        own = {}
    out: dict[str, Any] = {"type": OBJECT_TYPE, "class": f"{cls.__module__}.{cls.__qualname__}",
                           "spec": own}
    try:
        blob = pickle.dumps(controller, protocol=4)
    except Exception:  # a lambda, a lock, an open file...: this process only
        ref = hashlib.sha256(f"{id(controller)}:{out['class']}".encode()).hexdigest()[:16]
        _LOCAL_OBJECTS[ref] = controller
        return {**out, "ref": ref}
    portable = cls.__module__ != "__main__" and "<locals>" not in cls.__qualname__
    return {**out, "pickle": base64.b64encode(blob).decode("ascii"), "portable": portable}


def _object_factory(**params: Any) -> Controller:
    if "pickle" in params:
        return pickle.loads(base64.b64decode(params["pickle"]))
    ref = params.get("ref")
    if ref in _LOCAL_OBJECTS:
        return _LOCAL_OBJECTS[ref]
    raise ValueError(f"controller object {params.get('class', '?')!r} cannot be pickled, so it "
                     "runs only in the process that made it (use one worker)")


def _is_registered(spec: Any) -> bool:
    if not isinstance(spec, Mapping) or "type" not in spec:
        return False
    _ensure_builtin()
    kind = str(spec["type"]).lower()
    return _ALIASES.get(kind, kind) in _REGISTRY


def controller_factory(kind: str) -> Factory:
    """The factory registered for a controller type (imported if registered lazily)."""
    return _lookup(str(kind).lower())


def controller_from_spec(spec: str | Mapping[str, Any] | Path) -> Controller:
    """Build a controller from a spec (any form accepted by `parse_spec`)."""
    params = parse_spec(spec)
    kind = str(params.pop("type")).lower()
    factory = _lookup(kind)
    try:
        return factory(**params)
    except TypeError as exc:
        raise ValueError(f"bad parameters for controller type {kind!r}: {exc}") from None


def format_spec(spec: Mapping[str, Any] | Controller) -> str:
    """The compact string form (``"p:kp=60"``), or compact JSON when values are nested.

    Parameters equal to None are left out, so the string stays short; the result parses
    back to the same controller.
    """
    d = dict(spec.spec() if _is_controller(spec) else spec)
    kind = d.pop("type")
    if kind == OBJECT_TYPE:  # the class, not the pickle it carries
        return f"{OBJECT_TYPE}:{d.get('class', '?')}"
    parts = []
    for key, value in d.items():
        if value is None:
            continue
        if isinstance(value, bool):
            parts.append(f"{key}={'true' if value else 'false'}")
        elif isinstance(value, int | float):
            parts.append(f"{key}={_fmt_number(value)}")
        elif isinstance(value, list) and all(isinstance(v, int | float) and not isinstance(v, bool)
                                             for v in value) and value:
            parts.append(f"{key}=" + ";".join(_fmt_number(v) for v in value))
        elif isinstance(value, str) and not any(c in value for c in ",=;:{}") and value:
            parts.append(f"{key}={value}")
        else:
            return json.dumps({"type": kind, **d}, separators=(",", ":"))
    return kind + (":" + ",".join(parts) if parts else "")


def describe_spec(spec: Mapping[str, Any]) -> str:
    """A short human label for a (canonical) spec: ``"P (Kp=60)"``, ``"no control"``."""
    kind = spec.get("type", "?")
    if kind == "none":
        return "no control"
    if kind == "p":
        return f"P (Kp={spec['kp']:g})"
    if kind == "pid":
        return f"PID (Kp={spec['kp']:.3g}, Ki={spec['ki']:.3g}, Kd={spec['kd']:.3g})"
    if kind == "linear":
        n = len(spec.get("A") or [])
        return f"linear ({n} states, inputs {','.join(spec.get('inputs', ['error']))})"
    if kind == "openloop":
        return "open loop"
    if kind in ("onnx", "policy"):
        source = spec.get("path") or spec.get("checkpoint") or ""
        return f"RL ({Path(str(source)).stem or kind})"
    if kind == OBJECT_TYPE:
        return str(spec.get("class", kind)).rsplit(".", 1)[-1]
    return str(kind)


# -- internals -------------------------------------------------------------------------
def _refuse_object(params: dict[str, Any], source: Any) -> dict[str, Any]:
    if str(params.get("type", "")).lower() == OBJECT_TYPE:
        raise ValueError(f"controller spec {str(source)[:60]!r}: type {OBJECT_TYPE!r} is made "
                         "only from a controller object in Python, not from text or a file")
    return params


def _is_controller(obj: Any) -> bool:
    return callable(obj) and hasattr(obj, "spec") and hasattr(obj, "reset")


def _check_name(name: str) -> str:
    key = str(name).strip().lower()
    if not key or any(c in key for c in ":,={}@ "):
        raise ValueError(f"controller type name must be a plain word, got {name!r}")
    return key


def _lookup(kind: str) -> Factory:
    _ensure_builtin()
    key = _ALIASES.get(kind, kind)
    if key not in _REGISTRY:
        raise ValueError(f"unknown controller type {kind!r}; known types: {registered_types()} "
                         f"(aliases: {sorted(_ALIASES)})")
    factory = _REGISTRY[key]
    if isinstance(factory, str):
        module, _, attr = factory.partition(":")
        try:
            factory = importlib.import_module(module)
            for part in attr.split("."):
                factory = getattr(factory, part)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"controller type {kind!r} is registered as {_REGISTRY[key]!r}, "
                             f"which cannot be imported: {exc}") from None
        _REGISTRY[key] = factory
    return factory


def parse_value(text: str) -> Any:
    """Parse one spec value: int, float, true/false, none, or a ;-separated list."""
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    if ";" in text:
        return [parse_value(v) for v in text.split(";") if v.strip()]
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def _fmt_number(v: float) -> str:
    if isinstance(v, float) and math.isfinite(v) and v == int(v) and abs(v) < 1e15:
        return str(int(v))
    return repr(v)


def _load_file(path: Path) -> dict[str, Any]:
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ValueError(f"cannot read controller spec file {str(path)!r}: {exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"controller spec file {str(path)!r} is not valid JSON: {exc}") from None
    if isinstance(data, Mapping) and "controller" in data and "type" not in data:
        data = data["controller"]
    return parse_spec(data)


_BUILTIN_DONE = False


def _ensure_builtin() -> None:
    """Register the built-in types on first use (keeps import order free of cycles)."""
    global _BUILTIN_DONE
    if _BUILTIN_DONE:
        return
    _BUILTIN_DONE = True
    from gustctrl.controllers.basic import PID, NoControl, OpenLoop, P

    for name, factory, aliases, positional in (
        ("none", NoControl, ("nocontrol", "no", "zero"), None),
        ("p", P, (), None),
        ("pid", PID, (), None),
        ("openloop", OpenLoop, ("open-loop", "open"), None),
        ("linear", "gustctrl.controllers.linear:LinearController.from_params", ("ss", "lti"),
         None),
        # Trained policies: imported (torch included) only when a spec names one.
        ("policy", "gustctrl.rl.policy_controller:PolicyController.from_checkpoint", (),
         "checkpoint"),
        # Exported policies: onnxruntime only, no torch.
        ("onnx", "gustctrl.deploy.runtime:OnnxController", (), "path"),
        # A user's controller object, carried inside its spec (see `object_spec`).
        (OBJECT_TYPE, _object_factory, (), None),
    ):
        if name not in _REGISTRY:
            register_controller(name, factory, aliases=aliases, positional=positional)
