"""Closed-loop simulation of a controller on a plant, the `Trajectory` it records, and its metrics.

One run: reset the plant with a gust sequence, then for each control step ask the
controller for alpha_ddot given the latest measurement and step the plant. The run stops
after ``n_steps`` or at the step that takes |alpha| past the pitch limit ("cut").
`simulate_batch` runs many such episodes on a batch of plants
(`gustctrl.plant.base.PlantBatch`), one batched plant step for all running episodes.
There is one episode loop (`_episodes`): `simulate` runs it on a one-slot batch of its
plant (`gustctrl.plant.base.PlantList`), which steps the plant exactly as a direct call.

Indexing: measurement 0 is the one `Plant.reset` returns (t = 0); action k is computed
from measurement k and held over step k; measurement k+1 is taken at the end of step k,
and the reward of step k uses its C_L (gustctrl/reward.py).

Metrics (`metrics`) use the samples the reward sees: C_L at measurements 1..n and the
applied actions 0..n-1. The paper's norms ||C_L||_2 and ||alpha_ddot||_2 are computed
as discrete approximations of the L2 norm of the time history,

    ||x||_2 = sqrt( sum_k x_k^2 * dt_control ),

so they do not depend on the sampling rate and equal the RMS value times sqrt(duration).
(The plain vector norm sqrt(sum x_k^2) is ``||x||_2 / sqrt(dt_control)``, 5.77 times
larger at dt = 0.03.) The lift norm is taken of the tracking error C_L - C_Lref, which is
C_L itself for the paper's C_Lref = 0.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gustctrl.controllers.base import Controller, Reference, require_controller
from gustctrl.errors import DivergenceError
from gustctrl.gusts import Gust, GustSequence, as_gust_sequence
from gustctrl.limits import check_limit
from gustctrl.plant.base import Measurement, Plant, PlantBatch, PlantList, require_plant
from gustctrl.reward import RewardConfig, episode_rewards

__all__ = ["Trajectory", "episode_duration", "iter_batch", "metrics", "replay",
           "resolve_steps", "saturated_steps", "simulate", "simulate_batch"]

_FORMAT = "gustctrl-trajectory-1"
_SERIES = ("t", "cl", "cd", "alpha", "alpha_dot", "cl_ref")
_STEP_SERIES = ("commanded", "applied", "rewards")


def episode_duration(n_gusts: int) -> float:
    """The paper's episode length for ``n_gusts`` gusts: 3 time units up to three gusts,
    6 for eight; in general max(3, 0.75 n), so that the last gust (t0 ~ 0.5 n) has passed."""
    return max(3.0, 0.75 * int(n_gusts))


def resolve_steps(dt_control: float, n_gusts: int = 0, duration: float | None = None,
                  n_steps: int | None = None) -> int:
    """Number of control steps from ``n_steps``, or ``duration``, or the gust count."""
    if n_steps is not None and duration is not None:
        raise ValueError("give duration or n_steps, not both")
    if n_steps is not None:
        if isinstance(n_steps, bool) or not isinstance(n_steps, int | np.integer) or n_steps < 1:
            raise ValueError(f"n_steps must be a positive integer, got {n_steps!r}")
        return int(check_limit("episode_steps", int(n_steps), "n_steps"))
    if duration is None:
        duration = episode_duration(n_gusts)
    duration = float(duration)
    if not math.isfinite(duration) or duration <= 0:
        raise ValueError(f"duration must be a positive number of time units, got {duration!r}")
    check_limit("duration", duration, "duration")
    check_limit("episode_steps", duration / dt_control, "duration",
                detail=f"{duration:g} / dt_control {dt_control:g} control steps")
    n = round(duration / dt_control)
    if n < 1 or abs(n * dt_control - duration) > 1e-9 * max(1.0, duration):
        raise ValueError(f"duration = {duration} must be a whole number of control steps "
                         f"dt_control = {dt_control}")
    return n


@dataclass
class Trajectory:
    """Everything a closed-loop run recorded.

    Attributes
    ----------
    t, cl, cd, alpha, alpha_dot, cl_ref : numpy.ndarray, shape (n + 1,)
        Measurement series; index 0 is the measurement at reset.
    cdp : numpy.ndarray, shape (n + 1, n_sensors)
        Pressure-jump coefficients.
    commanded, applied : numpy.ndarray, shape (n,)
        Controller output and the action the plant applied after saturation, per step.
    rewards : numpy.ndarray, shape (n,)
        Per-step reward (gustctrl/reward.py); the cut penalty is on the last step.
    cut : bool
        Whether the run ended at the pitch limit.
    dt_control : float
    action_limits : (float, float)
    meta : dict
        Plant config, controller spec, gusts and reward config (JSON-serialisable).
    """

    t: np.ndarray
    cdp: np.ndarray
    cl: np.ndarray
    cd: np.ndarray
    alpha: np.ndarray
    alpha_dot: np.ndarray
    cl_ref: np.ndarray
    commanded: np.ndarray
    applied: np.ndarray
    rewards: np.ndarray
    cut: bool
    dt_control: float
    action_limits: tuple[float, float]
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.applied)
        for name in _SERIES:
            if len(getattr(self, name)) != n + 1:
                raise ValueError(f"Trajectory.{name} must have n_steps + 1 = {n + 1} samples")
        for name in _STEP_SERIES:
            if len(getattr(self, name)) != n:
                raise ValueError(f"Trajectory.{name} must have n_steps = {n} samples")
        self.cdp = np.asarray(self.cdp, dtype=float).reshape(n + 1, -1)
        self.action_limits = (float(self.action_limits[0]), float(self.action_limits[1]))

    @property
    def n_steps(self) -> int:
        return len(self.applied)

    def metrics(self) -> dict[str, float | int | bool]:
        """Summary metrics, see `metrics`."""
        return metrics(self)

    def measurements(self) -> Iterator[Measurement]:
        """The recorded measurements, rebuilt as `Measurement` objects (replay a controller)."""
        for k in range(self.n_steps + 1):
            yield Measurement(
                t=float(self.t[k]), cdp=self.cdp[k].copy(), cl=float(self.cl[k]),
                cd=float(self.cd[k]), alpha=float(self.alpha[k]),
                alpha_dot=float(self.alpha_dot[k]),
                action=float(self.applied[k - 1]) if k > 0 else 0.0,
            )

    # -- storage -----------------------------------------------------------------------
    def _header(self) -> dict[str, Any]:
        return {"format": _FORMAT, "cut": bool(self.cut), "dt_control": float(self.dt_control),
                "action_limits": list(self.action_limits), "meta": self.meta}

    def save(self, path: str | Path) -> Path:
        """Write to ``.npz`` (exact) or ``.csv`` (one row per measurement), by suffix."""
        path = Path(path)
        if path.suffix == ".npz":
            arrays = {name: getattr(self, name) for name in (*_SERIES, *_STEP_SERIES, "cdp")}
            np.savez(path, header=np.array(json.dumps(self._header())), **arrays)
        elif path.suffix == ".csv":
            path.write_text(self.to_csv())
        else:
            raise ValueError(f"trajectory file must end in .npz or .csv, got {str(path)!r}")
        return path

    def to_csv(self) -> str:
        """CSV text: ``#`` header lines with the metadata, then row k = measurement k and
        the step that starts there (its commanded and applied action and its reward;
        empty on the last row)."""
        buf = io.StringIO()
        buf.write(f"# {json.dumps(self._header())}\n")
        cdp_cols = [f"cdp_{i + 1}" for i in range(self.cdp.shape[1])]
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(["k", *_SERIES, *cdp_cols, "commanded", "applied", "reward"])
        for k in range(self.n_steps + 1):
            row = [k] + [repr(float(getattr(self, s)[k])) for s in _SERIES]
            row += [repr(float(v)) for v in self.cdp[k]]
            if k < self.n_steps:
                row += [repr(float(self.commanded[k])), repr(float(self.applied[k])),
                        repr(float(self.rewards[k]))]
            else:
                row += ["", "", ""]
            writer.writerow(row)
        return buf.getvalue()

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a file written by `save` (``.npz`` or ``.csv``)."""
        path = Path(path)
        if path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                header = json.loads(str(data["header"]))
                arrays = {name: np.array(data[name]) for name in (*_SERIES, *_STEP_SERIES, "cdp")}
        elif path.suffix == ".csv":
            header, arrays = _parse_csv(path.read_text())
        else:
            raise ValueError(f"trajectory file must end in .npz or .csv, got {str(path)!r}")
        if header.get("format") != _FORMAT:
            raise ValueError(f"{str(path)!r} is not a gustctrl trajectory "
                             f"({header.get('format')!r})")
        return cls(cut=bool(header["cut"]), dt_control=float(header["dt_control"]),
                   action_limits=tuple(header["action_limits"]), meta=header.get("meta", {}),
                   **arrays)


