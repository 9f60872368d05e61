"""Gaussian body-force gusts of the paper (eq. 1, Table I) and seeded gust samplers.

A gust is a space-time Gaussian body force defined in the inertial (lab) frame,

    F(x, y, t) = (Dx, Dy) / (pi^1.5 sx sy st)
                 * exp(-(x-x0)^2/sx^2 - (y-y0)^2/sy^2 - (t-t0)^2/st^2),

in units c = U = rho = 1. Its space-time integral is the impulse (Dx, Dy) given to the
fluid. The flow solver adds the curl of the summed force to the vorticity equation; the
linear plants turn the same objects into an upwash history at the plate.
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from gustctrl.limits import check_limit

__all__ = [
    "EDGE_FORCE_FRACTION",
    "PAPER_GUST_STRENGTH",
    "TABLE_I",
    "Gust",
    "GustSequence",
    "as_gust_sequence",
    "sample_gusts",
]

#: Parameter space of Table I of the paper.
TABLE_I = {
    "Dx": 1.2,
    "Dy": (-1.0, 1.0),
    "x0": -1.0,
    "y0": (-0.25, 0.25),
    "sigma": (0.05, 0.1),
    "sigma_t": 0.2,
    "t0_first": 0.5,
    "t0_offsets": (-0.1, -0.05, 0.0, 0.05, 0.1),
    "t0_spacing": 0.5,
}

# Beyond this many spreads the Gaussian is below 1e-16 of its peak (exp(-6^2) ~ 2e-16).
_CUTOFF_SPREADS = 6.0

#: Largest force at the domain edge, as a fraction of the gust's peak, that a plant accepts
#: (`GustSequence.validate_in_box`). A force cut off by the box edge makes a boundary
#: artefact; at 1e-4 the centre must lie sqrt(ln 1e4) = 3.03 spreads inside the box. The
#: Table I gusts on the paper grid have at most 1.7e-7 (x0 = -1, sigma = 0.1, edge at
#: x = -1.395: exp(-3.95^2)).
EDGE_FORCE_FRACTION = 1e-4

#: Factor on eq. 1 under which the Table I gusts reproduce the paper's uncontrolled
#: episode rewards on the paper grid (calibration in docs/plant.md).
PAPER_GUST_STRENGTH = 0.177


@dataclass(frozen=True)
class Gust:
    """One Gaussian space-time body force (paper eq. 1), in the inertial frame.

    Parameters
    ----------
    Dx, Dy : float
        Impulse given to the fluid (the space-time integral of the force).
    x0, y0 : float
        Spatial centre, in chords.
    sigma_x, sigma_y : float
        Spatial spreads (> 0), in chords.
    t0 : float
        Temporal centre, in convective times.
    sigma_t : float
        Temporal spread (> 0).
    strength : float
        Factor on the whole force (>= 0). The default, `PAPER_GUST_STRENGTH`, is the
        factor that reproduces the paper's uncontrolled rewards (see docs/plant.md) and
        the one `sample_gusts` and every case set use, so a gust written by hand is the
        same physical gust as a drawn one; 1 is eq. 1 as printed, whose impulse is
        exactly (Dx, Dy).

    All parameters must be real numbers (Python or numpy; not bool) and are stored as
    ``float``.
    """

    Dx: float = 1.2
    Dy: float = 0.0
    x0: float = -1.0
    y0: float = 0.0
    sigma_x: float = 0.075
    sigma_y: float = 0.075
    t0: float = 0.5
    sigma_t: float = 0.2
    strength: float = PAPER_GUST_STRENGTH

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            # numbers.Real takes numpy scalars of every width (np.float32 too); bool is an
            # int subclass, but True as a position or spread is a mistake, not a number.
            if (not isinstance(value, numbers.Real) or isinstance(value, bool | np.bool_)
                    or not math.isfinite(value)):
                raise ValueError(f"Gust parameter {name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        for name in ("sigma_x", "sigma_y", "sigma_t"):
            if getattr(self, name) <= 0:
                raise ValueError(f"Gust parameter {name} must be > 0, got {getattr(self, name)}")
        if self.strength < 0:
            raise ValueError(f"Gust parameter strength must be >= 0, got {self.strength}")

    # -- evaluation -------------------------------------------------------------------
    def amplitude(self, t: float) -> float:
        """Temporal factor times the normalisation, so that F = amplitude * D * g(x, y)."""
        return self.strength * math.exp(-(((t - self.t0) / self.sigma_t) ** 2)) / (
            math.pi**1.5 * self.sigma_x * self.sigma_y * self.sigma_t
        )

    def active(self, t: float) -> bool:
        """Whether the force is numerically non-zero at time ``t``."""
        return abs(t - self.t0) < _CUTOFF_SPREADS * self.sigma_t

    def force(self, x: np.ndarray, y: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Force density (fx, fy) at lab-frame points ``x, y`` and time ``t``."""
        g = self.amplitude(t) * np.exp(
            -(((x - self.x0) / self.sigma_x) ** 2) - ((y - self.y0) / self.sigma_y) ** 2
        )
        return self.Dx * g, self.Dy * g

    def gaussian(self, t: float) -> tuple[float, float, float, float, float] | None:
        """``(Fx, Fy, x0, y0, sigma)`` with F = (Fx, Fy) exp(-|x - x0|^2 / sigma^2) at
        time ``t`` for a round gust (sigma_x = sigma_y), else None.

        A round Gaussian is the same function in every rotated frame, so the flow solver
        evaluates it in body coordinates as a product of two 1-D Gaussians, for a whole
        batch of plates at once.
        """
        if self.sigma_x != self.sigma_y:
            return None
        a = self.amplitude(t)
        return a * self.Dx, a * self.Dy, self.x0, self.y0, self.sigma_x

    def bbox(self) -> tuple[float, float, float, float]:
        """Lab-frame box (xmin, xmax, ymin, ymax) outside which the force is negligible."""
        rx, ry = _CUTOFF_SPREADS * self.sigma_x, _CUTOFF_SPREADS * self.sigma_y
        return (self.x0 - rx, self.x0 + rx, self.y0 - ry, self.y0 + ry)

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: Mapping) -> Gust:
        if not isinstance(d, Mapping):
            raise TypeError(f"a gust is an object of parameters, got {type(d).__name__}")
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown gust parameter(s): {sorted(unknown)}; known: "
                             f"{list(cls.__dataclass_fields__)}")
        return cls(**d)


