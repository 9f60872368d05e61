"""The upwash that the paper's Gaussian body-force gusts (eq. 1) induce at the plate, for
the Kussner gust model of the linear plants.

Model (docs/linear.md, "Gust upwash"): the plate is absent and the flow is the uniform
stream U plus a small perturbation obeying the Oseen equations

    u_t + U u_x = -grad p + nu lap u + F,        div u = 0.

Only the divergence-free (Leray) part P F of the force makes velocity; the gradient part
is balanced by pressure. The equations are linear and the Gaussian stays Gaussian under
diffusion, so the velocity is an exact superposition over the forcing history,

    u(x, t) = int_{-inf}^{t} h(tau) K(x - x0 - U (t - tau), sigma^2 + 4 nu (t - tau)) dtau,

with h the unit-integral temporal Gaussian of eq. (1) and K(r; sigma^2) the velocity field
of an instantaneous impulse D = (Dx, Dy) spread as exp(-r^2/sigma^2)/(pi sigma^2):

    K = D g - q D - (D . r) (q'/r) r,   g = e^{-r^2/s^2}/(pi s^2),
    q = (1 - e^{-r^2/s^2}) / (2 pi r^2)  (the field of the Gaussian's potential, grad psi = q r).

Far away K is the dipole (2 (D.r^) r^ - D) / (2 pi r^2): the vortex pair a body-force
impulse makes. The integral over tau is done by Gauss-Legendre quadrature, vectorised over
all requested times. Gusts with sigma_x != sigma_y use the isotropic kernel with
sigma = sqrt(sigma_x sigma_y) (an approximation; the paper's gusts are isotropic).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from gustctrl.gusts import Gust, GustSequence

__all__ = ["LEADING_EDGE", "gust_upwash", "impulse_velocity"]

#: The Kussner model is referenced to the upwash arriving at the leading edge (x = -c/2).
LEADING_EDGE = (-0.5, 0.0)

# Forcing window: beyond 5 temporal spreads exp(-25) ~ 1e-11 of the peak is neglected.
_WINDOW_SPREADS = 5.0
# Small-argument switch for the series of q and q'/r (relative error ~ s^3 there).
_SERIES_BELOW = 1e-3


def impulse_velocity(dx: np.ndarray, dy: np.ndarray, Dx: float, Dy: float,
                     sigma2: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Velocity (u, v) at offset (dx, dy) from an instantaneous, isotropic Gaussian impulse.

    Parameters
    ----------
    dx, dy : array_like
        Offset of the evaluation point from the impulse centre (broadcast together).
    Dx, Dy : float
        The impulse (space integral of the momentum given to the fluid).
    sigma2 : array_like
        Squared spread sigma^2 of exp(-r^2/sigma^2)/(pi sigma^2) (broadcasts with dx, dy).
    """
    dx, dy, sigma2 = np.broadcast_arrays(np.asarray(dx, float), np.asarray(dy, float),
                                         np.asarray(sigma2, float))
    s = (dx * dx + dy * dy) / sigma2
    em1 = np.expm1(-s)
    e = 1.0 + em1
    small = s < _SERIES_BELOW
    s_safe = np.where(small, 1.0, s)
    # h(s) = (1 - e^-s)/s and f(s) = (1 - (1+s) e^-s)/s^2, with their series near s = 0
    h = np.asarray(-em1 / s_safe)
    f = np.asarray((-em1 - s * e) / (s_safe * s_safe))
    if np.any(small):
        ss = s[small]
        h[small] = 1.0 - ss / 2 + ss * ss / 6
        f[small] = 0.5 - ss / 3 + ss * ss / 8
    g = e / (np.pi * sigma2)
    q = h / (2 * np.pi * sigma2)               # grad psi = q r
    qpr = -f / (np.pi * sigma2 * sigma2)       # q'(r)/r
    dot = Dx * dx + Dy * dy
    u = (g - q) * Dx - dot * qpr * dx
    v = (g - q) * Dy - dot * qpr * dy
    return u, v


@lru_cache(maxsize=8)
def _gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.polynomial.legendre.leggauss(n)


def _gust_upwash_one(g: Gust, t: np.ndarray, x: float, y: float, U: float, nu: float,
                     nodes: np.ndarray, weights: np.ndarray) -> np.ndarray:
    lo = g.t0 - _WINDOW_SPREADS * g.sigma_t
    hi = np.minimum(t, g.t0 + _WINDOW_SPREADS * g.sigma_t)
    live = hi > lo
    w = np.zeros_like(t)
    if not np.any(live):
        return w
    tl, hl = t[live][:, None], hi[live][:, None]
    half = 0.5 * (hl - lo)
    tau = lo + half * (nodes + 1.0)                         # (n_t, n_nodes)
    age = tl - tau
    temporal = np.exp(-(((tau - g.t0) / g.sigma_t) ** 2)) / (np.sqrt(np.pi) * g.sigma_t)
    sigma2 = g.sigma_x * g.sigma_y + 4.0 * nu * age
    _, v = impulse_velocity(x - g.x0 - U * age, y - g.y0, g.strength * g.Dx,
                            g.strength * g.Dy, sigma2)
    w[live] = np.sum(weights * temporal * v, axis=1) * half[:, 0]
    return w


def gust_upwash(gusts: GustSequence | Gust | None, t: float | np.ndarray,
                point: tuple[float, float] = LEADING_EDGE, nu: float = 1.0 / 200.0,
                U: float = 1.0, n_nodes: int = 96) -> np.ndarray:
    """Vertical velocity w(t) that ``gusts`` induce at the lab-frame ``point``.

    Parameters
    ----------
    gusts : GustSequence, Gust or None
        The gusts (their velocities add); None gives zeros.
    t : float or array_like
        Times (convective units) at which to evaluate.
    point : (x, y)
        Evaluation point; the Kussner model uses the leading edge (-0.5, 0).
    nu : float
        Kinematic viscosity 1/Re for the exact Gaussian spreading (0: inviscid).
    U : float
        Free-stream speed that convects the gust (frozen convection).
    n_nodes : int
        Gauss-Legendre nodes over each gust's forcing window (10 temporal spreads). The
        default resolves the narrowest Table I gust (sigma = 0.05) passing 0.02 chords from
        the point to ~1e-12 inviscid and ~1e-14 at Re = 200 (tests/test_linear_gust.py).

    Returns
    -------
    numpy.ndarray of float, the shape of ``t``.
    """
    t_arr = np.asarray(t, dtype=float)
    if np.any(~np.isfinite(t_arr)):
        raise ValueError("times t must be finite")
    if not nu >= 0 or not np.isfinite(nu):
        raise ValueError(f"viscosity nu must be finite and >= 0, got {nu!r}")
    if not isinstance(n_nodes, int | np.integer) or n_nodes < 2:
        raise ValueError(f"n_nodes must be an integer >= 2, got {n_nodes!r}")
    if gusts is None:
        return np.zeros(t_arr.shape)
    seq = GustSequence((gusts,)) if isinstance(gusts, Gust) else gusts
    if not isinstance(seq, GustSequence):
        raise TypeError(f"gusts must be a GustSequence, a Gust or None, got {type(gusts).__name__}")
    nodes, weights = _gauss_legendre(int(n_nodes))
    flat = t_arr.reshape(-1)
    w = np.zeros_like(flat)
    for g in seq:
        w += _gust_upwash_one(g, flat, float(point[0]), float(point[1]), float(U), float(nu),
                              nodes, weights)
    return w.reshape(t_arr.shape)