def _parse_csv(text: str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    lines = text.splitlines()
    if not lines or not lines[0].startswith("# "):
        raise ValueError("trajectory CSV must start with a '# {...}' header line")
    header = json.loads(lines[0][2:])
    rows = list(csv.reader(lines[1:]))
    names, body = rows[0], rows[1:]
    cols = {name: [r[i] for r in body] for i, name in enumerate(names)}
    arrays = {s: np.array(cols[s], dtype=float) for s in _SERIES}
    cdp_names = [c for c in names if c.startswith("cdp_")]
    arrays["cdp"] = np.array([[float(r[names.index(c)]) for c in cdp_names] for r in body])
    for s, col in (("commanded", "commanded"), ("applied", "applied"), ("rewards", "reward")):
        arrays[s] = np.array(cols[col][:-1], dtype=float)
    return header, arrays


def metrics(traj: Trajectory) -> dict[str, float | int | bool]:
    """Summary metrics of a run (see the module docstring for the conventions).

    Returns
    -------
    dict
        ``reward`` (episode sum, the paper's figure of merit), ``cl_norm`` (||C_L -
        C_Lref||_2), ``action_norm`` (||alpha_ddot||_2 of the applied actions), ``iae`` and
        ``ise`` (integrals of |e| and e^2 dt), ``peak_cl`` (max |C_L|), ``max_alpha``
        (max |alpha|), ``saturated_fraction`` (share of steps whose applied action sits at
        a saturation limit),
        ``n_steps``, ``duration`` and ``cut``.
    """
    dt = float(traj.dt_control)
    err = traj.cl[1:] - traj.cl_ref[1:]
    a = traj.applied
    n = traj.n_steps
    with np.errstate(over="ignore", invalid="ignore"):  # reported below instead
        out = {
            "reward": float(np.sum(traj.rewards)),
            "cl_norm": float(math.sqrt(np.sum(err**2) * dt)),
            "action_norm": float(math.sqrt(np.sum(a**2) * dt)),
            "iae": float(np.sum(np.abs(err)) * dt),
            "ise": float(np.sum(err**2) * dt),
            "peak_cl": float(np.max(np.abs(traj.cl[1:]))) if n else 0.0,
            "max_alpha": float(np.max(np.abs(traj.alpha))),
            "saturated_fraction": _saturated_fraction(a, traj.action_limits),
            "n_steps": int(n),
            "duration": float(n * dt),
            "cut": bool(traj.cut),
        }
    # A metric that overflows (a lift of 1e200 squares to inf) is the run's divergence,
    # never a number in a table, a cache entry or a JSON file.
    bad = [k for k, v in out.items() if isinstance(v, float) and not math.isfinite(v)]
    if bad:
        raise DivergenceError("the run", n, float(traj.t[-1]) if n else 0.0,
                              f"metric {bad[0]} = {out[bad[0]]} (peak |C_L| "
                              f"{out['peak_cl']:.3g})")
    return out


def saturated_steps(applied: np.ndarray, limits: tuple[float, float]) -> np.ndarray:
    """Mask of the steps whose applied action sits at one of the plant's limits.

    Counted on the applied action, not on commanded != applied: a PID clips its own
    output, so its commands never exceed the limits.
    """
    lo, hi = limits
    tol = 1e-9 * (hi - lo)
    applied = np.asarray(applied)
    return (applied <= lo + tol) | (applied >= hi - tol)


def _saturated_fraction(applied: np.ndarray, limits: tuple[float, float]) -> float:
    if applied.size == 0:
        return 0.0
    return float(np.mean(saturated_steps(applied, limits)))


def _controller_meta(controller: Controller) -> dict[str, Any]:
    try:
        return json.loads(json.dumps(controller.spec()))
    except (TypeError, AttributeError, ValueError):
        return {"type": type(controller).__name__, "unserialisable": repr(controller)}


def _reference(controller: Controller, reward: RewardConfig, cl_ref: Any) -> Reference:
    if cl_ref is not None:
        return Reference(cl_ref)
    own = getattr(controller, "reference", None)
    return own if isinstance(own, Reference) else Reference(reward.cl_ref)


def _start(controller: Controller, plant: Plant | PlantBatch) -> None:
    bind = getattr(controller, "bind", None) or controller.check_plant
    bind(plant)
    controller.reset()


def _command(controller: Controller, m: Measurement, k: int) -> float:
    """The controller's action for measurement ``m`` of step ``k``, checked to be finite."""
    a = controller(m)
    try:
        a = float(a)
    except (TypeError, ValueError):
        raise TypeError(f"controller returned {a!r} at step {k}; expected a real "
                        "number") from None
    if not math.isfinite(a):
        raise ValueError(f"controller {type(controller).__name__} returned {a} at step "
                         f"{k} (t = {m.t:.4g}) from a measurement with C_L = {m.cl!r}")
    return a


def _trajectory(plant: Plant | PlantBatch, controller: Controller, gusts: GustSequence,
                reward: RewardConfig, ref: Reference, history: list[Measurement],
                commanded: list[float], cut: bool) -> Trajectory:
    series = {name: np.array([getattr(h, name) for h in history], dtype=float)
              for name in ("t", "cl", "cd", "alpha", "alpha_dot")}
    ref_samples = ref.samples(series["t"])
    applied = np.array([float(h.action) for h in history[1:]])
    rewards = episode_rewards(series["cl"][1:], applied, cut, reward, cl_ref=ref_samples[1:],
                              times=series["t"][1:])
    return Trajectory(
        cdp=np.array([np.asarray(h.cdp, dtype=float) for h in history]),
        cl_ref=ref_samples, commanded=np.array(commanded), applied=applied,
        rewards=rewards, cut=bool(cut), dt_control=float(plant.dt_control),
        action_limits=tuple(plant.action_limits),
        meta={"plant": plant.config(), "controller": _controller_meta(controller),
              "gusts": gusts.to_list(), "reward": reward.to_dict()},
        **series,
    )


def simulate(plant: Plant, controller: Controller,
             gusts: GustSequence | list[Gust] | None = None, duration: float | None = None, *,
             n_steps: int | None = None, reward: RewardConfig | None = None,
             cl_ref: Any = None, progress: bool = False,
             callback: Callable[[int, Plant, Measurement], None] | None = None) -> Trajectory:
    """Run ``controller`` in closed loop on ``plant`` through ``gusts``.

    Parameters
    ----------
    plant : Plant
        Reset at the start of the run.
    controller : Controller
        Bound to the plant (`Controller.bind`: checks the control step, adopts the
        saturation limits) and reset.
    gusts : GustSequence or list of Gust, optional
        The disturbance (none by default).
    duration : float, optional
        Length in convective time units, a whole number of control steps. Default
        `episode_duration(len(gusts))`: 3 (100 steps) up to three gusts, 6 for eight.
    n_steps : int, optional
        Number of control steps, instead of ``duration``.
    reward : RewardConfig, optional
        Reward weights and the default C_Lref (default: the paper's, `RewardConfig()`).
    cl_ref : float, callable or array_like, optional
        Reference for the reward and the error metrics. Default: the controller's
        ``reference`` if it has one, else ``reward.cl_ref``.
    progress : bool
        Show a tqdm progress bar over the steps.
    callback : callable, optional
        ``callback(k, plant, measurement)`` after the reset (k = 0) and after each step
        (k = 1, 2, ...: the measurement at t = k dt_control), with the plant in that
        state: to render flow snapshots or record fields. It must not step the plant.

    Returns
    -------
    Trajectory
        Shorter than ``n_steps`` if the run was cut at the pitch limit.

    See Also
    --------
    simulate_batch : many runs at once on a batch of plants.
    """
    require_plant(plant)
    require_controller(controller)
    gusts = as_gust_sequence(gusts)
    reward = RewardConfig() if reward is None else reward
    n = resolve_steps(float(plant.dt_control), len(gusts), duration, n_steps)

    from gustctrl.progress import progress_bar as tqdm

    with tqdm(total=n, disable=not progress, desc="simulate", leave=False) as bar:
        def measured(_: int, k: int, m: Measurement) -> None:
            if callback is not None:
                callback(k, plant, m)
            if k:
                bar.update()

        # the batched loop on a one-slot batch of this plant: one episode loop for both
        ((_, traj),) = _episodes(PlantList([plant]), [controller], [gusts], [n], reward,
                                 cl_ref, bind_to=plant, on_measurement=measured)
    return traj


def replay(plant: Plant, controller: Controller, traj: Trajectory) -> np.ndarray:
    """``controller``'s actions on the measurements that drove ``traj``, ``(n_steps,)``.

    The controller is bound to ``plant`` and reset as `simulate` does, then fed the
    recorded measurements 0..n-1 in order (open loop: its actions are not applied), so
    its output can be compared with ``traj.commanded`` on the same inputs, e.g. an
    exported controller against the policy it came from.
    """
    require_plant(plant)
    require_controller(controller)
    _start(controller, plant)
    ms = list(traj.measurements())[: traj.n_steps]
    return np.array([_command(controller, m, k) for k, m in enumerate(ms)])


@dataclass
class _Slot:
    """A run in progress in one slot of a batch."""

    index: int
    controller: Controller
    gusts: GustSequence
    n_steps: int
    ref: Reference
    history: list[Measurement]
    commanded: list[float] = field(default_factory=list)


def iter_batch(plants: PlantBatch, controllers: Controller | Sequence[Controller],
               gusts: Sequence[GustSequence | list[Gust] | None], duration: float | None = None,
               *, n_steps: int | Sequence[int | None] | None = None,
               reward: RewardConfig | None = None, cl_ref: Any = None,
               progress: bool = False) -> Iterator[tuple[int, Trajectory]]:
    """`simulate_batch`, yielding ``(run index, trajectory)`` as each run finishes."""
    require_plant(plants, "plants", batch=True)
    gusts = [as_gust_sequence(g) for g in gusts]
    n_runs = len(gusts)
    many = isinstance(controllers, Sequence) and not isinstance(controllers, str)
    if many:
        ctrls = list(controllers)
        if len(ctrls) != n_runs:
            raise ValueError(f"give one controller per run ({n_runs}) or one for all, "
                             f"got {len(ctrls)}")
    else:
        ctrls = [controllers] * n_runs
    for i, c in enumerate(ctrls):
        require_controller(c, f"controllers[{i}]" if many else "controllers")
    steps = list(n_steps) if isinstance(n_steps, Sequence) else [n_steps] * n_runs
    if len(steps) != n_runs:
        raise ValueError(f"give one n_steps per run ({n_runs}) or one for all, got "
                         f"{len(steps)}")
    reward = RewardConfig() if reward is None else reward
    dt = float(plants.dt_control)
    lengths = [resolve_steps(dt, len(g), duration, s) for g, s in zip(gusts, steps, strict=True)]

    from gustctrl.progress import progress_bar as tqdm

    with tqdm(total=n_runs, disable=not progress, desc="simulate batch", leave=False) as bar:
        for done in _episodes(plants, ctrls, gusts, lengths, reward, cl_ref):
            yield done
            bar.update()


def _episodes(plants: PlantBatch, ctrls: list[Controller], gusts: list[GustSequence],
              lengths: list[int], reward: RewardConfig, cl_ref: Any, *,
              bind_to: Plant | None = None,
              on_measurement: Callable[[int, int, Measurement], None] | None = None
              ) -> Iterator[tuple[int, Trajectory]]:
    """The episode loop: run i of ``ctrls[i]`` through ``gusts[i]`` for ``lengths[i]``
    steps, the runs given to the slots of ``plants`` in order, a slot whose run ends
    starting the next; yields ``(run index, trajectory)`` as each run finishes.

    The controllers are bound to ``bind_to`` (default ``plants``: `simulate` binds them
    to its plant, not to the one-slot batch around it). ``on_measurement(i, k,
    measurement)`` sees measurement k of run i as it is taken (k = 0 at the reset).
    """
    n_runs = len(gusts)
    slots: dict[int, _Slot] = {}
    queue = iter(range(n_runs))

    def record(s: _Slot, m: Measurement) -> None:
        s.history.append(m)
        if on_measurement is not None:
            on_measurement(s.index, len(s.history) - 1, m)

    def fill(free: list[int]) -> None:
        """Start the next runs in the ``free`` slots (one batched reset)."""
        started = []
        for b in free:
            i = next(queue, None)
            if i is None:
                break
            ctrl = ctrls[i]
            # one controller object may serve several runs, but a running one holds the
            # state of its run: a concurrent run gets its own copy
            if any(s.controller is ctrl for s in slots.values()):
                ctrl = copy.deepcopy(ctrl)
            ref = _reference(ctrl, reward, cl_ref)
            _start(ctrl, plants if bind_to is None else bind_to)
            slots[b] = _Slot(i, ctrl, gusts[i], lengths[i], ref, [])
            started.append(b)
        if started:
            first = plants.reset([slots[b].gusts for b in started], started)
            for b, m in zip(started, first, strict=True):
                record(slots[b], m)

    fill(list(range(plants.batch)))
    commands = np.zeros(plants.batch)
    while slots:
        active = np.zeros(plants.batch, dtype=bool)
        for b, s in slots.items():
            a = _command(s.controller, s.history[-1], len(s.commanded))
            commands[b] = a
            s.commanded.append(a)
            active[b] = True
        out = plants.step(commands, active)
        if out.diverged:
            b, exc = next(iter(out.diverged.items()))
            raise exc
        done = []
        for b, s in slots.items():
            record(s, out.measurements[b])
            if out.cut[b] or len(s.commanded) == s.n_steps:
                done.append(b)
        for b in done:
            s = slots.pop(b)
            yield s.index, _trajectory(plants, s.controller, s.gusts, reward, s.ref,
                                       s.history, s.commanded, bool(out.cut[b]))
        if done:
            fill(done)


def simulate_batch(plants: PlantBatch, controllers: Controller | Sequence[Controller],
                   gusts: Sequence[GustSequence | list[Gust] | None],
                   duration: float | None = None, *,
                   n_steps: int | Sequence[int | None] | None = None,
                   reward: RewardConfig | None = None, cl_ref: Any = None,
                   progress: bool = False) -> list[Trajectory]:
    """Run many closed-loop episodes on a batch of plants, ``plants.batch`` at a time.

    Run i is `simulate` of ``controllers[i]`` through ``gusts[i]``; the runs are given to
    the slots in order, and a slot whose run ends starts the next one, so a batched
    plant (`gustctrl.plant.ibpm.BatchedIBPMPlant`) marches all its running plates in one
    solver call per step. Each trajectory equals the one `simulate` gives on the
    plant of one slot, to round-off of the batched solver (bit for bit on a
    `gustctrl.plant.base.PlantList`).

    Parameters
    ----------
    plants : PlantBatch
        E.g. `gustctrl.plant.factory.make_plant_batch` (``"ibpm"``, ``batch=24``,
        ``dtype="float32"``).
    controllers : Controller or sequence of Controller
        One for all runs or one per run. A controller object shared by runs that are in
        progress at the same time is deep-copied for each further run, so runs never
        share a controller's state.
    gusts : sequence of GustSequence
        One disturbance per run; the number of runs.
    duration, n_steps, reward, cl_ref
        As for `simulate`; ``n_steps`` may also be one value per run.
    progress : bool
        Show a tqdm progress bar over the finished runs.

    Returns
    -------
    list of Trajectory
        In the order of ``gusts``.

    Raises
    ------
    gustctrl.flow.errors.SolverDivergedError
        If the flow of a slot blows up (the batch stops there, as `simulate` would).
    """
    out: list[Trajectory | None] = [None] * len(gusts)
    for i, traj in iter_batch(plants, controllers, gusts, duration, n_steps=n_steps,
                              reward=reward, cl_ref=cl_ref, progress=progress):
        out[i] = traj
    return out  # type: ignore[return-value]
