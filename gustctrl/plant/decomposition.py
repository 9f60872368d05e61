"""Lift decomposition of the paper (eqs. lift_decomp and added_mass).

C_L = C_L,am + C_L,g + C_L,c: the added-mass (inertial) lift of the pitching plate, the
lift of the same gusts on the plate held at alpha = 0 (the uncontrolled run), and the
remainder, the circulatory response to the pitching.
"""

from __future__ import annotations

import numpy as np

__all__ = ["added_mass_lift", "decompose_lift"]


def added_mass_lift(
    alpha: np.ndarray,
    alpha_dot: np.ndarray,
    alpha_ddot: np.ndarray,
    d: float,
    exact: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """(C_L,alpha_ddot, C_L,alpha_dot) of a plate pitching about a pivot at ``d``.

    The paper's form is (pi d / 2) alpha_ddot cos(alpha) and -(pi / 2) alpha_dot cos(2 alpha)
    (c = U = 1). ``exact=True`` adds the centripetal term -(pi d / 2) alpha_dot^2 sin(alpha)
    of the full potential-flow result (README, "Conventions") to the first part.
    """
    alpha, alpha_dot, alpha_ddot = (np.asarray(v, dtype=float) for v in (alpha, alpha_dot,
                                                                          alpha_ddot))
    accel = 0.5 * np.pi * d * alpha_ddot * np.cos(alpha)
    if exact:
        accel = accel - 0.5 * np.pi * d * alpha_dot**2 * np.sin(alpha)
    rate = -0.5 * np.pi * alpha_dot * np.cos(2 * alpha)
    return accel, rate


def decompose_lift(
    cl: np.ndarray,
    alpha: np.ndarray,
    alpha_dot: np.ndarray,
    alpha_ddot: np.ndarray,
    cl_uncontrolled: np.ndarray,
    d: float,
    exact: bool = False,
) -> dict[str, np.ndarray]:
    """Split a controlled lift history into added-mass, gust and circulatory parts.

    All arrays are sampled at the same instants; ``alpha_ddot`` is the acceleration
    acting at each instant (for a zero-order hold: the action of the step that ends
    there) and ``cl_uncontrolled`` the lift of the run with the same gusts and no control.
    """
    cl = np.asarray(cl, dtype=float)
    gust = np.asarray(cl_uncontrolled, dtype=float)
    if gust.shape != cl.shape:
        raise ValueError(
            f"cl_uncontrolled has shape {gust.shape}, cl has {cl.shape}; sample both runs alike"
        )
    accel, rate = added_mass_lift(alpha, alpha_dot, alpha_ddot, d, exact)
    am = accel + rate
    return {
        "cl": cl,
        "added_mass": am,
        "added_mass_alpha_ddot": accel,
        "added_mass_alpha_dot": rate,
        "gust": gust,
        "circulatory": cl - am - gust,
    }
