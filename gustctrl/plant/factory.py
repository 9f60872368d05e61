"""Plants by kind: the one factory every layer above the plants builds them with.

A plant kind is ``"linear"`` (`gustctrl.plant.linear.LinearPlant`), ``"ibpm"``
(`gustctrl.plant.ibpm.IBPMPlant`) or ``"package.module:factory"`` for any other
callable ``factory(pivot=..., **options)``. `make_plant` builds one plant;
`make_plant_batch` builds ``batch`` of them behind the batch interface
(`gustctrl.plant.base.PlantBatch`): one `BatchedIBPMPlant` for ``"ibpm"``, whose plates
march in one batched solver call, and a `PlantList` of single plants otherwise.

"Which plant" has one description, `PlantSpec` (kind, pivot, options): the evaluator
builds its plants from one, a training configuration's environment gives one
(`gustctrl.rl.config.EnvConfig.plant_spec`), and a trained policy's ``plant_meta``
records the plant it ran on as one (`plant_record`), whose options are the plant's typed
settings in full (`IBPMConfig.to_dict` for the IBPM plant). `plant_settings` checks a
kind's options through those typed settings (unknown or invalid keys refused by name)
before anything expensive is built.

The plant modules are imported only when their kind is asked for: the IBPM plant brings
torch, which the deployment path of a linear plant must not load.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gustctrl.plant.base import Plant, PlantBatch, PlantList, pivot_offset

__all__ = ["PLANT_KINDS", "PlantSpec", "make_plant", "make_plant_batch", "plant_record",
           "plant_settings", "recorded_plant"]

#: The built-in plant kinds and the classes they name.
PLANT_KINDS = {"linear": "gustctrl.plant.linear:LinearPlant",
               "ibpm": "gustctrl.plant.ibpm:IBPMPlant"}
_BATCHED = {"ibpm": "gustctrl.plant.ibpm:BatchedIBPMPlant"}
#: The typed settings of the kinds that have them (importable without torch).
_SETTINGS = {"ibpm": "gustctrl.plant.ibpm_config:IBPMConfig"}


def _import(kind: str, target: str) -> Callable[..., Any]:
    module, _, attr = target.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except ModuleNotFoundError as exc:
        raise RuntimeError(f"plant kind {kind!r} needs {module}, which is not available "
                           f"({exc}); is that part of gustctrl installed?") from None
    except AttributeError:
        raise RuntimeError(f"plant kind {kind!r}: {module} has no {attr!r}") from None


def _options(sensor_positions: Sequence[float] | None, options: dict[str, Any]
             ) -> dict[str, Any]:
    if sensor_positions is not None:
        options["sensor_positions"] = np.asarray(sensor_positions, dtype=float)
    return options


def make_plant(plant: str | Callable[..., Plant] = "ibpm", pivot: str | float = "mid", *,
               sensor_positions: Sequence[float] | None = None, **options: Any) -> Plant:
    """Build one plant.

    Parameters
    ----------
    plant : str or callable
        A kind (``"linear"``, ``"ibpm"``, ``"package.module:factory"``) or a factory.
    pivot : {"mid", "quarter"} or float
        Pitch axis, or its offset d from mid-chord (chords, positive aft).
    sensor_positions : sequence of float, optional
        Pressure-tap positions along the chord; default the paper's (the plant's own).
    **options
        Passed to the plant's constructor (``dtype="float32"``, ``model="br"``...).

    Returns
    -------
    Plant
        Checked to be a `Plant` with the pivot asked for.
    """
    kwargs = _options(sensor_positions, dict(options))
    if callable(plant):
        made = plant(pivot=pivot, **kwargs)
    elif isinstance(plant, str):
        if plant in PLANT_KINDS:
            target = PLANT_KINDS[plant]
        elif ":" in plant:
            target = plant
        else:
            raise ValueError("plant kind must be 'linear', 'ibpm' or 'module:factory', "
                             f"got {plant!r}")
        made = _import(plant, target)(pivot=pivot, **kwargs)
    else:
        raise TypeError(f"plant must be a kind string or a callable, got {plant!r}")
    if not isinstance(made, Plant):
        raise TypeError(f"plant {plant!r} built a {type(made).__name__}, not a Plant")
    if not math.isclose(made.pivot, pivot_offset(pivot), abs_tol=1e-12):
        raise ValueError(f"plant {plant!r} built pivot {made.pivot}, asked for {pivot!r}")
    return made


def make_plant_batch(plant: str | Callable[..., Plant], pivot: str | float, batch: int, *,
                     sensor_positions: Sequence[float] | None = None,
                     **options: Any) -> PlantBatch:
    """Build ``batch`` plants behind the batch interface (see the module docstring).

    Parameters are those of `make_plant`, and ``batch``, the number of slots. A kind
    with a batched implementation (``"ibpm"``) gets it; any other plant is built
    ``batch`` times and stepped one after another.
    """
    if isinstance(batch, bool) or not isinstance(batch, int | np.integer) or batch < 1:
        raise ValueError(f"batch must be a positive integer, got {batch!r}")
    if isinstance(plant, str) and plant in _BATCHED:
        cls = _import(plant, _BATCHED[plant])
        return cls(batch=int(batch), pivot=pivot, **_options(sensor_positions, dict(options)))
    return PlantList([make_plant(plant, pivot, sensor_positions=sensor_positions, **options)
                      for _ in range(int(batch))])


def plant_settings(plant: str | Callable[..., Plant] = "ibpm", pivot: str | float = "mid", *,
                   sensor_positions: Sequence[float] | None = None,
                   **options: Any) -> Any | None:
    """The typed settings a plant of kind ``plant`` would be built from, checked.

    For ``"ibpm"`` the `gustctrl.plant.ibpm_config.IBPMConfig` of ``pivot``,
    ``sensor_positions`` and ``options`` (and its solver's `FlowConfig`, so Re, dt and
    the Courant limit are checked too), built without torch or any solver set-up. For
    ``"linear"`` the keywords are checked against `LinearPlant`'s and the plant is built
    (it costs milliseconds), so its own checks apply; None is returned, as for a
    ``"module:factory"`` kind or a factory, which are not checked.

    Raises
    ------
    ValueError
        Naming an unknown option (with the valid ones) or an invalid value.
    """
    kwargs = _options(sensor_positions, dict(options))
    if not isinstance(plant, str) or plant not in PLANT_KINDS:
        return None
    if plant in _SETTINGS:
        cls = _import(plant, _SETTINGS[plant])
        valid = {f.name for f in dataclasses.fields(cls)}
    else:
        valid = set(inspect.signature(_import(plant, PLANT_KINDS[plant])).parameters)
    unknown = sorted(set(kwargs) - (valid - {"pivot"}))
    if unknown:
        raise ValueError(f"unknown key(s) {unknown} for the {plant} plant; valid keys: "
                         f"{sorted(valid - {'pivot'})}")
    try:
        if plant in _SETTINGS:
            settings = cls.from_dict({"pivot": pivot, **kwargs})
            settings.flow()
            return settings
        make_plant(plant, pivot, **kwargs)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{plant} plant: {exc}") from None
    return None


@dataclass(frozen=True)
class PlantSpec:
    """A picklable recipe for a plant: ``make_plant(kind, pivot, **options)``."""

    kind: str = "ibpm"
    pivot: str | float = "mid"
    options: Mapping[str, Any] = field(default_factory=dict)

    def __call__(self) -> Plant:
        return make_plant(self.kind, self.pivot, **dict(self.options))

    def batch(self, n: int) -> PlantBatch:
        """``n`` such plants behind the batch interface (`make_plant_batch`)."""
        return make_plant_batch(self.kind, self.pivot, n, **dict(self.options))

    def settings(self) -> Any | None:
        """The plant's typed settings, checked (`plant_settings`): an `IBPMConfig` for
        the IBPM plant, None for a kind without typed settings."""
        return plant_settings(self.kind, self.pivot, **dict(self.options))

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "pivot": self.pivot, "options": dict(self.options)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PlantSpec:
        """The recipe `to_dict` wrote (a `plant_record`); ValueError naming what is
        missing or not a plant kind."""
        if not isinstance(d, Mapping) or not isinstance(d.get("kind"), str) \
                or not isinstance(d.get("options", {}), Mapping):
            raise ValueError(f"a plant record needs 'kind' (a string), 'pivot' and "
                             f"'options' (an object), got {d!r}")
        return cls(d["kind"], d.get("pivot", "mid"), dict(d.get("options", {})))


def plant_record(plant: Plant | PlantBatch) -> dict[str, Any] | None:
    """The `PlantSpec` dict of a built plant whose settings are typed (its options the
    settings in full, `IBPMConfig.to_dict`), or None for one without: what a trained
    policy's ``plant_meta`` records, and `PlantSpec.from_dict` reads back."""
    settings = getattr(plant, "settings", None)
    for kind, target in _SETTINGS.items():
        if isinstance(settings, _import(kind, target)):
            options = settings.to_dict()
            pivot = options.pop("pivot")
            return PlantSpec(kind, pivot, options).to_dict()
    return None


def recorded_plant(plant_meta: Mapping[str, Any]) -> PlantSpec | None:
    """The plant a trained policy's ``plant_meta`` records (`plant_record`), checked
    through its typed settings; None when it records none (written before the record
    existed, or a plant without typed settings). ValueError naming what is wrong."""
    record = plant_meta.get("plant")
    if record is None:
        return None
    spec = PlantSpec.from_dict(record)
    spec.settings()
    return spec
