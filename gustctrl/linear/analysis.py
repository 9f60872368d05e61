"""Linear analysis and design on the sampled plate models: the stable gain range of the
paper's P law, closed-loop poles, and LQG / mixed-sensitivity controllers.

Timing (docs/linear.md): the measurement m_k that the controller reads before
choosing a_k was taken at the end of step k-1, so it already contains the feedthrough of
a_{k-1}. The P law a_k = Kp (C_L(m_k) - C_Lref) is therefore the discrete loop

    [x_{k+1}]   [Ad + Kp Ba c   Kp Ba d] [x_k    ]
    [a_k    ] = [Kp c           Kp d   ] [a_{k-1}],     C_L(m_k) = c x_k + d a_{k-1},

with d = pi d_pivot / 2 (the added-mass feedthrough). Its spectral radius decides
stability. Designed controllers are discrete python-control StateSpace systems whose
input is [cl, alpha, (cdp...), action] - the measurement's lift, angle, optional
pressure taps and the previously *applied* pitch acceleration (`Measurement.action`) -
and whose output is the next alpha_ddot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import control
import numpy as np

from gustctrl.aero.models import AeroModel, SampledModel, discretize, plate_model
from gustctrl.geometry import pivot_offset

__all__ = [
    "StabilityRange",
    "closed_loop_matrix",
    "closed_loop_poles",
    "control_rate_pole",
    "controller_spec",
    "design_lqg",
    "design_mixsyn",
    "loop_poles",
    "loop_spectral_radius",
    "p_loop_matrix",
    "pid_statespace",
    "pitch_model",
    "plot_spectral_radius_sweep",
    "spectral_radius",
    "stable_gain_range",
    "statespace_from_spec",
]

# |rho - 1| below this counts as marginal (the free plate is a double integrator, whose
# Jordan block makes the computed eigenvalues 1 +- sqrt(eps)).
_MARGINAL = 1e-6


def pitch_model(pivot: str | float = "mid", model: str | AeroModel = "classical",
                dt: float = 0.03, sensor_positions: Sequence[float] | None = None) -> SampledModel:
    """The sampled plate model without the Kussner states (they are not reachable from
    alpha_ddot and do not change the loop)."""
    sys = plate_model(pivot, model, sensor_positions)
    keep = [i for i, s in enumerate(sys.state_labels) if not s.startswith("kussner")]
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    sub = control.ss(A[np.ix_(keep, keep)], B[keep], C[:, keep], D,
                     inputs=sys.input_labels, outputs=sys.output_labels,
                     states=[sys.state_labels[i] for i in keep], name="pitch")
    return discretize(sub, dt, 1)


def p_loop_matrix(kp: float, sampled: SampledModel) -> np.ndarray:
    """Closed-loop matrix of the P law acting one step late (module docstring)."""
    if isinstance(kp, bool) or not isinstance(kp, int | float | np.number) \
            or not math.isfinite(kp):
        raise ValueError(f"kp must be a finite number, got {kp!r}")
    c, d = sampled.C[0], sampled.Da[0]
    Ad, Ba = sampled.Ad, sampled.Ba
    n = Ad.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = Ad + kp * np.outer(Ba, c)
    M[:n, n] = kp * Ba * d
    M[n, :n] = kp * c
    M[n, n] = kp * d
    return M


def spectral_radius(kp: float, sampled: SampledModel) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(p_loop_matrix(kp, sampled)))))


def closed_loop_poles(kp: float, sampled: SampledModel) -> np.ndarray:
    """Discrete closed-loop poles z of the P loop, sorted by decreasing modulus."""
    z = np.linalg.eigvals(p_loop_matrix(kp, sampled))
    return z[np.argsort(-np.abs(z))]


@dataclass(frozen=True)
class StabilityRange:
    """Gains Kp for which the sampled P loop is asymptotically stable.

    ``intervals`` are the open ranges (lo, hi) with spectral radius < 1 inside the searched
    window [-kp_max, kp_max]; an end equal to +-kp_max means "at least up to there".
    """

    pivot: float
    model: str
    dt: float
    intervals: tuple[tuple[float, float], ...]
    kp_max: float

    def to_dict(self) -> dict:
        return asdict(self)


def _bisect(f, a: float, b: float, tol: float) -> float:
    fa = f(a) < 1 - _MARGINAL
    while b - a > tol * max(1.0, abs(a), abs(b)):
        m = 0.5 * (a + b)
        if (f(m) < 1 - _MARGINAL) == fa:
            a = m
        else:
            b = m
    return 0.5 * (a + b)


def stable_gain_range(pivot: str | float = "mid", model: str | AeroModel = "classical",
                      dt: float = 0.03, kp_max: float = 1000.0, n_grid: int = 801,
                      tol: float = 1e-9) -> StabilityRange:
    """Stable range of Kp for a_k = Kp (C_L(m_k) - C_Lref), by a sweep and bisection.

    The sweep is log-spaced in |Kp| from 1e-4 to ``kp_max`` on both signs (plus 0); every
    change of stability between neighbours is refined by bisection on the spectral radius
    to relative tolerance ``tol``.
    """
    if not (math.isfinite(kp_max) and kp_max > 0):
        raise ValueError(f"kp_max must be a finite number > 0, got {kp_max!r}")
    if n_grid < 10:
        raise ValueError(f"n_grid must be >= 10, got {n_grid}")
    sampled = pitch_model(pivot, model, dt)
    half = np.geomspace(1e-4, kp_max, n_grid // 2)
    grid = np.concatenate([-half[::-1], [0.0], half])
    f = lambda k: spectral_radius(k, sampled)  # noqa: E731
    stable = np.array([f(k) < 1 - _MARGINAL for k in grid])
    edges = []
    for i in range(len(grid) - 1):
        if stable[i] != stable[i + 1]:
            a, b = grid[i], grid[i + 1]
            # the marginal Kp = 0 (double integrator) is a boundary in its own right
            edges.append(0.0 if 0.0 in (a, b) else _bisect(f, a, b, tol))
    intervals, lo = [], (grid[0] if stable[0] else None)
    for e in edges:
        if lo is None:
            lo = e
        else:
            intervals.append((float(lo), float(e)))
            lo = None
    if lo is not None:
        intervals.append((float(lo), float(grid[-1])))
    name = model if isinstance(model, str) else model.name
    return StabilityRange(pivot_offset(pivot), name, float(dt), tuple(intervals), float(kp_max))


def spectral_radius_sweep(kp: np.ndarray, pivot: str | float = "mid",
                          model: str | AeroModel = "classical", dt: float = 0.03) -> np.ndarray:
    sampled = pitch_model(pivot, model, dt)
    return np.array([spectral_radius(float(k), sampled) for k in np.asarray(kp, float)])


def plot_spectral_radius_sweep(path: str, pivots: Sequence[str] = ("mid", "quarter"),
                               model: str | AeroModel = "classical", dt: float = 0.03,
                               kp: np.ndarray | None = None) -> str:
    """Write a PNG of spectral radius versus Kp for each pivot; returns ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kp = np.geomspace(0.01, 1000, 600) if kp is None else np.asarray(kp, float)
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(6.4, 6.0), sharex=True)
    for piv in pivots:
        rho = spectral_radius_sweep(kp, piv, model, dt)
        ax.loglog(kp, rho, label=f"{piv} chord")
        ax2.semilogx(kp, np.log(rho) / dt, label=f"{piv} chord")
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set_ylabel("spectral radius")
    ax.set_title(f"Sampled P loop, {model if isinstance(model, str) else model.name} model, "
                 f"dt = {dt}")
    ax.legend()
    ax2.axhline(0.0, color="k", lw=0.8, ls="--")
    ax2.set_yscale("symlog", linthresh=0.1)
    ax2.set_ylabel("growth rate ln(rho)/dt")
    ax2.set_xlabel("Kp  (alpha_ddot = Kp C_L, acting one step late)")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def closed_loop_matrix(sampled: SampledModel, controller: control.StateSpace,
                       measured: Sequence[int] = (0, 1)) -> np.ndarray:
    """State matrix of ``sampled`` (alpha_ddot path) in loop with a discrete controller
    whose input is [outputs ``measured`` of the measurement, previous applied action].

    The loop state is [x_k, xc_k, a_{k-1}].
    """
    Ad, Ba = sampled.Ad, sampled.Ba
    Cm, Dm = sampled.C[list(measured)], sampled.Da[list(measured)]
    Ac, Bc, Cc, Dc = (np.asarray(m) for m in (controller.A, controller.B, controller.C,
                                              controller.D))
    nm = len(measured)
    Bcy, Bca = Bc[:, :nm], Bc[:, nm]
    Dcy, Dca = Dc[0, :nm], Dc[0, nm]
    n, nc = Ad.shape[0], Ac.shape[0]
    # a_k = Cc xc + Dcy (Cm x + Dm a_{k-1}) + Dca a_{k-1}
    ka_x, ka_c, ka_a = Dcy @ Cm, Cc[0], Dcy @ Dm + Dca
    M = np.zeros((n + nc + 1, n + nc + 1))
    M[:n, :n] = Ad + np.outer(Ba, ka_x)
    M[:n, n:n + nc] = np.outer(Ba, ka_c)
    M[:n, -1] = Ba * ka_a
    M[n:n + nc, :n] = Bcy @ Cm
    M[n:n + nc, n:n + nc] = Ac
    M[n:n + nc, -1] = Bcy @ Dm + Bca
    M[-1, :n] = ka_x
    M[-1, n:n + nc] = ka_c
    M[-1, -1] = ka_a
    return M


