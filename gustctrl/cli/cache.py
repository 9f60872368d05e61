"""``gustctrl cache info|clear``: what the on-disk caches hold, and emptying them.

    gustctrl cache info [--json]
    gustctrl cache clear [KIND ...] [--yes]

The caches (`gustctrl.cache`: lattice Green's function tables, developed flows, recorded
responses, evaluation metrics) live under one root, ``$GUSTCTRL_CACHE``, else
``$XDG_CACHE_HOME/gustctrl`` or ``~/.cache/gustctrl``. ``info`` counts the entries and
bytes of each kind; ``clear`` removes the named kinds (all without KIND), asking first
unless ``--yes``. Everything removed is recomputed when next needed.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys

from gustctrl.errors import UsageError

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("cache", help="show or clear the on-disk caches",
                              description="The caches of solver tables, developed flows, "
                              "recorded responses and evaluation results.")
    sub = p.add_subparsers(dest="action", metavar="ACTION")
    info = sub.add_parser("info", help="entries and size of each cache kind")
    info.add_argument("--json", action="store_true", help="print as JSON")
    info.set_defaults(func=run_info)
    clear = sub.add_parser("clear", help="remove cache entries (recomputed when needed)")
    clear.add_argument("kinds", nargs="*", metavar="KIND",
                       help="which kinds (lgf, developed, responses, evaluation; default all)")
    clear.add_argument("--yes", action="store_true", help="do not ask for confirmation")
    clear.set_defaults(func=run_clear)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def _usage() -> list[dict]:
    from gustctrl.cache import SUBFOLDERS, cache_root

    rows = []
    for kind, what in SUBFOLDERS.items():
        folder = cache_root() / kind
        files = [f for f in folder.rglob("*") if f.is_file()] if folder.is_dir() else []
        rows.append({"kind": kind, "what": what, "path": str(folder), "files": len(files),
                     "bytes": sum(f.stat().st_size for f in files)})
    return rows


def run_info(args: argparse.Namespace) -> int:
    from gustctrl.cache import cache_root

    rows = _usage()
    if args.json:
        print(json.dumps({"root": str(cache_root()), "kinds": rows}, indent=2))
        return 0
    print(f"cache root {cache_root()}")
    for r in rows:
        print(f"  {r['kind']:<11} {r['files']:>6} files {r['bytes'] / 1e6:>9.1f} MB  {r['what']}")
    return 0


def run_clear(args: argparse.Namespace) -> int:
    from gustctrl.cache import SUBFOLDERS, cache_root

    unknown = [k for k in args.kinds if k not in SUBFOLDERS]
    if unknown:
        raise UsageError(f"unknown cache kind(s) {unknown}; known: {list(SUBFOLDERS)}")
    kinds = args.kinds or list(SUBFOLDERS)
    if not args.yes:
        if not sys.stdin.isatty():
            raise UsageError("clear asks for confirmation on a terminal; pass --yes")
        answer = input(f"remove the {', '.join(kinds)} cache(s) under {cache_root()}? [y/N] ")
        if answer.strip().lower() not in ("y", "yes"):
            print("nothing removed")
            return 0
    for kind in kinds:
        folder = cache_root() / kind
        if folder.is_dir():
            shutil.rmtree(folder)
        print(f"cleared {folder}")
    return 0
