"""Progress bars that stay out of logs: on a terminal only, and never with --quiet.

Every long loop of the package (simulations, evaluations, training iterations, the
first development of the undisturbed flow) shows a tqdm bar through `progress_bar`. A bar
is drawn only when standard error is a terminal, so output redirected to a file or piped
into a log carries no carriage-return noise, and never when ``GUSTCTRL_QUIET`` is set
(``gustctrl --quiet``, inherited by worker processes). `notice` is the one-line
counterpart for slow set-up that must say what it is doing even without a bar.
"""

from __future__ import annotations

import os
import sys
from typing import Any

__all__ = ["QUIET_ENV", "bars_enabled", "notice", "progress_bar"]

#: Set (to anything but "" or "0") to switch every progress bar and notice off.
QUIET_ENV = "GUSTCTRL_QUIET"


def _quiet() -> bool:
    return os.environ.get(QUIET_ENV, "") not in ("", "0")


def bars_enabled() -> bool:
    """Whether a progress bar would be drawn now (stderr is a terminal and not quiet)."""
    try:
        tty = sys.stderr.isatty()
    except (AttributeError, ValueError):  # a closed or replaced stream
        tty = False
    return tty and not _quiet()


def progress_bar(*args: Any, disable: bool = False, **kwargs: Any) -> Any:
    """``tqdm(*args, **kwargs)``, disabled unless `bars_enabled` (and not ``disable``)."""
    from tqdm.auto import tqdm

    return tqdm(*args, disable=disable or not bars_enabled(), **kwargs)


def notice(message: str) -> None:
    """One line on stderr about slow work in progress (not shown when quiet)."""
    if not _quiet():
        print(f"gustctrl: {message}", file=sys.stderr, flush=True)
