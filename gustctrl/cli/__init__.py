"""The ``gustctrl`` command line: one module per sub-command, each with a ``register``."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys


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
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _command_modules():
        module = importlib.import_module(f"gustctrl.cli.{name}")
        if hasattr(module, "register"):
            module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