@dataclass(frozen=True)
class GustSequence:
    """An ordered set of gusts acting on the same flow (their forces add)."""

    gusts: tuple[Gust, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        object.__setattr__(self, "gusts", tuple(self.gusts))
        check_limit("gusts", len(self.gusts), "gust sequence")
        for g in self.gusts:
            if not isinstance(g, Gust):
                raise TypeError(f"GustSequence holds Gust objects, got {type(g).__name__}")

    def __len__(self) -> int:
        return len(self.gusts)

    def __iter__(self) -> Iterator[Gust]:
        return iter(self.gusts)

    def __getitem__(self, i: int) -> Gust:
        return self.gusts[i]

    def active(self, t: float) -> list[Gust]:
        return [g for g in self.gusts if g.active(t)]

    def force(self, x: np.ndarray, y: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        fx = np.zeros(np.broadcast(x, y).shape)
        fy = np.zeros_like(fx)
        for g in self.active(t):
            gx, gy = g.force(x, y, t)
            fx += gx
            fy += gy
        return fx, fy

    def validate_in_box(self, xlim: Sequence[float], ylim: Sequence[float]) -> None:
        """Refuse gusts that the lab-frame box ``xlim x ylim`` would cut off.

        A gust is accepted when its force at every edge of the box is at most
        `EDGE_FORCE_FRACTION` of its peak, i.e. its centre lies at least
        sqrt(-ln EDGE_FORCE_FRACTION) ~ 3.03 spreads inside each edge. Both plants call
        this (the linear plant with the paper grid's box), so they refuse the same gusts.
        """
        need = math.sqrt(-math.log(EDGE_FORCE_FRACTION))
        for k, g in enumerate(self.gusts):
            for axis, centre, spread, lim in (("x", g.x0, g.sigma_x, xlim),
                                              ("y", g.y0, g.sigma_y, ylim)):
                for edge in (float(lim[0]), float(lim[1])):
                    gap = abs(centre - edge) if lim[0] < centre < lim[1] else 0.0
                    if gap < need * spread:
                        frac = math.exp(-((gap / spread) ** 2))
                        raise ValueError(
                            f"gust {k}: {axis}0 = {centre:g} with sigma_{axis} = {spread:g} "
                            f"reaches the domain edge {axis} = {edge:g} (force there "
                            f"{frac:.2g} of its peak, limit {EDGE_FORCE_FRACTION:g}); the "
                            f"centre must lie at least {need:.2f} sigma_{axis} inside "
                            f"{axis} in [{float(lim[0]):g}, {float(lim[1]):g}]")

    def to_list(self) -> list[dict[str, float]]:
        return [g.to_dict() for g in self.gusts]

    def to_json(self) -> str:
        return json.dumps(self.to_list())

    @classmethod
    def from_list(cls, items: Iterable[dict]) -> GustSequence:
        return cls(tuple(Gust.from_dict(d) for d in items))

    @classmethod
    def from_json(cls, text: str) -> GustSequence:
        data = json.loads(text)
        if isinstance(data, dict):
            data = data.get("gusts", [data])
        return cls.from_list(data)


def as_gust_sequence(gusts: GustSequence | Gust | Iterable[Gust] | None) -> GustSequence:
    """A `GustSequence` from None (no gusts), one `Gust`, a sequence of them, or itself."""
    if gusts is None:
        return GustSequence()
    if isinstance(gusts, GustSequence):
        return gusts
    if isinstance(gusts, Gust):
        return GustSequence((gusts,))
    return GustSequence(tuple(gusts))


def sample_gusts(n: int, rng: np.random.Generator, strength: float | None = None) -> GustSequence:
    """Draw ``n`` successive gusts exactly as in Table I of the paper.

    Gust k (1-based) has t0 = 0.5 for k = 1 and t0 = 0.5 k + offset for k >= 2, with the
    offset drawn from {-0.1, -0.05, 0, 0.05, 0.1}; Dy ~ U[-1, 1], y0 ~ U[-0.25, 0.25],
    sigma_x = sigma_y ~ U[0.05, 0.1]; Dx = 1.2, x0 = -1, sigma_t = 0.2 are fixed.
    The draws for each gust come in a fixed order (Dy, y0, sigma, t0 offset), so the
    first k gusts of an n-gust draw do not depend on n. ``strength`` defaults to
    `PAPER_GUST_STRENGTH`.
    """
    strength = PAPER_GUST_STRENGTH if strength is None else float(strength)
    if not isinstance(n, int | np.integer) or n < 0:
        raise ValueError(f"number of gusts n must be a non-negative integer, got {n!r}")
    check_limit("gusts", int(n), "number of gusts n")
    p = TABLE_I
    gusts = []
    for k in range(1, n + 1):
        dy = float(rng.uniform(*p["Dy"]))
        y0 = float(rng.uniform(*p["y0"]))
        sigma = float(rng.uniform(*p["sigma"]))
        offset = float(p["t0_offsets"][int(rng.integers(len(p["t0_offsets"])))])
        t0 = p["t0_first"] if k == 1 else p["t0_spacing"] * k + offset
        gusts.append(
            Gust(
                Dx=p["Dx"],
                Dy=dy,
                x0=p["x0"],
                y0=y0,
                sigma_x=sigma,
                sigma_y=sigma,
                t0=round(t0, 10),
                sigma_t=p["sigma_t"],
                strength=strength,
            )
        )
    return GustSequence(tuple(gusts))