def pid_statespace(kp: float, ki: float = 0.0, kd: float = 0.0, tf: float | None = None,
                   dt: float = 0.03) -> control.StateSpace:
    """`gustctrl.controllers.PID` (reference 0) as a discrete StateSpace, while unsaturated.

    The state is [I_k, D_{k-1}, y_{k-1}] (those in use: no integrator when ki = 0, no
    derivative states when kd = 0) and the input [cl, action], the form
    `closed_loop_matrix` takes (the action input is unused). Off saturation the
    back-calculation term is zero, so this is the controller the loop sees near
    equilibrium; a loop it makes unstable is unstable for the PID too, whatever the
    saturation does later. The first step after a reset differs (no derivative yet, a
    bumpless integrator), which changes the initial condition, not the stability.
    """
    tf = dt if tf is None else float(tf)
    a, b = tf / (tf + dt), kd / (tf + dt)
    A = np.array([[1.0, 0.0, 0.0], [0.0, a, -b], [0.0, 0.0, 0.0]])
    B = np.array([[dt * ki, 0.0], [b, 0.0], [1.0, 0.0]])
    C = np.array([[1.0, a, -b]])
    D = np.array([[kp + b, 0.0]])
    # Keep only the states in use: an integrator with ki = 0 would be a pole at z = 1 that
    # nothing drives and nothing reads, and would make every loop look marginal.
    keep = ([0] if ki > 0 else []) + ([1, 2] if kd > 0 else [])
    names = ["integral", "derivative", "cl_prev"]
    return control.ss(A[np.ix_(keep, keep)], B[keep], C[:, keep], D, dt,
                      inputs=["cl", "action"], outputs=["alpha_ddot"],
                      states=[names[i] for i in keep])


