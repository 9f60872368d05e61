"""Validation cases of the flow solver against exact solutions and published numbers: the
study behind ``gustctrl validate`` and docs/validation.md (it uses `gustctrl.flow`; the
solver never imports it).

Each case runs at one of two resolutions: ``coarse`` (seconds, used by the test suite
and ``gustctrl validate``) or ``full`` (the resolution the issue's bars refer to, run by
``benchmarks/validate_solver.py`` and recorded in docs/validation.md). A case returns
`Check` rows: what was measured, the reference, the tolerance and whether it passed.
Coarse runs are held to the looser tolerances stated with them.
"""

from __future__ import annotations

import inspect
import itertools
import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from gustctrl.flow.bodies import cylinder
from gustctrl.flow.grid import Grid
from gustctrl.flow.lgf import LGFPoisson, _lgf_quadrature
from gustctrl.flow.motion import FixedAngle, PitchRamp
from gustctrl.flow.solver import SOLVER_REVISION, FlowSolver, check_description
from gustctrl.flow.sponge import OutflowSponge
from gustctrl.flow.state import FlowState
from gustctrl.gusts import Gust

__all__ = ["CASES", "CYLINDER100", "Check", "WakeRun", "impulse_balance", "run_cases",
           "shedding_cycles", "shedding_stats", "steady_drag"]


@dataclass
class Check:
    case: str
    quantity: str
    computed: float
    reference: float | str
    tolerance: str
    passed: bool
    seconds: float = 0.0

    def to_dict(self) -> dict:
        d = asdict(self)
        d["passed"] = bool(self.passed)  # numpy comparisons give numpy booleans
        d["computed"] = float(self.computed)
        return d


def _within(value: float, ref: float, rel: float) -> bool:
    return bool(abs(value - ref) <= rel * abs(ref))


# -- lattice Green's function -------------------------------------------------------------
def case_lgf(level: str = "coarse") -> list[Check]:
    g = _lgf_quadrature(8, 8)
    exact = {
        "G(1,0)": (g[1, 0], 0.25),
        "G(1,1)": (g[1, 1], 1 / math.pi),
        "G(2,0)": (g[2, 0], 1 - 2 / math.pi),
    }
    rows = [Check("lgf", k, v, r, "abs 1e-12", abs(v - r) < 1e-12) for k, (v, r) in exact.items()]
    big = _lgf_quadrature(160, 80)
    m, n = 160, 80
    r, phi = math.hypot(m, n), math.atan2(n, m)
    far = (math.log(r) + np.euler_gamma + 1.5 * math.log(2)) / (2 * math.pi) - math.cos(4 * phi) / (
        24 * math.pi * r**2
    )
    rows.append(
        Check(
            "lgf",
            "G(160,80) vs far-field series",
            big[m, n],
            far,
            "abs 1e-9",
            abs(big[m, n] - far) < 1e-9,
        )
    )
    asym = float(np.abs(big[:81, :81] - big[:81, :81].T).max())
    rows.append(
        Check("lgf", "max |G(m,n) - G(n,m)| (raw quadrature)", asym, 0.0, "abs 1e-11", asym < 1e-11)
    )
    return rows


