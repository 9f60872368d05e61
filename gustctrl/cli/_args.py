"""Argument types and path checks shared by the sub-commands.

The ``type=`` functions make argparse refuse a bad value at parse time with its own
one-line ``argument --opt: ...`` message (exit status 2); the path checks run before any
expensive work, so a run never computes for minutes and then fails to write its result.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gustctrl.errors import UsageError, file_problem
from gustctrl.limits import exceeds

__all__ = [
    "existing_file",
    "finite_float",
    "limited",
    "non_negative_int",
    "output_dir",
    "output_file",
    "pivot",
    "positive_float",
    "positive_int",
    "range_pair",
    "ray_address",
    "torch_device",
]


def _number(text: str, kind: type) -> float | int:
    try:
        value = kind(text)
    except (TypeError, ValueError):
        what = "an integer" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = _number(text, int)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    value = _number(text, int)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value


def finite_float(text: str) -> float:
    """Any finite number."""
    return _number(text, float)


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _number(text, float)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def range_pair(text: str) -> tuple[float, float]:
    """``LO,HI``: two finite numbers with LO < HI (an axis range)."""
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected LO,HI, got {text!r}")
    lo, hi = (_number(v.strip(), float) for v in parts)
    if not lo < hi:
        raise argparse.ArgumentTypeError(f"expected LO < HI, got {text!r}")
    return lo, hi


def pivot(text: str) -> str | float:
    """``mid``, ``quarter`` or an offset d from mid-chord in [-0.5, 0.5]."""
    from gustctrl.plant.base import pivot_offset

    value: str | float = text if text in ("mid", "quarter") else _pivot_number(text)
    try:
        pivot_offset(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return value


def _pivot_number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected 'mid', 'quarter' or an offset d from mid-chord in [-0.5, 0.5], got "
            f"{text!r}") from None


def limited(kind: str, base: Callable[[str], Any] | None = None) -> Callable[[str], Any]:
    """``base`` (default `positive_int`) as an argparse type that also refuses a value above
    the limit ``kind`` of `gustctrl.limits.LIMITS` (argparse names the option)."""
    base = base or positive_int

    def convert(text: str) -> Any:
        value = base(text)
        problem = exceeds(kind, value)
        if problem:
            raise argparse.ArgumentTypeError(problem)
        return value

    convert.__name__ = getattr(base, "__name__", kind)
    return convert


def existing_file(text: str) -> Path:
    """A path that names a readable regular file (the error says why it is not one)."""
    problem = file_problem(text)
    if problem:
        raise argparse.ArgumentTypeError(f"{text!r} {problem}")
    return Path(text)


def output_dir(path: str | os.PathLike, option: str) -> Path:
    """Create the output folder ``path`` now; `UsageError` naming ``option`` if impossible."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path}: exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot create this folder "
                         f"({exc.strerror or exc})") from None
    if not os.access(path, os.W_OK):
        raise UsageError(f"{option} {path}: the folder is not writable")
    return path


def output_file(path: str | os.PathLike, option: str) -> Path:
    """Check that the file ``path`` can be written (its folder is created now)."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{option} {path}: is a folder, expected a file name")
    try:
        output_dir(path.parent, option)
    except UsageError as exc:
        raise UsageError(f"{option} {path}: cannot write this file ({exc})") from None
    return path


def torch_device(text: str) -> str:
    """A torch device the flow solver can use: cpu, cuda or cuda:N (CUDA only if present)."""
    from gustctrl.flow.solver import resolve_device

    try:
        resolve_device(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def ray_address(text: str) -> str:
    """``local``, ``auto``, ``HOST:PORT`` or ``ray://HOST:PORT`` (checked here by its form;
    whether a cluster answers there is `gustctrl.cluster.connect`'s to say)."""
    from gustctrl.cluster import valid_address

    if not valid_address(text):
        raise argparse.ArgumentTypeError(
            f"expected local, auto, HOST:PORT or ray://HOST:PORT, got {text!r}")
    return text
