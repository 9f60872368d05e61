"""The documented upper limits of every size a user gives, in one table, and their check.

A size given on the command line or to the API (an episode's duration or step count, a
gust count, a case count, a sweep's values, a batch, a worker count, training sizes) is
checked here before any work starts, so a typing slip such as ``--duration 1e12`` or
``--values 0:1e9:1e-9`` is refused in one line naming the option and the limit instead
of running for hours or growing without bound in memory. Each limit sits far above any
run the package or the paper makes (the paper's episodes are 100 or 200 steps with at
most eight gusts) and keeps the memory of the work it bounds well under 1 GB; the table
is printed in docs/reliability.md.

The command line checks its options with these limits at parse time
(`gustctrl.cli._args.limited`); the library functions that take the same sizes
(`gustctrl.sim.resolve_steps`, `gustctrl.gusts.sample_gusts`,
`gustctrl.evaluation.cases.case_set`, `gustctrl.evaluation.Evaluator`,
`gustctrl.rl.config.TrainConfig.validate`, ...) call `check_limit` with the name of
their argument, so the API refuses what the command line refuses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gustctrl.errors import UsageError

__all__ = ["LIMITS", "Limit", "LimitError", "check_limit", "exceeds", "limit", "limits_table"]


class LimitError(UsageError):
    """A size above its documented limit (`LIMITS`); the message names the option."""


@dataclass(frozen=True)
class Limit:
    """The largest accepted value of one kind of size, with its unit and why it is there."""

    name: str
    maximum: float
    unit: str
    bounds: str

    def describe(self) -> str:
        """``"1,000 values per sweep"``."""
        m = self.maximum
        return f"{int(m):,} {self.unit}" if float(m).is_integer() else f"{m:g} {self.unit}"


_TABLE = (
    Limit("duration", 3000.0, "time units per episode",
          "episode length (simulate --duration, flow mode --time); 100,000 control steps "
          "at the paper's dt_control = 0.03, against the paper's 3 to 6"),
    Limit("episode_steps", 100_000, "control steps per episode",
          "--steps, n_steps, env.episode_steps and duration / dt_control"),
    Limit("solver_steps", 1_000_000, "solver steps per flow run",
          "simulate --flow: --time / --dt"),
    Limit("grid_cells", 2_000_000, "grid cells",
          "simulate --dx on the paper box (the paper grid, dx = 0.015, has 28,000)"),
    Limit("gusts", 64, "gusts per episode",
          "--gusts, --gust/--gusts-json, a case set's gust count (n<k>), env.n_gusts; each "
          "gust adds to every solver step (the paper's largest is 8)"),
    Limit("cases", 10_000, "cases per evaluation",
          "a case set's count (single-N), a cases JSON file, a '+' list"),
    Limit("sweep_values", 1_000, "values per sweep",
          "sweep kp --values/--inset, sweep pid --compare-kp (a start:stop:step range is "
          "counted before it is expanded)"),
    Limit("batch", 256, "plates per batched plant",
          "--batch of evaluate/sweep/compare/bench plant, Evaluator(batch=)"),
    Limit("workers", 64, "worker processes",
          "--workers, Evaluator(n_workers=); each spawned worker loads torch"),
    Limit("iterations", 100_000, "PPO iterations", "train --iterations, ppo.iterations"),
    Limit("num_envs", 1_024, "environments", "ppo.num_envs, ray.actors"),
    Limit("rollout_samples", 50_000, "samples per PPO iteration",
          "ppo.num_envs x the episode steps (or ppo.num_steps); also bounds "
          "ppo.num_minibatches and pretrain.batch_size"),
    Limit("window", 100, "measurements per observation window",
          "env.window (a rollout keeps a window per sample)"),
    Limit("episodes", 10_000, "episodes",
          "pretrain --episodes/--eval-episodes, pretrain.episodes"),
    Limit("epochs", 10_000, "epochs or evaluations",
          "ppo.update_epochs, pretrain.epochs and dagger_rounds, sweep pid --budget"),
    Limit("decisions", 1_000_000, "timed decisions per controller", "bench controller --decisions"),
    Limit("bench_steps", 100_000, "steps per timed block", "bench solver/plant --steps"),
    Limit("repeats", 1_000, "timed blocks", "bench --repeats"),
    Limit("threads", 256, "threads", "bench controller --threads, torch_threads"),
    Limit("curve_window", 100_000, "episodes", "curves --window"),
)

#: Every limit by name.
LIMITS: dict[str, Limit] = {lim.name: lim for lim in _TABLE}


def limit(kind: str) -> Limit:
    """The `Limit` called ``kind`` (KeyError naming the known ones otherwise)."""
    try:
        return LIMITS[kind]
    except KeyError:
        raise KeyError(f"no limit {kind!r}; known: {sorted(LIMITS)}") from None


def limits_table() -> str:
    """The limits as the Markdown table of docs/reliability.md (a test keeps them equal)."""
    rows = ["| limit | at most | given by |", "|---|---|---|"]
    rows += [f"| `{lim.name}` | {lim.describe()} | {lim.bounds} |" for lim in _TABLE]
    return "\n".join(rows)


def exceeds(kind: str, value: float, detail: str = "") -> str | None:
    """``"<value> is above the limit of <limit> (...)"`` if ``value`` is above the limit
    ``kind``, else None; ``detail`` says how a derived value follows from what was given."""
    lim = limit(kind)
    v = float(value)
    if not (math.isnan(v) or v > lim.maximum):
        return None
    how = f" ({detail})" if detail else ""
    return (f"{_fmt(value)}{how} is above the limit of {lim.describe()} (gustctrl.limits; "
            "see docs/reliability.md)")


def check_limit(kind: str, value: float, what: str, *, detail: str = "") -> float:
    """``value`` if it is at most the limit ``kind``, else `LimitError`.

    Parameters
    ----------
    kind : str
        A key of `LIMITS`.
    value : number
        The size asked for (a count, or a length in the limit's unit).
    what : str
        The option or argument as the user wrote it (``"--duration"``, ``"n_gusts"``),
        which the message starts with.
    detail : str
        How ``value`` follows from what was given, when it is derived (``"duration 1e12 /
        dt_control 0.03"``).
    """
    problem = exceeds(kind, value, detail)
    if problem:
        raise LimitError(f"{what}: {problem}")
    return value


def _fmt(value: float) -> str:
    if isinstance(value, int) and abs(value) < 1e15:
        return str(value)
    return f"{float(value):.4g}"