def _blob_velocity_error(dx: float) -> float:
    """Max velocity error of the free-space solve for a Gaussian vortex, relative to peak."""
    grid = Grid((-1.2, 1.2), (-1.2, 1.2), dx)
    sigma, gamma = 0.2, 1.0
    x, y = grid.node_coords()
    omega = gamma / (math.pi * sigma**2) * np.exp(-(x**2 + y**2) / sigma**2)
    omega[[0, -1], :] = 0.0
    omega[:, [0, -1]] = 0.0
    u, v = grid.velocity(LGFPoisson(grid).solve(omega))

    def exact(xx: np.ndarray, yy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r2 = xx**2 + yy**2
        ut = gamma / (2 * math.pi * r2) * (1 - np.exp(-r2 / sigma**2))
        return -ut * yy, ut * xx

    ue, _ = exact(*grid.xface_coords())
    _, ve = exact(*grid.yface_coords())
    peak = max(np.abs(ue).max(), np.abs(ve).max())
    return max(np.abs(u - ue).max(), np.abs(v - ve).max()) / peak


def case_poisson(level: str = "coarse") -> list[Check]:
    dxs = (0.08, 0.04, 0.02) if level == "coarse" else (0.04, 0.02, 0.01)
    errs = [_blob_velocity_error(dx) for dx in dxs]
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    rows = [
        Check("poisson", f"velocity error dx={dx:g}", e, "-", "-", True)
        for dx, e in zip(dxs, errs, strict=True)
    ]
    rows.append(
        Check(
            "poisson", "observed order (finest pair)", orders[-1], 2.0, ">= 1.8", orders[-1] >= 1.8
        )
    )
    return rows


# -- Lamb-Oseen vortex ----------------------------------------------------------------------
def case_lamb_oseen(level: str = "coarse") -> list[Check]:
    dx = 0.03 if level == "coarse" else 0.015
    tol = 0.01 if level == "coarse" else 0.005
    grid = Grid((-1.395, 2.175), (-0.885, 0.885), dx)
    re, dt, t_end, sigma0 = 200.0, 0.4 * dx, 1.0, 0.2
    # no free stream: the vortex decays in place, and the discrete nonlinear term must
    # leave the axisymmetric solution alone
    solver = FlowSolver(grid, body=None, Re=re, dt=dt, freestream=0.0)
    nu = 1.0 / re

    def exact(t: float) -> np.ndarray:
        s2 = sigma0**2 + 4 * nu * t
        x, y = grid.node_coords()
        return np.exp(-(x**2 + y**2) / s2) / (math.pi * s2)

    solver.set_vorticity(exact(0.0))
    nsteps = round(t_end / dt)
    solver.step(nsteps)
    ref = exact(solver.t)
    err = float(np.sqrt(((solver.omega - ref) ** 2).sum() / (ref**2).sum()))
    maxerr = float(np.abs(solver.omega - ref).max() / ref.max())
    return [
        Check(
            "lamb-oseen",
            f"relative L2 error of vorticity at t=1 (dx={dx})",
            err,
            0.0,
            f"< {tol}",
            err < tol,
        ),
        Check("lamb-oseen", "max error / peak", maxerr, 0.0, f"< {2 * tol}", maxerr < 2 * tol),
    ]


def _history(solver: FlowSolver, n: int, progress: bool = False,
             checkpoint: str | Path | None = None, every: int = 1000,
             keep: dict[int, Path] | None = None) -> dict[str, np.ndarray]:
    """Step the solver to step ``n`` and return the time series of `StepOutput`'s fields.

    With ``checkpoint`` the flow state and the series so far are written there (atomically,
    every ``every`` steps), and a run that finds the file resumes from it: a restored
    state continues bit for bit, so a resumed record equals an uninterrupted one.
    ``keep`` maps step numbers to files that get the flow state after that step.
    """
    keep = keep or {}
    keys = ("t", "cl", "cd", "circulation")
    record: dict[str, list[float]] = {k: [] for k in keys}
    if checkpoint is not None and Path(checkpoint).exists():
        state = FlowState.load(checkpoint)
        if set(state.history) != set(keys) or any(
            len(v) != state.step for v in state.history.values()
        ):
            raise ValueError(f"{checkpoint}: the flow state has no complete record of its "
                             f"{state.step} steps; delete it to start the run afresh")
        solver.set_state(state)  # refuses a state of another grid, Re, dt, body or sponge
        record = {k: state.history[k].tolist() for k in keys}
    steps = range(solver.step_count, n)
    if progress:
        from gustctrl.progress import progress_bar as tqdm

        steps = tqdm(steps, desc="time steps", mininterval=5.0, initial=solver.step_count,
                     total=n)
    for i in steps:
        out = solver.step()
        for k in keys:
            record[k].append(float(getattr(out, k)))
        due = [checkpoint] if checkpoint is not None and (i + 1) % every == 0 and i + 1 < n \
            else []
        if i + 1 in keep:
            due.append(keep[i + 1])
        if due:
            state = solver.get_state()
            state.history = {k: np.array(v) for k, v in record.items()}
            for path in due:
                state.save(path)
    return {k: np.array(v, dtype=float) for k, v in record.items()}


# -- cylinders ------------------------------------------------------------------------------
def _cylinder_setup(dx: float, xlim, ylim, dt_factor: float = 0.4, spacing: float = 1.4):
    """(grid, body, dt) of a cylinder run (D = 1 at the origin)."""
    return Grid(xlim, ylim, dx), cylinder(0.5, dx=dx, spacing=spacing), dt_factor * dx


def _cylinder_run(
    re: float, dx: float, xlim, ylim, t_end: float, perturb: bool,
    sponge: OutflowSponge | None = None, progress: bool = False,
    checkpoint: str | Path | None = None, dt_factor: float = 0.4, spacing: float = 1.4,
    seed: FlowState | None = None, keep: dict[float, Path] | None = None,
):
    """(t, C_L, C_D) of a cylinder (D = 1) at the origin from t = 0 to ``t_end``, or from
    the time of ``seed``, a flow state of another grid over the same box whose vorticity
    is resampled onto this one; ``keep`` maps times to files for the flow state then."""
    grid, body, dt = _cylinder_setup(dx, xlim, ylim, dt_factor, spacing)
    forcing = (
        [Gust(Dx=0.0, Dy=0.3, x0=1.0, y0=0.3, sigma_x=0.3, sigma_y=0.3, t0=2.0, sigma_t=0.5,
              strength=1.0)]
        if perturb
        else None
    )
    solver = FlowSolver(grid, body=body, Re=re, dt=dt, forcing=forcing, sponge=sponge)
    t0 = 0.0
    if seed is not None:
        source = Grid(**seed.meta["grid"])
        if (source.xlim, source.ylim) != (grid.xlim, grid.ylim):
            raise ValueError(f"the seed flow covers {source.xlim} x {source.ylim}, this run "
                             f"{grid.xlim} x {grid.ylim}")
        t0 = seed.t
        solver.set_vorticity(grid.resample(seed.omega, source), t=t0)
    keep_steps = {round((t - t0) / dt): Path(p) for t, p in (keep or {}).items()}
    h = _history(solver, round((t_end - t0) / dt), progress=progress, checkpoint=checkpoint,
                 keep=keep_steps)
    return h["t"], h["cl"], h["cd"]


@dataclass(frozen=True)
class Shedding:
    """Statistics of a periodic wake over a window of a force history."""

    strouhal: float
    mean_cd: float
    cl_amplitude: float
    cl_amplitude_spread: float
    cycles: int


def _upward_crossings(t: np.ndarray, cl: np.ndarray, sel: np.ndarray):
    """Indices (within ``t[sel]``) and interpolated times of the upward zero crossings of
    the lift about its mean over the selection."""
    ts, cls = t[sel], cl[sel] - cl[sel].mean()
    ups = np.nonzero((cls[:-1] < 0) & (cls[1:] >= 0))[0]
    return ups, ts[ups] - cls[ups] * (ts[ups + 1] - ts[ups]) / (cls[ups + 1] - cls[ups])


def shedding_cycles(t: np.ndarray, cl: np.ndarray, cd: np.ndarray,
                    t_from: float) -> tuple[np.ndarray, np.ndarray]:
    """Each shedding cycle after ``t_from``: its period (between the upward zero crossings
    of `shedding_stats`) and its mean drag; shows how a wake settles."""
    sel = t > t_from
    ups, crossings = _upward_crossings(t, cl, sel)
    cd_w = cd[sel]
    return np.diff(crossings), np.array([cd_w[a:b].mean() for a, b in itertools.pairwise(ups)])


def shedding_stats(t: np.ndarray, cl: np.ndarray, cd: np.ndarray, t_from: float) -> Shedding:
    """Strouhal number from the lift's upward zero crossings after ``t_from``, the mean
    drag over those whole cycles, and the lift amplitude as the mean over cycles of half
    the peak-to-peak (its spread, max - min over cycles, flags a modulated signal)."""
    sel = t > t_from
    ups, crossings = _upward_crossings(t, cl, sel)
    if len(ups) < 3:
        return Shedding(0.0, float(cd[sel].mean()), 0.0, 0.0, 0)
    st = float((len(crossings) - 1) / (crossings[-1] - crossings[0]))
    cl_w, cd_w = cl[sel], cd[sel]
    amps = np.array([0.5 * np.ptp(cl_w[a:b + 1]) for a, b in itertools.pairwise(ups)])
    whole = slice(ups[0], ups[-1] + 1)
    return Shedding(
        st, float(cd_w[whole].mean()), float(amps.mean()), float(np.ptp(amps)), len(amps)
    )


def steady_drag(re: float, dx: float, xlim: tuple[float, float], ylim: tuple[float, float],
                t_end: float, sponge: float = 0.0) -> tuple[float, float]:
    """Mean C_D of an impulsively started cylinder over its last 2 time units, and its
    drift (max - min) there; ``sponge``: width of an `OutflowSponge` (0: none)."""
    t, _, cd = _cylinder_run(re, dx, xlim, ylim, t_end, perturb=False,
                             sponge=OutflowSponge(width=sponge) if sponge > 0 else None)
    last = cd[t > t_end - 2.0]
    return float(last.mean()), float(np.ptp(last))


def case_cylinder40(level: str = "coarse") -> list[Check]:
    if level == "coarse":
        # a box ending 5 D downstream cuts the steady wake short, which raises the drag
        # by ~8 % (docs/validation.md, benchmarks/cylinder40_domain_study.py); the
        # full-resolution run is held to the 3 % bar in a box that no longer matters
        dx, xlim, ylim, t_end, tol, sponge = 0.05, (-2.0, 5.0), (-2.0, 2.0), 25.0, 0.12, 0.0
    else:
        dx, xlim, ylim, t_end, tol, sponge = 0.02, (-2.0, 30.0), (-4.0, 4.0), 40.0, 0.03, 10.0
    value, drift = steady_drag(40.0, dx, xlim, ylim, t_end, sponge)
    return [
        Check(
            "cylinder Re=40",
            f"steady C_D (dx={dx})",
            value,
            1.54,
            f"within {tol:.0%}",
            _within(value, 1.54, tol),
        ),
        Check(
            "cylinder Re=40",
            "C_D drift over last 2 time units",
            drift,
            0.0,
            "< 1%",
            drift < 0.01 * value,
        ),
    ]


@dataclass(frozen=True)
class WakeRun:
    """A Re = 100 cylinder-wake run: grid, box, outflow sponge, duration, averaging window.

    The box is x in [-2, edge], y in [-ylim, ylim] with the cylinder (D = 1) at the
    origin; ``sponge`` is the `OutflowSponge` width (0: none). The domain study behind
    the defaults is in docs/validation.md (benchmarks/cylinder_domain_study.py).

    With ``seed_dx`` > 0 the run starts at ``seed_t`` from the developed flow of the same
    run on the coarser grid ``seed_dx`` (grid sequencing; `run` takes that flow state),
    and its history begins there.
    """

    dx: float
    edge: float
    sponge: float
    t_end: float
    window: float
    ylim: float = 3.0
    dt_factor: float = 0.4
    spacing: float = 1.4
    seed_dx: float = 0.0
    seed_t: float = 0.0

    # settings that only sensitivity runs change, with their defaults (named in labels
    # only when they differ, so the study's file names stay short)
    _VARIANTS = (("ylim", "ylim", 3.0), ("dt_factor", "dtf", 0.4), ("spacing", "ds", 1.4),
                 ("seed_dx", "from", 0.0), ("seed_t", "at", 0.0))

    @property
    def variant(self) -> str:
        """``""``, or e.g. ``"_ylim6_dtf0.2"`` for the settings that differ from default."""
        return "".join(f"_{tag}{getattr(self, name):g}" for name, tag, default in
                       self._VARIANTS if getattr(self, name) != default)

    @property
    def label(self) -> str:
        return f"dx{self.dx:g}_edge{self.edge:g}_sponge{self.sponge:g}{self.variant}"

    @property
    def seed_run(self) -> WakeRun | None:
        """The coarse-grid run whose flow at ``seed_t`` starts this one (None: from rest)."""
        if self.seed_dx <= 0:
            return None
        return replace(self, dx=self.seed_dx, t_end=self.seed_t, seed_dx=0.0, seed_t=0.0)

    def run(self, progress: bool = False, checkpoint: str | Path | None = None,
            seed: FlowState | None = None, keep: dict[float, Path] | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, C_L, C_D) of the run; ``checkpoint``: resume from / checkpoint to this file
        (a long run spans sessions); ``seed``: the flow state of `seed_run` at its end for
        a sequenced run (without it, `seed_run` is run first); ``keep``: times at which to
        write the flow state to files."""
        parent = self.seed_run
        if parent is None and seed is not None:
            raise ValueError(f"{self.label} starts from rest; a seed flow state needs "
                             f"seed_dx > 0")
        if parent is not None and seed is None:
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "seed.npz"
                parent.run(progress=progress, keep={self.seed_t: path})
                seed = FlowState.load(path)
        sponge = OutflowSponge(width=self.sponge) if self.sponge > 0 else None
        if parent is not None:
            # the parent's description as its solver would give it, without building that
            # solver (its set-up takes about 44 s at dx = 0.015)
            grid, body, dt = _cylinder_setup(parent.dx, *parent._box(), parent.dt_factor,
                                             parent.spacing)
            wanted = {"grid": grid.to_dict(), "Re": 100.0, "dt": dt, "body": body.to_dict(),
                      "sponge": None if sponge is None else sponge.to_dict()}
            try:
                check_description(seed.meta, wanted)
                if missing := sorted(set(wanted) - set(seed.meta)):
                    raise ValueError(f"it records no {missing}")
                if abs(seed.t - self.seed_t) > 0.5 * dt:
                    raise ValueError(f"it is the flow at t = {seed.t:g}")
            except ValueError as e:
                raise ValueError(f"the seed flow is not the run {parent.label} at t = "
                                 f"{self.seed_t:g}: {e}") from None
        return _cylinder_run(100.0, self.dx, *self._box(),
                             self.t_end, perturb=True, sponge=sponge, progress=progress,
                             checkpoint=checkpoint, dt_factor=self.dt_factor,
                             spacing=self.spacing, seed=seed, keep=keep)

    def state_path(self, directory: str | Path, t: float) -> Path:
        """Where `run_resumable` keeps this run's flow state at time ``t``."""
        return Path(directory) / f"{self.label}.t{t:g}.state.npz"

    def run_resumable(self, work: str | Path, progress: bool = False,
                      keep: tuple[float, ...] = ()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`run` with its flow state checkpointed to ``work``, so that an interrupted run
        resumes where it stopped: ``work/<label>.checkpoint.npz`` (every 1000 steps,
        deleted when the run completes). A sequenced run starts from the flow state
        ``state_path(work, seed_t)`` of `seed_run`; where that file is missing the parent
        is run first, itself resumably, and its state kept there for later runs.
        ``keep``: times at which this run's state is kept the same way."""
        work = Path(work)
        work.mkdir(parents=True, exist_ok=True)
        seed, parent = None, self.seed_run
        if parent is not None:
            seed_file = parent.state_path(work, self.seed_t)
            if not seed_file.exists():
                # not <label>.checkpoint.npz: that may be a longer run of the same grid
                partial = work / f"{parent.label}.to{self.seed_t:g}.checkpoint.npz"
                parent.run(progress=progress, checkpoint=partial,
                           keep={self.seed_t: seed_file})
                partial.unlink(missing_ok=True)
            seed = FlowState.load(seed_file)
        checkpoint = work / f"{self.label}.checkpoint.npz"
        history = self.run(progress=progress, checkpoint=checkpoint, seed=seed,
                           keep={t: self.state_path(work, t) for t in keep})
        checkpoint.unlink(missing_ok=True)
        return history

    def _box(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return (-2.0, self.edge), (-self.ylim, self.ylim)

    def _settings(self) -> dict[str, float]:
        return {"dx": self.dx, "edge": self.edge, "sponge": self.sponge,
                **{name: getattr(self, name) for name, _, _ in self._VARIANTS}}

    def save(self, path: str | Path, t: np.ndarray, cl: np.ndarray, cd: np.ndarray) -> None:
        """Store a history of this run with its settings (read back by `load`)."""
        np.savez_compressed(path, t=t, cl=cl, cd=cd, solver=SOLVER_REVISION,
                            **self._settings())

    def load(self, path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A history saved by the domain study, refused unless it is this run's and its
        forces come from this revision of the solver."""
        d = np.load(path)
        # files written before the revision was recorded hold revision-1 forces
        revision = int(d["solver"]) if "solver" in d.files else 1
        if revision != SOLVER_REVISION:
            raise ValueError(f"{path} holds forces of solver revision {revision}, this is "
                             f"revision {SOLVER_REVISION} (see SOLVER_REVISION); run it again")
        # files written before a setting existed ran at its default
        defaults = {name: default for name, _, default in self._VARIANTS}
        saved = {k: float(d[k]) if k in d.files else defaults[k] for k in self._settings()}
        # a run takes round(t_end / dt) steps, so it ends within half a step of t_end
        half_step = 0.5 * self.dt_factor * self.dx
        if saved != self._settings() or abs(float(d["t"][-1]) - self.t_end) > half_step:
            raise ValueError(f"{path} holds {saved} up to t = {float(d['t'][-1]):g}, "
                             f"not the run {self}")
        return d["t"], d["cl"], d["cd"]


# the full run is the finest grid of the domain study (100 points per D) with the outflow
# edge 40 D downstream and a 16 D sponge, started from the developed dx = 0.015 wake at
# t = 48 because from rest it would take 12-16 h (docs/validation.md, "Grid sequencing");
# the coarse one is the study's x = 22 box at 20 points per D
CYLINDER100 = {
    "coarse": WakeRun(dx=0.05, edge=22.0, sponge=10.0, t_end=80.0, window=40.0),
    "full": WakeRun(dx=0.01, edge=40.0, sponge=16.0, t_end=74.0, window=18.0,
                    seed_dx=0.015, seed_t=48.0),
}


def case_cylinder100(level: str = "coarse", history: str | Path | None = None,
                     checkpoint_dir: str | Path | None = None) -> list[Check]:
    """Strouhal number, mean drag and lift amplitude of the Re = 100 wake.

    ``history``: an .npz written by benchmarks/cylinder_domain_study.py for exactly this
    level's `WakeRun`, evaluated instead of running it again (the run is deterministic).
    ``checkpoint_dir``: run it with `WakeRun.run_resumable` there (the full level takes
    hours; a rerun after an interruption resumes).
    """
    run = CYLINDER100[level]
    if level == "coarse":
        # coarse-grid bands (20 points per diameter) around the converged coarse values
        # (St 0.161, C_D 1.37-1.38, amplitude 0.32-0.35), wide enough for the remaining
        # domain dependence and narrow enough to catch a wrong sign, factor or frequency
        st_rng, cd_rng, cl_rng = (0.155, 0.170), (1.30, 1.45), (0.28, 0.40)
    else:
        st_rng, cd_rng, cl_rng = (0.164, 0.167), (1.33, 1.37), (0.32, 0.34)
    progress = level == "full"
    if history is not None:
        t, cl, cd = run.load(history)
    elif checkpoint_dir is not None:
        t, cl, cd = run.run_resumable(checkpoint_dir, progress=progress)
    else:
        t, cl, cd = run.run(progress=progress)
    sh = shedding_stats(t, cl, cd, float(t[-1]) - run.window)
    measured = [
        (f"Strouhal number ({run.label})", sh.strouhal, st_rng),
        ("mean C_D", sh.mean_cd, cd_rng),
        ("C_L amplitude", sh.cl_amplitude, cl_rng),
    ]
    return [
        Check("cylinder Re=100", quantity, value, f"{lo}-{hi}", "in range", lo <= value <= hi)
        for quantity, value, (lo, hi) in measured
    ]


# -- flat plate -------------------------------------------------------------------------------
def _coarse_box(dx: float) -> Grid:
    return Grid((-1.44, 2.16), (-0.96, 0.96), dx)


def _plate_lift(dx: float, alpha: float, t_end: float, box: Grid | None = None):
    grid = box or Grid((-1.395, 2.175), (-0.885, 0.885), dx)
    solver = FlowSolver(grid, Re=200.0, dt=0.4 * dx, motion=FixedAngle(alpha))
    h = _history(solver, round(t_end / solver.dt))
    return h["t"], h["cl"], h["circulation"]


def _roundoff(float64: float, float32: float) -> float:
    """Tolerance of an identity that holds to round-off, in the precision the solvers are
    built with now (`gustctrl validate --dtype float32` runs the table in float32, whose
    round-off is ~5e8 times float64's; the float32 values are ~10x what it gives)."""
    import torch

    from gustctrl.flow.solver import default_dtype

    return float32 if default_dtype() == torch.float32 else float64


def _fmt(tol: float) -> str:
    return f"{tol:g}".replace("e-0", "e-")


def case_plate(level: str = "coarse") -> list[Check]:
    dx = 0.03 if level == "coarse" else 0.015
    rows = []
    _, cl0, _ = _plate_lift(dx, 0.0, 0.5)
    sym = float(np.abs(cl0[10:]).max())
    tol = _roundoff(1e-8, 3e-5)
    rows.append(Check("plate", "max |C_L| at alpha = 0", sym, 0.0, f"< {_fmt(tol)}", sym < tol))
    t5, cl5, gam5 = _plate_lift(dx, math.radians(5.0), 1.0)
    final = float(cl5[-1])
    rows.append(
        Check(
            "plate",
            "C_L at alpha = +5 deg, t = 1",
            final,
            "< 0 (C_L ~ -2 pi alpha)",
            "sign and 0.3-1.0 of 2 pi alpha",
            -0.55 < final < -0.16,
        )
    )
    kelvin = float(np.abs(gam5[t5 < 0.6]).max())
    tol = _roundoff(1e-10, 2e-6)
    rows.append(
        Check(
            "kelvin",
            "max |total circulation| before vorticity leaves",
            kelvin,
            0.0,
            f"< {_fmt(tol)}",
            kelvin < tol,
        )
    )
    return rows


def case_plate_convergence(level: str = "coarse") -> list[Check]:
    dxs = (0.06, 0.03, 0.015) if level == "coarse" else (0.03, 0.015, 0.0075)
    box = _coarse_box if level == "coarse" else (lambda dx: None)
    t_end, alpha = 1.0, math.radians(10.0)
    sample = np.linspace(0.2, t_end, 41)
    hist = []
    for dx in dxs:
        t, cl, _ = _plate_lift(dx, alpha, t_end + 1e-9, box(dx))
        hist.append(np.interp(sample, t, cl))
    e1 = float(np.abs(hist[0] - hist[2]).max())
    e2 = float(np.abs(hist[1] - hist[2]).max())
    rows = [
        Check(
            "plate convergence", f"max |C_L(dx={dxs[0]}) - C_L(dx={dxs[2]})|", e1, "-", "-", True
        ),
        Check(
            "plate convergence",
            f"max |C_L(dx={dxs[1]}) - C_L(dx={dxs[2]})|",
            e2,
            "-",
            "< half the coarser difference",
            e2 < 0.5 * e1,
        ),
        Check(
            "plate convergence", f"C_L(t=1), finest dx={dxs[2]}", float(hist[2][-1]), "-", "-", True
        ),
    ]
    return rows


def case_added_mass(level: str = "coarse") -> list[Check]:
    dx = 0.03 if level == "coarse" else 0.015
    tol = 0.2 if level == "coarse" else 0.1
    rows = []
    for name, d in (("quarter", -0.25), ("mid", 0.0)):
        grid = Grid((-1.395, 2.175), (-0.885, 0.885), dx)
        t_start, accel = 0.3, 2.0
        dt = 0.4 * dx
        solver = FlowSolver(
            grid,
            Re=200.0,
            dt=dt,
            pivot=d,
            motion=PitchRamp(accel, t_start=round(t_start / dt) * dt),
        )
        before = solver.step(round(t_start / dt)).cl
        c1, c2 = solver.step().cl, solver.step().cl
        # the circulatory lift keeps changing after the step; extrapolate it back linearly
        jump = (2 * c1 - c2) - before
        if name == "quarter":
            rows.append(
                Check(
                    "added mass",
                    "quarter-chord C_L jump / delta(alpha_ddot)",
                    jump / accel,
                    -math.pi / 8,
                    f"within {tol:.0%}",
                    _within(jump / accel, -math.pi / 8, tol),
                )
            )
        else:
            rows.append(
                Check(
                    "added mass",
                    "mid-chord |C_L jump| / delta(alpha_ddot)",
                    abs(jump) / accel,
                    0.0,
                    "< 0.05 (vs pi/8 = 0.39)",
                    abs(jump) / accel < 0.05,
                )
            )
    return rows


def impulse_balance(solver: FlowSolver, n: int) -> float:
    """Largest gap over ``n`` steps between the force on the body and minus the rate of
    change of the vorticity impulse P = (int y omega, -int x omega), relative to the
    largest force; lab components (the grid turns with a pitching body about its pivot)."""
    x, y = solver.grid.node_coords()
    area = solver.grid.dx**2

    def impulse() -> np.ndarray:
        w = solver.omega
        px, py = area * (y * w).sum(), -area * ((x - solver.pivot) * w).sum()
        alpha = solver.motion(solver.t)[0]
        c, s = math.cos(alpha), math.sin(alpha)
        return np.array([c * px - s * py, s * px + c * py])

    gaps, forces = [], []
    before = impulse()
    for _ in range(n):
        solver.step()
        after = impulse()
        force = solver.body_force()
        gaps.append(np.abs(force + (after - before) / solver.dt).max())
        forces.append(np.abs(force).max())
        before = after
    return float(max(gaps) / max(forces))


def case_momentum(level: str = "coarse") -> list[Check]:
    """The reported force is the momentum the scheme gives the fluid: in free space, with
    no vorticity at the box edge yet, it equals -d/dt of the vorticity impulse, step by
    step, to round-off for a plate at an angle and for a cylinder. For a plate pitching
    about its quarter chord the frame turns within each step, and the balance holds to
    the scheme's second order in dt."""
    dx = 0.03 if level == "coarse" else 0.015
    box = _coarse_box(dx) if level == "coarse" else Grid(dx=dx)
    plate_solver = FlowSolver(box, Re=200.0, dt=0.4 * dx, motion=FixedAngle(math.radians(10.0)))
    dxc = 0.05 if level == "coarse" else 0.02
    cyl_solver = FlowSolver(
        # wide enough that the vorticity diffused by t = 0.6 is ~1e-19 at the edge
        Grid((-3.0, 4.0), (-2.5, 2.5), dxc), body=cylinder(0.5, dx=dxc), Re=40.0,
        dt=0.4 * dxc,
    )
    rows = []
    for label, solver in (("plate, alpha = 10 deg, Re = 200", plate_solver),
                          ("cylinder, Re = 40", cyl_solver)):
        gap = impulse_balance(solver, round(0.6 / solver.dt))
        tol = _roundoff(1e-9, 1e-5)
        rows.append(Check(
            "momentum", f"max |F + dP/dt| / max |F|, {label} (dx={solver.grid.dx})",
            gap, 0.0, f"< {_fmt(tol)}", gap < tol,
        ))
    gaps = []
    for factor in (0.4, 0.2):
        pitching = FlowSolver(box, Re=200.0, dt=factor * dx, pivot=-0.25,
                              motion=PitchRamp(2.0, t_start=0.0))
        gaps.append(impulse_balance(pitching, round(0.48 / pitching.dt)))
    order = math.log2(gaps[0] / gaps[1])
    rows += [
        Check("momentum", f"same, plate pitching about c/4 from rest, alpha_ddot = 2 "
              f"(dx={dx}, dt=0.4dx)", gaps[0], 0.0, "< 1e-3", gaps[0] < 1e-3),
        Check("momentum", "its order in dt (dt = 0.4dx vs 0.2dx)", order, 2.0, ">= 1.8",
              order >= 1.8),
    ]
    return rows


CASES: dict[str, Callable[[str], list[Check]]] = {
    "lgf": case_lgf,
    "poisson": case_poisson,
    "lamb-oseen": case_lamb_oseen,
    "plate": case_plate,
    "added-mass": case_added_mass,
    "momentum": case_momentum,
    "plate-convergence": case_plate_convergence,
    "cylinder40": case_cylinder40,
    "cylinder100": case_cylinder100,
}


def run_cases(
    names: list[str] | None = None,
    level: str = "coarse",
    progress: Callable[[str], None] | None = None,
    checkpoint_dir: str | Path | None = None,
) -> list[Check]:
    """Run validation cases by name (all by default) and return every check.

    ``checkpoint_dir``: where the cases that can resume (those taking a
    ``checkpoint_dir`` argument: cylinder100) checkpoint their runs.
    """
    rows: list[Check] = []
    for name in list(CASES) if names is None else names:
        if name not in CASES:
            raise ValueError(f"unknown validation case {name!r}; choose from {sorted(CASES)}")
        if progress:
            progress(name)
        start = time.perf_counter()
        case = CASES[name]
        resumable = "checkpoint_dir" in inspect.signature(case).parameters
        got = case(level, checkpoint_dir=checkpoint_dir) if resumable else case(level)
        for row in got:
            row.seconds = time.perf_counter() - start
        rows.extend(got)
    return rows
