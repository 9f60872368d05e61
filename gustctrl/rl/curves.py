"""Learning curves: the per-iteration CSV a run writes, and the paper-style plot of several runs.

The plot follows the paper's Figs. learning_mid_single / learning_mid_three /
learning_quarter_single: episode reward against episode (one episode of every parallel
environment per iteration), the mean over seeds as a solid line with a +-1 std band,
and a dashed moving average (window 50) of the mean. `plot_refine_curve` draws a
refinement's rounds (`gustctrl.rl.refine`).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from gustctrl.errors import file_problem

__all__ = ["moving_average", "plot_learning_curves", "plot_refine_curve", "read_curve_csv",
           "write_curve_csv"]


def write_curve_csv(path: str | Path, rows: Sequence[Mapping[str, float]]) -> Path:
    """Write the curve (one row per iteration) atomically; columns from the first row."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as f:
        if rows:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    os.replace(tmp, path)
    return path


def read_curve_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a curve CSV as float arrays; ValueError naming the file, and the row and
    column of a value that is not a number (FileNotFoundError if it does not exist)."""
    path = Path(path)
    problem = file_problem(path)
    if problem:
        raise (FileNotFoundError if "exist" in problem else ValueError)(
            f"learning curve {path} {problem}")
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"learning curve {path} is not a CSV file ({exc})") from None
    if not rows:
        raise ValueError(f"learning curve {path} has no rows")
    if "mean_reward" not in rows[0]:
        raise ValueError(f"learning curve {path} has no 'mean_reward' column")
    out = {}
    for k in rows[0]:
        values = []
        for i, r in enumerate(rows):
            try:
                values.append(float(r[k]))
            except (TypeError, ValueError):
                # row i + 2: the header is line 1
                raise ValueError(f"learning curve {path}, line {i + 2}, column {k!r}: "
                                 f"{r[k]!r} is not a number") from None
        out[k] = np.array(values)
    return out


def moving_average(x: np.ndarray, window: int = 50) -> np.ndarray:
    """Trailing moving average, over the available samples at the start (same length as x)."""
    if window < 1:
        raise ValueError(f"moving-average window must be >= 1, got {window}")
    x = np.asarray(x, dtype=float)
    c = np.cumsum(np.insert(x, 0, 0.0))
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def plot_learning_curves(runs: Mapping[str, Sequence[str | Path]], path: str | Path,
                         window: int = 50, title: str | None = None,
                         ylim: tuple[float, float] | None = None) -> Path:
    """Plot mean/std over seeds and the moving average for each labelled group of runs.

    Parameters
    ----------
    runs : mapping label -> list of CSV paths
        Each label's runs (seeds) are cut to the shortest and averaged per iteration.
    path : str or Path
        Output PNG.
    window : int
        Moving-average window in episodes (the paper's 50).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gustctrl.result_plots import save_figure

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    for k, (label, files) in enumerate(runs.items()):
        if not files:
            raise ValueError(f"run group {label!r} has no curve files")
        curves = [read_curve_csv(f)["mean_reward"] for f in files]
        n = min(len(c) for c in curves)
        data = np.vstack([c[:n] for c in curves])
        mean, std = np.nanmean(data, 0), np.nanstd(data, 0)
        ep = np.arange(1, n + 1)
        color = f"C{k}"
        seeds = f" ({len(files)} runs)" if len(files) > 1 else ""
        ax.plot(ep, mean, color=color, lw=1.2, label=f"{label}{seeds}")
        if len(files) > 1:
            ax.fill_between(ep, mean - std, mean + std, color=color, alpha=0.25, lw=0)
        ax.plot(ep, moving_average(mean, window), color=color, lw=1.2, ls="--")
    # The paper counts PPO iterations (each a batch of parallel episodes) as "episodes".
    ax.set_xlabel("Episodes (PPO iterations)")
    ax.set_ylabel("Episode rewards")
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_title(title or f"learning curves (dashed: moving average of {window})")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    path = save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path


def plot_refine_curve(csv_path: str | Path, path: str | Path, title: str | None = None) -> Path:
    """The curve of a refinement (`gustctrl.rl.refine`): the policy's and the base law's
    mean reward per round on that round's fresh training cases (top), and their paired
    difference per round with its moving average over 10 rounds (bottom)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gustctrl.result_plots import save_figure

    c = read_curve_csv(csv_path)
    for key in ("round", "base_reward", "difference", "wins"):
        if key not in c:
            raise ValueError(f"refinement curve {csv_path} has no {key!r} column")
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 5.2), dpi=120, sharex=True)
    top.plot(c["round"], c["mean_reward"], color="C3", lw=1.2, label="refined policy")
    top.plot(c["round"], c["base_reward"], color="0.4", lw=1.0, ls="--", label="base law")
    top.set_ylabel("mean episode reward")
    top.legend(loc="lower right")
    bottom.axhline(0.0, color="0.5", lw=0.8)
    bottom.bar(c["round"], c["difference"], color="C3", alpha=0.45, width=0.8,
               label="policy - base law, that round's cases")
    bottom.plot(c["round"], moving_average(c["difference"], 10), color="C3", lw=1.4,
                label="moving average (10 rounds)")
    bottom.set_xlabel("round (fresh training cases each)")
    bottom.set_ylabel("paired difference")
    bottom.legend(loc="upper left", fontsize=8)
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    top.set_title(title or "model-based refinement")
    fig.tight_layout()
    path = save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path