def loop_poles(controller: control.StateSpace, pivot: str | float = "mid",
               model: str | AeroModel = "classical") -> np.ndarray:
    """Discrete closed-loop poles of ``controller`` in loop with the sampled plate model at
    ``pivot``, sorted by decreasing modulus.

    The controller's inputs are measurements of the model by name (``cl``, ``alpha``,
    ``alpha_dot``, in any order) followed by ``action``: [cl, action] for
    `pid_statespace`, [cl, alpha, action] for `design_lqg` and `design_mixsyn`. Pressure
    taps are not modelled here, so a controller that reads them is refused.
    """
    sampled = pitch_model(pivot, model, float(controller.dt))
    labels = list(controller.input_labels)
    outputs = list(sampled.sysd.output_labels)
    if not labels or labels[-1] != "action" or any(s not in outputs for s in labels[:-1]):
        raise ValueError(f"loop_poles needs controller inputs from {outputs} followed by "
                         f"'action', got {labels}")
    measured = [outputs.index(s) for s in labels[:-1]]
    z = np.linalg.eigvals(closed_loop_matrix(sampled, controller, measured=measured))
    return z[np.argsort(-np.abs(z))]


def loop_spectral_radius(controller: control.StateSpace, pivot: str | float = "mid",
                         model: str | AeroModel = "classical") -> float:
    """Spectral radius of ``controller`` (input [cl, action]) in loop with the sampled
    plate model at ``pivot``; below 1 the linearised closed loop is asymptotically stable.

    The plate model's slowest wake state sits just inside the unit circle, so a
    stable loop reads about 0.997 at dt = 0.03, not much less.
    """
    return float(np.abs(loop_poles(controller, pivot, model)).max())


