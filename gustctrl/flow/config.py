"""The flow solver's settings as one typed, frozen value: `FlowConfig`.

What a solver is built from besides the per-plate kinematics and forcing: the grid, the
body, Re, dt, the pivot, the free stream, the regularised delta function, the Courant
limit, the sponge and the precision. It checks itself when made, and goes to and from a
plain dict (`to_dict` / `from_dict`) for checkpoint and ONNX metadata; it imports
without torch.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from gustctrl.flow.bodies import Body, cylinder, plate
from gustctrl.flow.errors import StabilityError
from gustctrl.flow.grid import PAPER_GRID, Grid

if TYPE_CHECKING:
    from gustctrl.flow.sponge import OutflowSponge

__all__ = ["CFL_LIMIT", "DTYPE_NAMES", "FlowConfig", "as_grid", "check_placement_names"]

#: Largest free-stream Courant number U dt/dx accepted. The scheme's stability
#: polynomial is that of RK3 (imaginary-axis bound sqrt(3) on the local speed), and the
#: local speed near plate edges and in a pitching frame reaches ~3 U.
CFL_LIMIT = 0.5
#: Names of the field precisions (`gustctrl.flow.precision.DTYPES` maps them to torch's).
DTYPE_NAMES = ("float64", "float32")


def _name(value: Any) -> str | None:
    """A precision or device by name (torch prints its dtypes as "torch.float32")."""
    return None if value is None else str(value).removeprefix("torch.")


def as_grid(value: Grid | Mapping[str, Any]) -> Grid:
    """A `Grid`, or one from its `Grid.to_dict` form (as a config file holds it)."""
    if isinstance(value, Grid):
        return value
    if isinstance(value, Mapping) and {"xlim", "ylim", "dx"} <= set(value):
        return Grid(tuple(value["xlim"]), tuple(value["ylim"]), float(value["dx"]))
    raise TypeError(f"grid must be a Grid or a dict with xlim, ylim and dx, got {value!r}")


def check_placement_names(dtype: Any, device: Any) -> tuple[str | None, str | None]:
    """``dtype`` and ``device`` by name, checked without importing torch (whether a
    CUDA device is present is checked when the fields are made); ValueError naming the
    argument otherwise."""
    dtype, device = _name(dtype), _name(device)
    if dtype is not None and dtype not in DTYPE_NAMES:
        raise ValueError(f"dtype must be one of {sorted(DTYPE_NAMES)}, got {dtype!r}")
    kind, _, index = (device or "cpu").partition(":")
    if not ((kind == "cpu" and not index) or (kind == "cuda" and (not index or index.isdigit()))):
        raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {device!r}")
    return dtype, device


@dataclass(frozen=True)
class FlowConfig:
    """Settings of a `BatchedFlowSolver` (and of the plant that wraps one).

    Parameters
    ----------
    grid : Grid
        Body-frame grid (default: the paper's box, dx = 0.015); its `Grid.to_dict` form
        is taken too.
    body : Body, "plate" or None
        Surface points (default: a unit-chord flat plate, mid-chord at the origin, with
        points spaced 1.4 dx); None for unbounded flow with no body.
    Re : float
        Reynolds number U c / nu.
    dt : float
        Time step; refused if U dt / dx exceeds ``cfl_limit``.
    pivot : float
        Pivot position on the body x-axis (distance d from mid-chord, positive downstream).
    freestream : float
        Free-stream speed U along the lab x-axis.
    kernel : str
        Regularised delta function: "roma3" (default; its smaller support keeps the
        plate's effective chord within ~1 dx of the true one, see docs/validation.md)
        or "yang3" (the smoothed 3-point kernel of ViscousFlow.jl).
    cfl_limit : float
        Override of the Courant-number limit `CFL_LIMIT` (for experiments).
    use_cache : bool
        Whether the lattice Green's function may come from (and go to) the disk cache.
    sponge : OutflowSponge, optional
        Damping band along the downstream edge for long-running wakes (off by default).
    dtype : "float64", "float32" or None
        Precision of the fields; None: float64, or what an enclosing `precision` sets.
    device : "cpu", "cuda", "cuda:N" or None
        Where the fields live; None: the CPU, or what an enclosing `precision` sets.
    """

    grid: Grid = PAPER_GRID
    body: Body | str | None = "plate"
    Re: float = 200.0
    dt: float = 0.006
    pivot: float = 0.0
    freestream: float = 1.0
    kernel: str = "roma3"
    cfl_limit: float = CFL_LIMIT
    use_cache: bool = True
    sponge: OutflowSponge | None = None
    dtype: str | None = None
    device: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "grid", as_grid(self.grid))
        if not (math.isfinite(self.Re) and self.Re > 0):
            raise ValueError(f"Re must be a positive number, got {self.Re!r}")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a positive number, got {self.dt!r}")
        if not (math.isfinite(self.freestream) and self.freestream >= 0):
            raise ValueError(f"freestream must be a non-negative number, got "
                             f"{self.freestream!r}")
        cfl = self.freestream * self.dt / self.grid.dx
        if cfl > self.cfl_limit:
            raise StabilityError(
                f"dt = {self.dt} gives a Courant number U dt/dx = {cfl:.3g} above the limit "
                f"{self.cfl_limit} of the IF-HERK scheme on this grid (dx = {self.grid.dx}); "
                f"use dt <= {self.cfl_limit * self.grid.dx / max(self.freestream, 1e-300):.4g}"
            )
        if not (self.body is None or isinstance(self.body, Body) or self.body == "plate"):
            raise TypeError(f"body must be a Body, 'plate' or None, got {self.body!r}")
        if self.sponge is not None and not _is_sponge(self.sponge):
            raise TypeError(f"sponge must be an OutflowSponge or None, got {self.sponge!r}")
        for name in ("Re", "dt", "pivot", "freestream", "cfl_limit"):
            object.__setattr__(self, name, float(getattr(self, name)))
        # kept by name, so that it serialises
        dtype, device = check_placement_names(self.dtype, self.device)
        object.__setattr__(self, "dtype", dtype)
        object.__setattr__(self, "device", device)

    @classmethod
    def build(cls, config: FlowConfig | Grid | None = None, **settings: Any) -> FlowConfig:
        """A configuration from ``config`` (a `FlowConfig`, or a `Grid` as the first
        positional argument of the solvers took it) with ``settings`` replacing fields.

        Raises
        ------
        TypeError
            For a setting that is not a field, named as Python names a wrong keyword.
        """
        if isinstance(config, Grid):
            settings = {"grid": config, **settings}
            config = None
        unknown = sorted(set(settings) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise TypeError(f"unexpected keyword argument {unknown[0]!r} (the solver "
                            f"settings are the fields of FlowConfig)")
        if config is None:
            return cls(**settings)
        if not isinstance(config, cls):
            raise TypeError(f"config must be a FlowConfig or a Grid, got {config!r}")
        return dataclasses.replace(config, **settings) if settings else config

    def resolved_body(self) -> Body | None:
        """The body itself ("plate" made on this grid's spacing)."""
        return plate(dx=self.grid.dx) if isinstance(self.body, str) else self.body

    def to_dict(self) -> dict[str, Any]:
        """The settings as JSON-ready values (`from_dict` reads them back)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["grid"] = self.grid.to_dict()
        d["body"] = self.body.to_dict() if isinstance(self.body, Body) else self.body
        d["sponge"] = None if self.sponge is None else self.sponge.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> FlowConfig:
        """The configuration `to_dict` wrote; ValueError naming what it cannot rebuild."""
        d = dict(d)
        if isinstance(d.get("body"), Mapping):
            d["body"] = _body_from_dict(d["body"])
        if isinstance(d.get("sponge"), Mapping):
            from gustctrl.flow.sponge import OutflowSponge

            d["sponge"] = OutflowSponge(**d["sponge"])
        return cls.build(None, **d)


def _is_sponge(value: Any) -> bool:
    # the sponge's module brings in torch; a configuration is read without it
    from gustctrl.flow.sponge import OutflowSponge

    return isinstance(value, OutflowSponge)


def _body_from_dict(d: Mapping[str, Any]) -> Body:
    """A plate or cylinder from `Body.to_dict` (a body of user points keeps no points)."""
    params = dict(d.get("params", {}))
    if d.get("kind") == "plate":
        return plate(chord=params["chord"], n=params["n"])
    if d.get("kind") == "cylinder":
        return cylinder(params["radius"], tuple(params["center"]), n=params["n"])
    raise ValueError(f"body: a {d.get('kind')!r} body cannot be rebuilt from its description "
                     "(give the Body itself)")
