"""Plants by kind: the one factory every layer above the plants builds them with.

A plant kind is ``"linear"`` (`gustctrl.plant.linear.LinearPlant`), ``"ibpm"``
(`gustctrl.plant.ibpm.IBPMPlant`) or ``"package.module:factory"`` for any other
callable ``factory(pivot=..., **options)``. `make_plant` builds one plant;
`make_plant_batch` builds ``batch`` of them behind the batch interface
(`gustctrl.plant.base.PlantBatch`): one `BatchedIBPMPlant` for ``"ibpm"``, whose plates
march in one batched solver call, and a `PlantList` of single plants otherwise.

The plant modules are imported only when their kind is asked for: the IBPM plant brings
torch, which the deployment path of a linear plant must not load.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from gustctrl.plant.base import Plant, PlantBatch, PlantList, pivot_offset

__all__ = ["PLANT_KINDS", "make_plant", "make_plant_batch"]

#: The built-in plant kinds and the classes they name.
PLANT_KINDS = {"linear": "gustctrl.plant.linear:LinearPlant",
               "ibpm": "gustctrl.plant.ibpm:IBPMPlant"}
_BATCHED = {"ibpm": "gustctrl.plant.ibpm:BatchedIBPMPlant"}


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