def control_rate_pole(poles: np.ndarray) -> complex | None:
    """The pole with negative real part of largest modulus, or None if there is none.

    A pole at z = -r is a mode that flips sign every control step (period 2 dt) and
    shrinks by r per step. High-gain feedback on the added-mass lift loses stability
    through it (at Kp = 52.9 for the fitted mid-chord model), and a loop with r close to 1
    is the one that strong gusts can drive into a limit cycle between the action limits,
    though the spectral radius (set by the slow wake pole near 0.997) does not show it.
    """
    z = np.asarray(poles)
    neg = z[z.real < 0]
    return complex(neg[np.argmax(np.abs(neg))]) if neg.size else None


def design_lqg(pivot: str | float = "mid", model: str | AeroModel = "classical",
               dt: float = 0.03, measure_sensors: bool = False,
               sensor_positions: Sequence[float] | None = None, cl_scale: float = 0.3,
               rate_scale: float = 10.0, alpha_weight: float = 1.0, gust_bandwidth: float = 2.0,
               gust_intensity: float = 1.0, cl_noise: float = 0.02, alpha_noise: float = 1e-3,
               cdp_noise: float = 0.05, accel_noise: float = 0.5) -> control.StateSpace:
    """Discrete LQG lift regulator designed on the sampled model.

    Design model: the plate model with the gust upwash w as a first-order Gauss-Markov
    state (w' = -gust_bandwidth w + noise, RMS ``gust_intensity``), sampled with a
    zero-order hold, and the previous action a_{k-1} as an extra state; the LQR input is the
    action increment a_k - a_{k-1}. Cost per step (the reward's terms, squared):
    (C_L(m_k)/cl_scale)^2 + alpha_weight (alpha/(pi/4))^2 + ((a_k - a_{k-1})/rate_scale)^2.
    The Kalman filter (control.dlqe on the same model) uses [cl, alpha] (and the pressure
    taps with ``measure_sensors``) with the given noise standard deviations, in its
    current-estimate form. Its process noise is the gust noise plus a white pitch
    acceleration error of RMS ``accel_noise`` per step; without the latter the pitch
    integrators would be noise-free and the filter would never correct them (an
    estimation-error pole at z = 1).

    Returns
    -------
    control.StateSpace (discrete, dt)
        Inputs ["cl", "alpha", ("cdp0", ...), "action"] (action = the previous applied
        alpha_ddot, `Measurement.action`); output ["alpha_ddot"]; the controller state is
        the one-step-ahead state estimate, zero at the start of a run.
    """
    _check_lqg_weights(cl_scale=cl_scale, rate_scale=rate_scale,
                       gust_bandwidth=gust_bandwidth, gust_intensity=gust_intensity,
                       cl_noise=cl_noise, alpha_noise=alpha_noise, cdp_noise=cdp_noise,
                       accel_noise=accel_noise, alpha_weight=alpha_weight)
    positions = sensor_positions if measure_sensors else None
    if measure_sensors and positions is None:
        from gustctrl.aero.models import DEFAULT_SENSORS
        positions = DEFAULT_SENSORS
    sys = plate_model(pivot, model, positions)
    design = _gust_design_model(sys, gust_bandwidth, dt, measure_sensors)
    Kx, Ka = _lqg_regulator(design, cl_scale, alpha_weight, rate_scale)
    noise = np.array([cl_noise, alpha_noise] + [cdp_noise] * (len(design.measured) - 2))
    Mk = _lqg_filter(design, gust_bandwidth, gust_intensity, noise, accel_noise, dt)
    A, B, C, D = _lqg_controller(design, Kx, Ka, Mk)
    inputs = [sys.output_labels[i] for i in design.measured] + ["action"]
    return control.ss(A, B, C, D, dt, inputs=inputs, outputs=["alpha_ddot"],
                      states=[f"xhat_{s}" for s in [*sys.state_labels, "w"]], name="lqg")


