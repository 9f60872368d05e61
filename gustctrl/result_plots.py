"""Paper-style figures of closed-loop results: lift and action histories of several
controllers (`plot_histories`), and gain sweeps (`plot_sweep`). Pictures of the flow field
itself are drawn by `gustctrl.vorticity_plots`.

Colours follow the paper: no control red, P control green, RL control blue (PID purple,
linear designs brown, open loop grey); a second line of a type gets a colour of its own.
Figures are built on `matplotlib.figure.Figure` directly, never through pyplot, so nothing
here touches the global backend and PNGs are rendered by Agg on any machine.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from gustctrl.controllers.spec import describe_spec as describe
from gustctrl.evaluation import SweepResult
from gustctrl.sim import Trajectory, saturated_steps

__all__ = ["COLORS", "describe", "plot_histories", "plot_sweep", "save_figure"]

#: Line colour per controller type (the paper's convention for none, P and RL).
COLORS = {
    "none": "#d62728",
    "p": "#1f9a1f",
    "policy": "#1f4fd6",
    "onnx": "#1f4fd6",
    "rl": "#1f4fd6",
    "pid": "#8e44ad",
    "linear": "#8c564b",
    "openloop": "#7f7f7f",
}
_FALLBACK = ("#00a0c8", "#ff7f0e", "#003f7f", "#e377c2", "#bcbd22", "#17becf",
             "#9467bd", "#7f3f00")
_DASHES = ("-", "--", "-.", ":")


def _styles(kinds: Sequence[str], colors: Sequence[str] | None) -> list[tuple[str, str]]:
    """(colour, line style) per line: every line its own colour.

    The first line of a type takes the paper's colour of that type; a second line that
    would share it (two RL policies: a checkpoint and an ONNX model are both blue) takes
    the next unused colour of a fallback palette, so no two lines are told apart by their
    dash pattern alone. Colours given explicitly are used as they are.
    """
    if colors:
        return [(c, "-") for c in colors[: len(kinds)]]
    uses: dict[str, int] = {}  # colour -> lines drawn in it so far
    out = []
    for kind in kinds:
        colour = COLORS.get(kind)
        if colour is None or colour in uses:
            # more lines than colours: the palette comes round again, in another dash
            colour = next((c for c in _FALLBACK if c not in uses),
                          _FALLBACK[len(out) % len(_FALLBACK)])
        n = uses.get(colour, 0)
        uses[colour] = n + 1
        out.append((colour, _DASHES[n % len(_DASHES)]))
    return out


def plot_histories(trajectories: Mapping[str, Trajectory] | Sequence[Trajectory], *,
                   colors: Sequence[str] | None = None, title: str | None = None,
                   path: str | Path | None = None) -> Figure:
    """C_L(t) and alpha_ddot(t) of several runs on one case (paper Figs. lift_compare_*).

    Parameters
    ----------
    trajectories : mapping label -> Trajectory, or sequence of Trajectory
        Without labels, each run is labelled by `describe` of its controller spec.
    colors : sequence of str, optional
        Override the per-type colours.
    title : str, optional
    path : path, optional
        Also write the figure there (PNG by suffix).

    Returns
    -------
    matplotlib.figure.Figure
        Legends carry each run's episode reward and its norms ||C_L||_2, ||alpha_ddot||_2.
    """
    if isinstance(trajectories, Mapping):
        items = list(trajectories.items())
    else:
        items = [(describe(t.meta.get("controller", {})), t) for t in trajectories]
    if not items:
        raise ValueError("plot_histories needs at least one trajectory")
    kinds = [t.meta.get("controller", {}).get("type", "?") for _, t in items]
    # the legend sits below the axes (never over the curves), one row per run
    fig = Figure(figsize=(7.0, 5.0 + 0.22 * len(items)), layout="constrained")
    ax_cl, ax_a = fig.subplots(2, 1, sharex=True)
    lo, hi = items[0][1].action_limits
    for (label, traj), (colour, dash) in zip(items, _styles(kinds, colors), strict=True):
        m = traj.metrics()
        sat = m["saturated_fraction"]
        legend = (f"{label}: $\\sum r_t$={m['reward']:.2f}, $||C_L||_2$={m['cl_norm']:.3f}, "
                  f"$||\\ddot\\alpha||_2$={m['action_norm']:.2f}"
                  + (f", saturated {100 * sat:.0f}%" if sat > 0 else "")
                  + (" (cut)" if m["cut"] else ""))
        ax_cl.plot(traj.t, traj.cl, color=colour, ls=dash, lw=1.5, label=legend)
        # the action is held over each step: draw it as a staircase
        ax_a.step(np.r_[traj.t[:-1], traj.t[-1]], np.r_[traj.applied, traj.applied[-1:]],
                  where="post", color=colour, ls=dash, lw=1.5)
        # saturated steps: a tick on the limit they sit at, in the run's colour
        at_limit = saturated_steps(traj.applied, traj.action_limits)
        if np.any(at_limit):
            ax_a.plot(traj.t[:-1][at_limit], traj.applied[at_limit], ls="none", marker="|",
                      ms=7, color=colour)
    first = items[0][1]
    if np.any(first.cl_ref != 0):
        ax_cl.plot(first.t, first.cl_ref, color="k", lw=0.8, ls=":", label="$C_{L,ref}$")
    else:
        ax_cl.axhline(0.0, color="k", lw=0.6)
    for y in (lo, hi):
        ax_a.axhline(y, color="k", lw=0.6, ls="--")
    ax_cl.set_ylabel("$C_L$")
    ax_a.set_ylabel(r"$\ddot\alpha$ (ticks: saturated)")
    ax_a.set_xlabel("$t^*$")
    fig.legend(*ax_cl.get_legend_handles_labels(), loc="outside lower center", fontsize=7,
               ncols=1, frameon=False)
    if title:
        ax_cl.set_title(title, fontsize=9)
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_sweep(sweeps: Mapping[str, SweepResult] | SweepResult, *,
               reference: Mapping[str, tuple[Sequence[float], Sequence[float]]] | None = None,
               inset: tuple[float, float] | None = None, yscale: str = "auto",
               title: str | None = None, path: str | Path | None = None) -> Figure:
    """Mean episode reward against the swept gain, with a ±1 std band (Figs. eval_*_mid).

    Parameters
    ----------
    sweeps : SweepResult or mapping label -> SweepResult
    reference : mapping label -> (values, means), optional
        Points to overlay, e.g. the paper's numbers.
    inset : (low, high), optional
        Add a zoomed inset over this range of the gain (the paper zooms on Kp 55-75).
    yscale : {"auto", "linear", "symlog"}
        "auto" switches to symlog when the means span more than three decades, as in the
        quarter-chord sweep where rewards reach -10^4.
    title, path
        As for `plot_histories`.
    """
    if isinstance(sweeps, SweepResult):
        sweeps = {f"{sweeps.parameter} sweep": sweeps}
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.subplots()
    axes = [ax]
    if inset is not None:
        axes.append(ax.inset_axes([0.55, 0.12, 0.4, 0.4]))
    palette = ("#1f9a1f", "#ff7f0e", "#1f4fd6", "#8e44ad", "#d62728")
    lows, highs = [], []
    for i, (label, res) in enumerate(sweeps.items()):
        colour = palette[i % len(palette)]
        x, mean, std = res.values, res.mean, res.std
        lows.append(np.min(mean - std))
        highs.append(np.max(mean + std))
        for a in axes:
            sel = slice(None) if a is ax else (x >= inset[0]) & (x <= inset[1])
            a.plot(x[sel], mean[sel], "o-", color=colour, ms=3, lw=1.4,
                   label=label if a is ax else None)
            a.fill_between(x[sel], (mean - std)[sel], (mean + std)[sel], color=colour,
                           alpha=0.2, lw=0)
    for label, (xs, ys) in (reference or {}).items():
        ax.plot(xs, ys, "k^", ms=5, mfc="none", label=label)
    if yscale == "symlog" or (yscale == "auto" and min(lows) < -1e3):
        ax.set_yscale("symlog", linthresh=100.0)
    elif yscale not in ("auto", "linear"):
        raise ValueError(f"yscale must be 'auto', 'linear' or 'symlog', got {yscale!r}")
    if inset is not None:
        axes[1].set_xlim(*inset)
        axes[1].tick_params(labelsize=6)
        ax.indicate_inset_zoom(axes[1], edgecolor="0.4")
    first = next(iter(sweeps.values()))
    ax.set_xlabel("$K_p$" if first.parameter == "kp" else first.parameter)
    ax.set_ylabel(r"$\sum r_t$")
    ax.legend(fontsize=8, loc="best")
    if title:
        ax.set_title(title, fontsize=9)
    if path is not None:
        save_figure(fig, path)
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = 150) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix, PNG by default), creating folders."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
