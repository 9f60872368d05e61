"""Theodorsen's function C(k), its rational (indicial-lag) approximations, and the
Wagner and Kussner indicial functions built from them.

Every approximation here has the "indicial-lag" form used by R.T. Jones,

    phi(s) = 1 - sum_i A_i exp(-b_i s),          s = 2 U t / c  (semichords travelled),

whose Laplace transform gives the rational approximation of the frequency response

    C(k) ~ p Phi(p) |_{p = i k} = 1 - sum_i A_i (i k) / (i k + b_i),   k = omega c / (2 U).

The same form describes the Kussner gust function psi(s). A `LagModel` holds (A_i, b_i);
`fit_theodorsen` builds higher-order ones by least squares against the exact C(k),
in the spirit of Brunton & Rowley's (2013) higher-order "empirical Theodorsen" realisation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.special

__all__ = [
    "BR_WAGNER",
    "JONES_WAGNER",
    "KUSSNER_THREE_TERM",
    "KUSSNER_TWO_TERM",
    "LagModel",
    "approximation_error",
    "fit_theodorsen",
    "theodorsen",
]


def theodorsen(k: float | np.ndarray) -> np.ndarray:
    """Exact Theodorsen function C(k) = H1(k) / (H1(k) + i H0(k)), Hankel functions of the
    second kind, for reduced frequency ``k = omega c / (2U) >= 0``; C(0) = 1 (the limit).

    Returns a complex array of the shape of ``k``.
    """
    k = np.asarray(k, dtype=float)
    if np.any(~np.isfinite(k)) or np.any(k < 0):
        raise ValueError("reduced frequency k must be finite and >= 0")
    out = np.ones(k.shape, dtype=complex)
    pos = k > 0
    h1 = scipy.special.hankel2(1, k[pos])
    h0 = scipy.special.hankel2(0, k[pos])
    out[pos] = h1 / (h1 + 1j * h0)
    return out


@dataclass(frozen=True)
class LagModel:
    """An indicial function 1 - sum_i A_i exp(-b_i s) with s = 2Ut/c.

    Parameters
    ----------
    amplitudes : sequence of float
        The A_i. ``1 - sum(A_i)`` is the value at s = 0 (the direct feedthrough).
    rates : sequence of float
        The b_i (> 0), per semichord travelled; in convective time t = s/2 the rates are 2 b_i.
    name : str
        Label used in configs and reports.
    """

    amplitudes: tuple[float, ...]
    rates: tuple[float, ...]
    name: str = "custom"

    def __post_init__(self) -> None:
        a = tuple(float(v) for v in self.amplitudes)
        b = tuple(float(v) for v in self.rates)
        if len(a) != len(b) or not a:
            raise ValueError(
                f"LagModel needs as many amplitudes as rates (>= 1), got {len(a)} and {len(b)}"
            )
        if not all(math.isfinite(v) for v in a + b):
            raise ValueError("LagModel amplitudes and rates must be finite")
        if any(v <= 0 for v in b):
            raise ValueError(f"LagModel rates must be > 0 (stable lags), got {b}")
        object.__setattr__(self, "amplitudes", a)
        object.__setattr__(self, "rates", b)

    @property
    def order(self) -> int:
        return len(self.rates)

    @property
    def initial_value(self) -> float:
        """phi(0) = 1 - sum A_i: the fraction of the final response felt at once."""
        return 1.0 - sum(self.amplitudes)

    def indicial(self, s: float | np.ndarray) -> np.ndarray:
        """phi(s) for s >= 0 (semichords travelled)."""
        s = np.asarray(s, dtype=float)
        a, b = np.asarray(self.amplitudes), np.asarray(self.rates)
        return 1.0 - np.sum(a * np.exp(-np.multiply.outer(s, b)), axis=-1)

    def frequency_response(self, k: float | np.ndarray) -> np.ndarray:
        """The rational approximation 1 - sum A_i (ik)/(ik + b_i) of C(k) (or of Sears-like
        gust functions for a Kussner model) at reduced frequency ``k``."""
        p = 1j * np.asarray(k, dtype=float)
        a, b = np.asarray(self.amplitudes), np.asarray(self.rates)
        pp = p[..., None]
        return 1.0 - np.sum(a * pp / (pp + b), axis=-1)

    def to_dict(self) -> dict:
        return {"name": self.name, "amplitudes": list(self.amplitudes), "rates": list(self.rates)}

    @classmethod
    def from_dict(cls, d: dict) -> LagModel:
        return cls(tuple(d["amplitudes"]), tuple(d["rates"]), str(d.get("name", "custom")))


#: R.T. Jones' approximation of Wagner's function (docs/linear.md).
JONES_WAGNER = LagModel((0.165, 0.335), (0.0455, 0.3), "jones")
#: Two-term Kussner approximation, psi(0) = 0.
KUSSNER_TWO_TERM = LagModel((0.5, 0.5), (0.13, 1.0), "kussner2")
#: Three-term Kussner approximation, psi(0) = 0.08.
KUSSNER_THREE_TERM = LagModel((0.236, 0.513, 0.171), (0.058, 0.364, 2.42), "kussner3")
#: Fourth-order fit to the exact C(k) over k in [0, 2] with phi(0) = 1/2 held exactly
#: (`fit_theodorsen(4)` reproduces it); max relative error about 0.29%.
BR_WAGNER = LagModel(
    (0.0364415599, 0.1718251627, 0.2366949991, 0.0550382783),
    (0.0120999193, 0.0814083326, 0.2665739478, 0.8394703588),
    "br4",
)


def approximation_error(model: LagModel, kmax: float = 2.0, n: int = 4001) -> dict[str, float]:
    """Maximum absolute and relative error of ``model``'s C(k) against the exact C(k) on
    a uniform grid of ``n`` points over [0, kmax]; also the k where the relative error peaks."""
    if not kmax > 0 or n < 2:
        raise ValueError(f"need kmax > 0 and n >= 2, got kmax={kmax}, n={n}")
    k = np.linspace(0.0, kmax, n)
    exact = theodorsen(k)
    err = np.abs(model.frequency_response(k) - exact)
    rel = err / np.abs(exact)
    i = int(np.argmax(rel))
    return {"max_abs": float(err.max()), "max_rel": float(rel[i]), "k_at_max_rel": float(k[i])}


def fit_theodorsen(order: int = 4, kmax: float = 2.0, initial_value: float | None = 0.5,
                   rate_guess: Sequence[float] | None = None) -> LagModel:
    """Least-squares fit of an indicial-lag model of the given order to the exact C(k).

    Minimises the relative complex error |C_fit(k) - C(k)| / |C(k)| on a uniform grid over
    [0, kmax] refined logarithmically near k = 0 (where C(k) has a k log k singularity).
    The rates are fitted in log form so they stay positive (stable). With ``initial_value``
    the amplitudes are constrained to sum to ``1 - initial_value``: 0.5 matches Theodorsen's
    high-frequency limit C(inf) = 1/2, i.e. Wagner's phi(0) = 1/2. Deterministic: a fixed
    log-spaced start and Levenberg-Marquardt.
    """
    if not isinstance(order, int | np.integer) or order < 1:
        raise ValueError(f"order must be a positive integer, got {order!r}")
    if not kmax > 0:
        raise ValueError(f"kmax must be > 0, got {kmax}")
    k = np.unique(np.concatenate([np.linspace(0.0, kmax, 401),
                                  np.geomspace(1e-5, 0.05 * kmax, 81)]))
    exact = theodorsen(k)
    n_free = order - 1 if initial_value is not None else order

    def unpack(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = p[:n_free]
        if initial_value is not None:
            a = np.concatenate([a, [1.0 - initial_value - a.sum()]])
        return a, np.exp(p[n_free:])

    def residual(p: np.ndarray) -> np.ndarray:
        a, b = unpack(p)
        pp = 1j * k[:, None]
        r = (1.0 - np.sum(a * pp / (pp + b), axis=1) - exact) / np.abs(exact)
        return np.concatenate([r.real, r.imag])

    b0 = np.geomspace(0.01, 1.0, order) if rate_guess is None else np.asarray(rate_guess, float)
    if b0.shape != (order,) or np.any(b0 <= 0):
        raise ValueError(f"rate_guess must hold {order} positive rates, got {rate_guess!r}")
    p0 = np.concatenate([np.full(n_free, 0.5 / order), np.log(b0)])
    sol = scipy.optimize.least_squares(residual, p0, method="lm", xtol=1e-15, ftol=1e-15,
                                       max_nfev=20000)
    a, b = unpack(sol.x)
    idx = np.argsort(b)
    return LagModel(tuple(a[idx]), tuple(b[idx]), f"fit{order}")