def _check_lqg_weights(alpha_weight: float, **positive: float) -> None:
    """Refuse a design weight or noise level out of range, by name."""
    for name, v in positive.items():
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    if not (math.isfinite(alpha_weight) and alpha_weight >= 0):
        raise ValueError(f"alpha_weight must be >= 0, got {alpha_weight!r}")


@dataclass(frozen=True)
class _GustDesignModel:
    """The sampled LQG design model: the plate with the gust upwash as a state [x; w].

    ``Ad``, ``Ba`` (the action's column) and ``Gn`` (the inputs [action, gust noise]) are
    the zero-order-hold sampling of ``Ag``, ``Bg``; ``Cg`` the continuous outputs on
    [x; w], ``D0`` the plate's action feedthrough; ``Cm``, ``Dm`` the measured rows
    ``measured`` of the sampled outputs and their action feedthrough.
    """

    Ad: np.ndarray
    Ba: np.ndarray
    Gn: np.ndarray
    Cg: np.ndarray
    D0: np.ndarray
    Cm: np.ndarray
    Dm: np.ndarray
    measured: list[int]


def _gust_design_model(sys: control.StateSpace, gust_bandwidth: float, dt: float,
                       measure_sensors: bool) -> _GustDesignModel:
    """``sys`` with the gust upwash as a first-order Gauss-Markov state, sampled at ``dt``."""
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    n = A.shape[0]
    # gust as a state: [x; w]
    Ag = np.zeros((n + 1, n + 1))
    Ag[:n, :n] = A
    Ag[:n, n] = B[:, 1]
    Ag[n, n] = -gust_bandwidth
    Bg = np.zeros((n + 1, 2))
    Bg[:n, 0] = B[:, 0]
    Bg[n, 1] = 1.0
    Cg = np.hstack([C, D[:, 1:2]])
    sysd = control.c2d(control.ss(Ag, Bg, Cg, D * [1, 0]), dt, "zoh")
    Ad, Bd = np.asarray(sysd.A), np.asarray(sysd.B)
    meas = [0, 1] + (list(range(3, C.shape[0])) if measure_sensors else [])
    return _GustDesignModel(Ad=Ad, Ba=Bd[:, 0], Gn=Bd, Cg=Cg, D0=D,
                            Cm=np.asarray(sysd.C)[meas], Dm=np.asarray(sysd.D)[meas, 0],
                            measured=meas)


def _lqg_regulator(m: _GustDesignModel, cl_scale: float, alpha_weight: float,
                   rate_scale: float) -> tuple[np.ndarray, float]:
    """LQR gains (on the state, on the previous action) of the cost in `design_lqg`."""
    # LQR on [x; a_prev] with input delta = a_k - a_{k-1}
    nx = m.Ad.shape[0]
    Al = np.zeros((nx + 1, nx + 1))
    Al[:nx, :nx] = m.Ad
    Al[:nx, nx] = m.Ba
    Al[nx, nx] = 1.0
    Bl = np.concatenate([m.Ba, [1.0]])[:, None]
    h = np.concatenate([m.Cg[0], [m.D0[0, 0]]]) / cl_scale
    Q = np.outer(h, h)
    Q[0, 0] += alpha_weight / (math.pi / 4) ** 2
    R = np.array([[1.0 / rate_scale**2]])
    K, _, _ = control.dlqr(Al, Bl, Q, R)
    return K[0, :nx], float(K[0, nx])


