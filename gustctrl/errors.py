"""Exception types for expected failures: what the ``gustctrl`` command line reports in one line.

Code anywhere in the package raises `GustctrlError` (or a subclass) for a failure that is
the user's to fix, not a bug: a bad argument, a missing or damaged file, an impossible
request. ``gustctrl.cli.main`` prints such errors as one line and exits with status 2;
``--debug`` (or ``GUSTCTRL_DEBUG=1``) shows the traceback instead.

`DivergenceError` is what a run whose state, lift or reward became NaN or infinite
raises, on any plant (the flow solver's own `gustctrl.flow.errors.SolverDivergedError`
reports the same event on the IBPM plant, with the same step/time/reason message).
`one_line_warnings` is the command line's format for warnings, which the spawned worker
processes install as well, so a warning from a worker reads like one from the parent.
"""

from __future__ import annotations

import os
import stat
import sys
import warnings
from pathlib import Path
from typing import TextIO

__all__ = ["PROG_ENV", "TRUST_ENV", "DivergenceError", "GustctrlError", "UsageError",
           "file_problem", "one_line_warnings"]


class GustctrlError(Exception):
    """An expected failure whose message tells the user what to change."""


class UsageError(GustctrlError, ValueError):
    """A bad argument or option value (the message names the option)."""


class DivergenceError(GustctrlError, RuntimeError):
    """A run's state, lift or reward became non-finite (NaN or infinite), or a reward too
    large to add up: the run diverged. Nothing of it is cached or written as a number.

    Attributes
    ----------
    step : int
        The control step at whose end the value appeared (0: the reset).
    t : float
        Its time (convective units).
    reason : str
        Which value, e.g. ``"C_L = inf"``.
    """

    def __init__(self, what: str, step: int, t: float, reason: str) -> None:
        self.what, self.step, self.t, self.reason = what, int(step), float(t), reason
        super().__init__(f"{what} diverged at step {self.step} (t = {self.t:.6g}): {reason}")

    def __reduce__(self):  # so that it crosses process boundaries with its fields
        return (type(self), (self.what, self.step, self.t, self.reason))


#: Set to 1 by the command line's ``--trust-unsigned`` (so spawned workers inherit it); read
#: by `gustctrl.deploy.runtime.OnnxController` when no ``trust_unsigned`` is given.
TRUST_ENV = "GUSTCTRL_TRUST_UNSIGNED"

#: Environment variable through which the command line tells the worker processes it
#: spawns its name (``"gustctrl evaluate"``), so that their warnings are one line too.
PROG_ENV = "GUSTCTRL_PROG"


def one_line_warnings(prog: str | None = None) -> None:
    """Show warnings as one line ``<prog>: warning: <message>`` on stderr.

    ``prog`` defaults to ``$GUSTCTRL_PROG``; with neither, Python's own format stays (a
    library user's process is left alone).
    """
    prog = prog or os.environ.get(PROG_ENV)
    if not prog:
        return

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: TextIO | None = None, line: str | None = None) -> None:
        print(f"{prog}: warning: {' '.join(str(message).split())}",
              file=sys.stderr if file is None else file, flush=True)

    warnings.showwarning = show


def file_problem(path: str | os.PathLike) -> str | None:
    """Why ``path`` cannot be read as a regular file, in a few words; None if it can.

    The reasons are told apart, so that a message never says "does not exist" of a file
    that does (``/dev/null``, a folder, a file without read permission).
    """
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        return "does not exist"
    except NotADirectoryError:
        return "does not exist (a part of the path is a file)"
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    if stat.S_ISDIR(mode):
        return "is a folder, not a file"
    if not stat.S_ISREG(mode):
        return "is not a regular file (a device, pipe or socket)"
    if not os.access(p, os.R_OK):
        return "cannot be read (permission denied)"
    return None
