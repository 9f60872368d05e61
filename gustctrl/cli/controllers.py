"""``gustctrl controllers``: the shipped controllers (``controllers/registry.json``).

    gustctrl controllers list [--pivot P] [--plant K] [--json]
    gustctrl controllers show NAME
    gustctrl controllers verify
    gustctrl controllers ship NAME CHECKPOINT [--description TEXT] [--file ROLE=PATH ...]
    gustctrl controllers reexport [NAME ...]

``list`` names each shipped controller with what it was trained on and its model card's
one-line summary; ``show`` prints a controller's model card (task, plant, observation,
recipe, compute, the set it was chosen on, its results against the best P and the best
classical controller, the ONNX digest); ``verify`` checks
every file against its recorded sha256 and the ONNX model against its graph digest and
the entry (an entry that passes is reported on stdout, one that fails on stderr, and
any failure makes the exit status 2, as for every failure of the command line); ``ship``
exports a checkpoint to ``exported/NAME.onnx`` and records it; ``reexport`` exports the
shipped ONNX files again from their recorded checkpoints (after a change of the export
format).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gustctrl.errors import GustctrlError

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("controllers", help="list, verify or ship the shipped controllers",
                              description="The trained controllers shipped with gustctrl.")
    sub = p.add_subparsers(dest="action", metavar="ACTION")
    ls = sub.add_parser("list", help="name the shipped controllers and their training task")
    ls.add_argument("--pivot", default=None, help="only those trained for this pivot")
    ls.add_argument("--plant", default=None, help="only those trained on this plant kind")
    ls.add_argument("--json", action="store_true", help="print the entries as JSON")
    ls.set_defaults(func=run_list)
    sw = sub.add_parser("show", help="print a shipped controller's model card")
    sw.add_argument("name", help="registry name (see `gustctrl controllers list`)")
    sw.set_defaults(func=run_show)
    ve = sub.add_parser("verify", help="check the shipped files against their hashes")
    ve.set_defaults(func=run_verify)
    sh = sub.add_parser("ship", help="export a checkpoint and add it to the registry")
    sh.add_argument("name", help="registry name (letters, digits, - and _)")
    sh.add_argument("checkpoint", type=Path, help="checkpoint file or run directory")
    sh.add_argument("--description", default="", help="one line on what it is")
    sh.add_argument("--file", action="append", default=[], metavar="ROLE=PATH",
                    help="another artifact: config=..., learning_curve=..., evaluation=...")
    sh.add_argument("--summary", default=None, metavar="JSON",
                    help="headline results as a JSON object")
    sh.add_argument("--replace", action="store_true", help="replace an entry of that name")
    sh.set_defaults(func=run_ship)
    sm = sub.add_parser("smooth", help="a residual policy with its correction averaged over "
                        "two control steps (no gain at period two), as a new checkpoint")
    sm.add_argument("checkpoint", type=Path, help="a residual policy's checkpoint")
    sm.add_argument("out", type=Path, help="the policy file to write")
    sm.set_defaults(func=run_smooth)
    rx = sub.add_parser("reexport", help="export the shipped ONNX files again from their "
                        "checkpoints and record their new sha256")
    rx.add_argument("names", nargs="*", metavar="NAME", help="entries (default all)")
    rx.set_defaults(func=run_reexport)
    for q in (ls, sw, ve, sh, rx):
        q.add_argument("--registry", type=Path, default=None,
                       help="registry file (default controllers/registry.json)")
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def run_list(args: argparse.Namespace) -> int:
    from gustctrl.deploy.registry import default_registry_path, shipped_controllers

    entries = shipped_controllers(args.pivot, args.plant, registry=args.registry)
    if args.json:
        print(json.dumps([{"name": e.name, "label": e.label, "description": e.description,
                           "card": e.card, "encoder": e.encoder, "trained_on": e.trained_on,
                           "spec": e.spec(), "files": {k: str(v) for k, v in e.files.items()},
                           "summary": e.summary} for e in entries], indent=2))
        return 0
    if not entries:
        print(f"no shipped controllers match (registry {args.registry or default_registry_path()})")
        return 0
    rows = [("name", "plant", "pivot", "gusts", "summary")]
    for e in entries:
        t = e.trained_on
        s = e.summary
        headline = e.card.get("summary") or (
            f"{s['mean_reward']:.2f} on {s.get('plant', '?')} {s.get('cases', '')}"
            if "mean_reward" in s else e.description)
        rows.append((e.name, str(t["plant"]), str(t["pivot"]), str(t["n_gusts"]), headline))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)).rstrip())
    print("(`gustctrl controllers show NAME` prints a model card)")
    return 0


def run_show(args: argparse.Namespace) -> int:
    from gustctrl.deploy.registry import get_shipped, render_card

    print(render_card(get_shipped(args.name, registry=args.registry)), end="")
    return 0


def run_verify(args: argparse.Namespace) -> int:
    from gustctrl.deploy.registry import load_registry

    entries = load_registry(args.registry)
    bad = []
    for e in entries:
        problems = e.verify(deep=True)
        if problems:
            bad.append(e.name)
            print(f"gustctrl controllers: {e.name}: {' '.join('; '.join(problems).split())}",
                  file=sys.stderr, flush=True)
        else:
            print(f"{e.name}: ok", flush=True)
    if bad:
        raise GustctrlError(f"{len(bad)} of {len(entries)} shipped controllers fail "
                            f"verification: {', '.join(bad)}")
    return 0


def run_reexport(args: argparse.Namespace) -> int:
    from gustctrl.deploy.registry import reexport

    for e in reexport(args.names or None, registry=args.registry):
        print(f"re-exported {e.name}: {e.onnx} (sha256 {e.sha256['onnx'][:16]}...)")
    return 0


def run_ship(args: argparse.Namespace) -> int:
    from gustctrl.deploy.registry import ship

    files = dict(_role(item) for item in args.file)
    try:
        summary = json.loads(args.summary) if args.summary else None
    except json.JSONDecodeError as exc:
        raise ValueError(f"--summary is not a JSON object: {exc}") from None
    entry = ship(args.name, args.checkpoint, description=args.description, files=files,
                 summary=summary, registry=args.registry, replace=args.replace)
    print(f"shipped {entry.name}: {entry.onnx} ({entry.label})")
    return 0


def run_smooth(args: argparse.Namespace) -> int:
    from gustctrl.rl.checkpoint import smooth_correction

    print(f"wrote {smooth_correction(args.checkpoint, args.out)}")
    return 0


def _role(item: str) -> tuple[str, Path]:
    role, eq, path = item.partition("=")
    if not eq or not role or not path:
        raise ValueError(f"--file expects ROLE=PATH, got {item!r}")
    return role, Path(path)
