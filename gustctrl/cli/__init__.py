"""The ``gustctrl`` command line: one module per sub-command, each with a ``register``.

Error policy (the same for every sub-command): an expected failure (a bad argument, a
missing or damaged file, a diverging flow, see `EXPECTED_ERRORS`) is printed as one line,
``gustctrl <command>: error: <what, naming the option or file>``, and the exit status is
2, as for argparse's own errors. ``--debug`` (anywhere on the command line) or the
environment variable ``GUSTCTRL_DEBUG=1`` shows the traceback instead. Warnings are
printed as one line ``gustctrl <command>: warning: <message>``, also those of the worker
processes a command spawns (they read the command's name from ``$GUSTCTRL_PROG``).

``--trust-unsigned`` (anywhere on the command line, like ``--debug``) lets the command
load exported ONNX controllers that carry no graph digest (`gustctrl.deploy.runtime`);
it sets ``GUSTCTRL_TRUST_UNSIGNED=1`` for this process and its workers.

Threads: the numerical libraries run on ``GUSTCTRL_THREADS`` threads (default 1) unless
``OMP_NUM_THREADS`` says otherwise; evaluations and async training parallelise over
processes, and `gustctrl train` takes its count from the configuration's
``torch_threads``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
import warnings

from gustctrl.errors import PROG_ENV, TRUST_ENV, GustctrlError, one_line_warnings
from gustctrl.progress import QUIET_ENV

#: Exceptions reported in one line; anything else is a bug and keeps its traceback.
EXPECTED_ERRORS: tuple[type[BaseException], ...] = (GustctrlError, ValueError, TypeError,
                                                    OSError, RuntimeError)
# RuntimeError covers the solver's divergence, checkpoint and export errors; these two
# subclasses are programming errors, not something the user can fix.
_BUGS: tuple[type[BaseException], ...] = (NotImplementedError, RecursionError)

DEBUG_ENV = "GUSTCTRL_DEBUG"


def _command_modules() -> list[str]:
    """Every module of this package that defines ``register(subparsers)``, by name."""
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gustctrl",
        description="Lift control of a pitching plate in vortex gusts: flow solver, plants, "
        "controllers, training and deployment.",
    )
    from gustctrl import __version__

    parser.add_argument("--version", action="version", version=f"gustctrl {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help=f"show tracebacks of errors (also: {DEBUG_ENV}=1); may be given "
                        "anywhere on the command line")
    parser.add_argument("--trust-unsigned", action="store_true",
                        help="load exported ONNX controllers that carry no graph digest "
                        f"(also: {TRUST_ENV}=1); may be given anywhere on the command line")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _command_modules():
        module = importlib.import_module(f"gustctrl.cli.{name}")
        if hasattr(module, "register"):
            module.register(sub)
    return parser


def _one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (an OSError keeps its file name)."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}"
    else:
        text = " ".join(str(exc).split()) or type(exc).__name__
    if isinstance(exc, KeyError):
        text = text.strip("'\"")  # str(KeyError('x')) is "'x'"
    return text


#: Threads of the numerical libraries for the command line (default 1): the flow solver's
#: torch operations would otherwise use every core, and on a machine whose other cores are
#: busy (a training run, the evaluation pool's own workers) an oversubscribed OpenMP pool
#: runs a solver step several times slower (benchmarks/threads_contention.py: 5x beside
#: one spinning process). Parallel work is done by processes.
THREADS_ENV = "GUSTCTRL_THREADS"


def _pin_threads() -> None:
    n = os.environ.get(THREADS_ENV, "1")
    # before torch is imported, so that it and every spawned worker start with n threads
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, n)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(int(os.environ["OMP_NUM_THREADS"]))


def main(argv: list[str] | None = None) -> int:
    _pin_threads()
    argv = list(sys.argv[1:] if argv is None else argv)
    # --debug is taken from anywhere, so it can follow the sub-command's own options.
    debug = "--debug" in argv or os.environ.get(DEBUG_ENV, "") not in ("", "0")
    # --quiet likewise: no progress bar or notice in any command (or its worker processes)
    quiet = "--quiet" in argv
    trust = "--trust-unsigned" in argv
    argv = [a for a in argv if a not in ("--debug", "--quiet", "--trust-unsigned")]
    parser = build_parser()
    args = parser.parse_args(argv)
    args.debug = debug  # for commands that add advice to an error they catch themselves
    for name in ("quiet", "no_progress"):  # the commands' own switches follow it
        if quiet and hasattr(args, name):
            setattr(args, name, True)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    prog = f"gustctrl {args.command}"
    shown = warnings.showwarning
    saved = {var: os.environ.get(var) for var in (PROG_ENV, TRUST_ENV, QUIET_ENV)}
    if quiet:
        os.environ[QUIET_ENV] = "1"  # progress bars off here and in spawned workers
    if trust:
        os.environ[TRUST_ENV] = "1"  # before any worker is spawned, so that they inherit it
    if not debug:
        os.environ[PROG_ENV] = prog  # spawned workers format their warnings alike
        one_line_warnings(prog)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except EXPECTED_ERRORS as exc:
        if debug or isinstance(exc, _BUGS):
            raise
        print(f"{prog}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    finally:
        warnings.showwarning = shown  # main() may be called in-process (tests, notebooks)
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


if __name__ == "__main__":
    sys.exit(main())