def _lqg_filter(m: _GustDesignModel, gust_bandwidth: float, gust_intensity: float,
                noise: np.ndarray, accel_noise: float, dt: float) -> np.ndarray:
    """The Kalman filter's current-estimate gain for measurement noise std ``noise``."""
    # white noise of spectral density q drives w' = -b w + noise, so the stationary
    # variance is q / (2b) = gust_intensity^2
    qn = 2 * gust_bandwidth * gust_intensity**2 / dt
    Rn = np.diag(noise**2)
    _, P, _ = control.dlqe(m.Ad, m.Gn, m.Cm, np.diag([accel_noise**2, qn]), Rn)
    return P @ m.Cm.T @ np.linalg.inv(m.Cm @ P @ m.Cm.T + Rn)


def _lqg_controller(m: _GustDesignModel, Kx: np.ndarray, Ka: float, Mk: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A, B, C, D of the estimator-based controller, inputs [measurements, action]."""
    Ad, Ba, Cm, Dm = m.Ad, m.Ba, m.Cm, m.Dm
    I = np.eye(Ad.shape[0])
    Cc = -(Kx @ (I - Mk @ Cm))[None, :]
    Dcy = -(Kx @ Mk)[None, :]
    Dca = np.array([[1.0 - Ka + Kx @ Mk @ Dm]])
    Ac = Ad @ (I - Mk @ Cm) + np.outer(Ba, Cc[0])
    Bcy = Ad @ Mk + np.outer(Ba, Dcy[0])
    Bca = (-Ad @ Mk @ Dm + Ba * Dca[0, 0])[:, None]
    return Ac, np.hstack([Bcy, Bca]), Cc, np.hstack([Dcy, Dca])


def design_mixsyn(pivot: str | float = "mid", model: str | AeroModel = "classical",
                  dt: float = 0.03, bandwidth: float = 1.0, peak: float = 2.0,
                  low_freq_gain: float = 0.01, effort_weight: float = 0.5,
                  integrator_shift: float = 0.01) -> control.StateSpace:
    """H-infinity mixed-sensitivity lift regulator (``control.hinfsyn``); needs slycot.

    Continuous design on alpha_ddot -> C_L with W1 = (s/peak + bandwidth) /
    (s + bandwidth low_freq_gain) on the sensitivity and a constant W2 = effort_weight on
    the control; the controller is discretised with Tustin's method at ``dt``. The loop's
    delay (one step of measurement plus half a step of hold) enters the design plant as a
    second-order Pade lag; check the sampled loop with `closed_loop_matrix`. The pitch
    double integrator violates the Riccati solvers' no-imaginary-axis-pole
    condition, so the design model moves those two poles to ``-integrator_shift``.

    Returns a discrete StateSpace with inputs ["cl", "alpha", "action"] (alpha and action
    unused, so that it plugs in like `design_lqg`) and output ["alpha_ddot"].
    """
    try:
        import slycot  # noqa: F401
    except ImportError as exc:
        raise ImportError("design_mixsyn needs slycot (pip install 'gustctrl[robust]'); "
                          "LQG design (design_lqg) works without it") from exc
    sys = plate_model(pivot, model, None)
    keep = [i for i, s in enumerate(sys.state_labels) if not s.startswith("kussner")]
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    Ag = A[np.ix_(keep, keep)].copy()
    Ag[0, 0] = Ag[1, 1] = -integrator_shift
    G = control.ss(Ag, B[keep, :1], C[:1, keep], D[:1, :1])
    # the loop's one-step measurement delay plus the hold's half step, as a Pade lag
    num, den = control.pade(1.5 * dt, 2)
    G = control.series(control.ss(control.tf(num, den)), G)
    s = control.tf("s")
    w1 = control.ss((s / peak + bandwidth) / (s + bandwidth * low_freq_gain))
    w2 = control.ss(control.tf([effort_weight], [1]))
    K, _, _, _ = control.hinfsyn(_mixed_sensitivity_plant(G, w1, w2), 1, 1)
    # mixsyn's u = K (r - y) with r = 0: the controller acts on -C_L
    Kd = control.c2d(-K, dt, "tustin")
    Ak, Bk, Ck, Dk = (np.asarray(m) for m in (Kd.A, Kd.B, Kd.C, Kd.D))
    Bfull = np.hstack([Bk, np.zeros((Ak.shape[0], 2))])
    Dfull = np.hstack([Dk, np.zeros((1, 2))])
    return control.ss(Ak, Bfull, Ck, Dfull, dt, inputs=["cl", "alpha", "action"],
                      outputs=["alpha_ddot"], name="mixsyn")


def _mixed_sensitivity_plant(g: control.StateSpace, w1: control.StateSpace,
                             w2: control.StateSpace) -> control.StateSpace:
    """The generalised plant of S/KS mixed sensitivity, inputs [w, u], outputs
    [z1, z2, e]: z1 = W1 e, z2 = W2 u, e = w - g u.

    What ``control.mixsyn`` builds with ``control.augw`` (the same matrices, states in the
    same order: W1, W2, g), written with ``interconnect``: augw calls the deprecated
    ``connect()`` (a FutureWarning in python-control 0.10).
    """
    named = [control.ss(sys.A, sys.B, sys.C, sys.D, inputs=[i], outputs=[o], name=n)
             for sys, i, o, n in ((w1, "e", "z1", "W1"), (w2, "u", "z2", "W2"),
                                  (g, "u", "y", "G"))]
    error = control.summing_junction(inputs=["w", "-y"], output="e", name="error")
    return control.interconnect([*named, error], inplist=["w", "u"],
                                outlist=["z1", "z2", "e"])


def _spec_signal(label: str) -> str:
    """python-control label -> `gustctrl.controllers.linear` signal name (cdp3 -> cdp[3])."""
    return f"cdp[{label[3:]}]" if label.startswith("cdp") and label[3:].isdigit() else label


def controller_spec(controller: control.StateSpace, cl_ref: float = 0.0) -> dict:
    """JSON-able spec of a discrete controller, in the form `gustctrl.controllers`'
    ``LinearController`` reads (type "linear": A, B, C, D, dt, input signal names, cl_ref).
    """
    if not controller.isdtime(strict=True):
        raise ValueError("controller_spec expects a discrete-time controller (dt > 0)")
    return {
        "type": "linear",
        "A": np.asarray(controller.A).tolist(), "B": np.asarray(controller.B).tolist(),
        "C": np.asarray(controller.C).tolist(), "D": np.asarray(controller.D).tolist(),
        "dt": float(controller.dt),
        "inputs": [_spec_signal(s) for s in controller.input_labels],
        "cl_ref": float(cl_ref),
    }


def statespace_from_spec(spec: dict) -> control.StateSpace:
    """The discrete StateSpace of a `controller_spec` dict (inverse of it)."""
    if spec.get("type") != "linear":
        raise ValueError(f"not a linear controller spec (type={spec.get('type')!r})")
    inputs = [s.replace("[", "").replace("]", "") for s in spec["inputs"]]
    nx = len(spec["A"])
    A = np.asarray(spec["A"], dtype=float).reshape(nx, nx)
    B = np.asarray(spec["B"], dtype=float).reshape(nx, len(inputs))
    C = np.asarray(spec["C"], dtype=float).reshape(-1, nx)
    D = np.asarray(spec["D"], dtype=float).reshape(C.shape[0], len(inputs))
    return control.ss(A, B, C, D, float(spec["dt"]), inputs=inputs, outputs=["alpha_ddot"])
