"""The shipped controllers: ``controllers/registry.json`` and what it names.

Each entry is a trained policy shipped with gustctrl: its exported ONNX file (in
``exported/``), the checkpoint, configuration, learning curve and evaluation results it
came from (in ``controllers/<name>/``), and exactly what it was trained on (plant kind,
pivot, gust count, window). Paths in the file are relative to the directory above
``controllers/`` (the repository root), and every file is recorded with its sha256, so a
stale or edited artifact is detected rather than silently compared.

`default_comparison_specs` gives the controller specs of the shipped ONNX controllers for
a pivot, which is what ``gustctrl compare`` runs next to the classical baselines.
Reading the registry needs neither torch nor onnxruntime; `ship` (which exports) needs
torch.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gustctrl.plant.base import pivot_offset

if TYPE_CHECKING:
    from gustctrl.deploy.runtime import OnnxController

__all__ = [
    "CARD_KEYS",
    "FORMAT",
    "LINEUP_LIMIT",
    "LineupEntry",
    "RegistryError",
    "ShippedController",
    "baseline_specs",
    "best_classical",
    "comparison_lineup",
    "default_comparison",
    "default_comparison_specs",
    "default_registry_path",
    "get_shipped",
    "load_registry",
    "reexport",
    "render_card",
    "ship",
    "shipped_controllers",
]

FORMAT = "gustctrl-controllers-1"
#: Environment variable that points at another registry file.
ENV_VAR = "GUSTCTRL_REGISTRY"
_TRAINED_ON_KEYS = ("plant", "pivot", "n_gusts")


class RegistryError(ValueError):
    """The registry file is unreadable, or an entry is incomplete or inconsistent."""


def default_registry_path() -> Path:
    """``$GUSTCTRL_REGISTRY`` if set, else the installed copy, else the repository's.

    A wheel carries ``controllers/`` and ``exported/`` as ``gustctrl/_shipped/`` (see
    setup.py); an editable install or a source checkout reads them where they are, in the
    directory above the package.
    """
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env)
    package = Path(__file__).resolve().parents[1]
    installed = package / "_shipped" / "controllers" / "registry.json"
    if installed.is_file():
        return installed
    return package.parent / "controllers" / "registry.json"


@dataclass(frozen=True)
class ShippedController:
    """One registry entry, with its paths resolved.

    Attributes
    ----------
    name : str
        Registry name (``gustctrl controllers list``).
    onnx : Path
        The exported controller.
    trained_on : dict
        ``plant`` ("linear" or "ibpm"), ``plant_kwargs``, ``pivot`` (as configured),
        ``pivot_offset`` (d from mid-chord), ``n_gusts``, ``window``, ``episode_steps``,
        ``seed``, ``iterations``, ``pretrain_expert``.
    files : dict
        Other artifacts (checkpoint, config, learning curve, evaluation) by role.
    sha256 : dict
        Recorded hashes by role (``"onnx"`` and the keys of ``files``).
    summary : dict
        Headline results as recorded when it was shipped.
    card : dict
        The model card (`CARD_KEYS`): a one-line ``summary``, the ``task``, the
        ``observation``, the ``recipe`` (a config under ``configs/`` and the commands),
        the ``compute`` spent, the case set it was ``chosen_on`` and an ``evaluation``
        table (rows of case set, this controller, best P, best classical controller).
        `render_card` prints it.
    """

    name: str
    onnx: Path
    trained_on: dict[str, Any]
    description: str = ""
    encoder: str = ""
    files: dict[str, Path] = field(default_factory=dict)
    sha256: dict[str, str] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    card: dict[str, Any] = field(default_factory=dict)

    @property
    def pivot_offset(self) -> float:
        return float(self.trained_on.get("pivot_offset", pivot_offset(self.trained_on["pivot"])))

    @property
    def label(self) -> str:
        """A legend label saying how and on what it was trained: ``"RL linear_mid_single
        (trained on linear, mid, 1 gust)"``, or ``"imitation ibpm_mid_three_pid (trained on
        ibpm, mid, 3 gusts)"`` for a policy that was only pretrained on an expert (no PPO
        iteration), so a supervised copy of P or PID is not passed off as reinforcement
        learning in a legend."""
        t = self.trained_on
        gusts = f"{t['n_gusts']} gust{'' if t['n_gusts'] == 1 else 's'}"
        how = "imitation" if t.get("pretrain_expert") and not t.get("iterations") else "RL"
        return f"{how} {self.name} (trained on {t['plant']}, {t['pivot']}, {gusts})"

    def spec(self) -> dict[str, Any]:
        """The controller spec ``{"type": "onnx", "path": ...}`` (absolute path)."""
        return {"type": "onnx", "path": str(self.onnx)}

    def load(self, threads: int = 1) -> OnnxController:
        """The `OnnxController` of this entry (after `verify`)."""
        problems = self.verify(deep=False)
        if problems:
            raise RegistryError(f"shipped controller {self.name!r}: " + "; ".join(problems))
        from gustctrl.deploy.runtime import OnnxController

        return OnnxController(self.onnx, threads=threads, trust_unsigned=False)

    def verify(self, deep: bool = True) -> list[str]:
        """Problems with the entry's files (empty when all is well).

        Checks that each file exists and matches its recorded sha256; with ``deep`` also
        opens the ONNX model and compares its metadata with ``trained_on``.
        """
        problems = []
        for role, path in {"onnx": self.onnx, **self.files}.items():
            if not path.is_file():
                problems.append(f"{role} file {path} is missing")
            elif role in self.sha256 and _sha256(path) != self.sha256[role]:
                problems.append(f"{role} file {path} does not match its recorded sha256 "
                                "(re-ship it with `ship` after changing it)")
        if deep and not problems:
            from gustctrl.deploy.runtime import OnnxController

            try:  # a shipped file must carry its digest, whatever --trust-unsigned says
                info = OnnxController(self.onnx, trust_unsigned=False).info
            except ValueError as exc:
                return [str(exc)]
            if not math.isclose(info.pivot, self.pivot_offset, abs_tol=1e-12):
                problems.append(f"the model's pivot {info.pivot} differs from trained_on "
                                f"pivot_offset {self.pivot_offset}")
            t = self.trained_on
            if "window" in t and int(t["window"]) != info.window:
                problems.append(f"the model's window {info.window} differs from trained_on "
                                f"window {t['window']}")
        return problems

    def to_entry(self, root: Path) -> dict[str, Any]:
        """The JSON entry, with paths relative to ``root``."""
        return {
            "name": self.name, "description": self.description, "encoder": self.encoder,
            "onnx": _relative(self.onnx, root),
            "files": {k: _relative(v, root) for k, v in self.files.items()},
            "sha256": dict(self.sha256), "trained_on": dict(self.trained_on),
            "summary": dict(self.summary), **({"card": dict(self.card)} if self.card else {}),
        }


def load_registry(path: str | Path | None = None) -> list[ShippedController]:
    """All entries of a registry file (default `default_registry_path`).

    A missing default registry (gustctrl installed without its ``controllers/`` folder)
    gives an empty list; a missing explicit path, bad JSON or an incomplete entry raise
    `RegistryError`.
    """
    explicit = path is not None
    path = Path(path) if explicit else default_registry_path()
    if not path.is_file():
        if explicit or os.environ.get(ENV_VAR):
            raise RegistryError(f"controller registry {path} does not exist")
        return []
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise RegistryError(f"controller registry {path} cannot be read: {exc}") from None
    if not isinstance(data, Mapping) or data.get("format") != FORMAT:
        raise RegistryError(f"controller registry {path}: expected an object with format "
                            f"{FORMAT!r}, got {str(data)[:80]!r}")
    root = path.resolve().parent.parent
    entries, seen = [], set()
    for i, item in enumerate(data.get("controllers", [])):
        entry = _parse_entry(item, root, f"{path} entry {i}")
        if entry.name in seen:
            raise RegistryError(f"controller registry {path}: name {entry.name!r} appears twice")
        seen.add(entry.name)
        entries.append(entry)
    return entries


def shipped_controllers(pivot: str | float | None = None, plant: str | None = None,
                        n_gusts: int | None = None,
                        registry: str | Path | None = None) -> list[ShippedController]:
    """The registry entries trained for ``pivot`` / on ``plant`` / with ``n_gusts``
    (None: any)."""
    d = None if pivot is None else pivot_offset(pivot)
    return [e for e in load_registry(registry)
            if (d is None or math.isclose(e.pivot_offset, d, abs_tol=1e-12))
            and (plant is None or e.trained_on["plant"] == plant)
            and (n_gusts is None or int(e.trained_on["n_gusts"]) == int(n_gusts))]


def get_shipped(name: str, registry: str | Path | None = None) -> ShippedController:
    """The entry called ``name``; `RegistryError` lists the known names otherwise."""
    entries = load_registry(registry)
    for e in entries:
        if e.name == name:
            return e
    raise RegistryError(f"no shipped controller {name!r}; known: {[e.name for e in entries]}")


def default_comparison(pivot: str | float, plant: str | None = None,
                       registry: str | Path | None = None) -> list[tuple[str, dict[str, Any]]]:
    """``(label, spec)`` of the shipped ONNX controllers trained for ``pivot``.

    The label says what each was trained on (`ShippedController.label`), so a policy
    trained on the linear plant is recognisable as such in a figure of the IBPM plant.
    See `default_comparison_specs` for the parameters.
    """
    out = []
    for entry in shipped_controllers(pivot, plant, registry=registry):
        problems = entry.verify(deep=False)
        if problems:
            # refused, not skipped: a comparison that silently lacks a shipped controller
            # looks complete and is not
            raise RegistryError(f"shipped controller {entry.name!r}: {'; '.join(problems)}; "
                                "`gustctrl controllers verify` lists every problem")
        out.append((entry.label, entry.spec()))
    return out


def _baseline_items(pivot: str | float, path: str | Path | None) -> list[Mapping[str, Any]]:
    """The entries of ``baselines.json`` for ``pivot``, each checked for 'label' and
    'spec' (and a list of case-set names under 'best_for', where given)."""
    file = Path(path) if path else default_registry_path().with_name("baselines.json")
    key = pivot if isinstance(pivot, str) else f"{float(pivot):g}"
    if not file.exists():
        return []
    try:
        data = json.loads(file.read_text())
    except (OSError, ValueError) as exc:
        raise RegistryError(f"{file}: unreadable baselines file ({exc})") from None
    items = data.get(key, [])
    for item in items:
        if not isinstance(item, Mapping) or "spec" not in item or "label" not in item:
            raise RegistryError(f"{file}: each baseline needs 'label' and 'spec', got {item!r}")
        best = item.get("best_for", [])
        if not isinstance(best, list) or not all(isinstance(c, str) for c in best):
            raise RegistryError(f"{file}: 'best_for' of {item['label']!r} must be a list of "
                                f"case-set names, got {best!r}")
    return items


def baseline_specs(pivot: str | float, path: str | Path | None = None,
                   everything: bool = False) -> list[tuple[str, dict[str, Any]]]:
    """``(label, spec)`` of the classical baselines recorded for ``pivot``.

    ``controllers/baselines.json`` names, per pivot, the best P gain of the IBPM sweep,
    the tuned PIDs and the linear designs (LQG, H-infinity), each with the command and
    result it came from; no control is always first. An entry with ``"in_comparison":
    false`` (a weak design kept for the record) is left out unless ``everything``.
    """
    out: list[tuple[str, dict[str, Any]]] = [("no control", {"type": "none"})]
    for item in _baseline_items(pivot, path):
        if everything or item.get("in_comparison", True):
            out.append((str(item["label"]), dict(item["spec"])))
    return out


@dataclass(frozen=True)
class LineupEntry:
    """One controller of the built-in comparison: its legend label, spec and role.

    ``role`` is ``"none"``, ``"best P"``, ``"best classical"``, ``"classical"`` (another
    recorded baseline, shown with ``everything``) or ``"transformer"`` (a shipped policy).
    """

    label: str
    spec: dict[str, Any]
    role: str


#: At most this many controllers per case in the default comparison (a figure with more
#: lines cannot be read).
LINEUP_LIMIT = 5


def comparison_lineup(pivot: str | float, plant: str = "ibpm", *, everything: bool = False,
                      baselines: str | Path | None = None,
                      registry: str | Path | None = None) -> list[LineupEntry]:
    """The controllers of ``gustctrl compare`` without SPEC, for ``pivot`` on ``plant``.

    By default: no control, the best P (the pivot's first entry in
    ``controllers/baselines.json``), the best classical controller (the entry ``best_for``
    the three-gust set three-45, else for any set, else the last) and the shipped
    transformers trained for this pivot on this plant, at most `LINEUP_LIMIT` in all.
    ``everything`` adds every recorded baseline and every shipped controller of the pivot,
    whatever plant it was trained on. A baseline tuned on another plant than ``plant``
    keeps its gains but says so in its label ("tuned on IBPM"), so it is never shown
    under a label that claims it was tuned for this plant.
    """
    items = _baseline_items(pivot, baselines)
    out = [LineupEntry("no control", {"type": "none"}, "none")]
    best = _lineup_best(items)
    for i, item in enumerate(items):
        role = ("best P" if i == 0 else "best classical" if i == best else "classical")
        if role == "classical" and not everything:
            continue
        label = str(item["label"])
        tuned = str(item.get("plant", "ibpm"))
        if tuned != plant and tuned.lower() not in label.lower():
            label = f"{label}, tuned on {tuned.upper() if tuned == 'ibpm' else tuned}"
        elif tuned != plant:
            label = f"{label}, not tuned for {plant}"
        out.append(LineupEntry(label, dict(item["spec"]), role))
    for label, spec in default_comparison(pivot, None if everything else plant, registry):
        if len(out) >= LINEUP_LIMIT and not everything:
            break
        out.append(LineupEntry(label, spec, "transformer"))
    return out


def _lineup_best(items: list[Mapping[str, Any]]) -> int:
    """Index of the comparison's best classical controller among a pivot's baselines."""
    for wanted in ("three-45", None):
        for i, item in enumerate(items):
            best_for = item.get("best_for", [])
            if (wanted in best_for) if wanted else best_for:
                return i
    return len(items) - 1


def best_classical(pivot: str | float, cases: str, path: str | Path | None = None
                   ) -> tuple[str, dict[str, Any]] | None:
    """``(label, spec)`` of the best classical controller recorded for ``pivot`` on the
    case set ``cases`` (e.g. ``"three-45"``: the entry whose ``best_for`` names it), or
    None where no entry does. The bar a learned controller is measured against.
    """
    found = [item for item in _baseline_items(pivot, path) if cases in item.get("best_for", [])]
    if len(found) > 1:
        raise RegistryError(f"baselines for {pivot!r}: {len(found)} entries are 'best_for' "
                            f"{cases!r} ({', '.join(str(i['label']) for i in found)})")
    return (str(found[0]["label"]), dict(found[0]["spec"])) if found else None


def default_comparison_specs(pivot: str | float, plant: str | None = None,
                             registry: str | Path | None = None) -> list[dict[str, Any]]:
    """Controller specs of the shipped ONNX controllers trained for ``pivot``.

    Parameters
    ----------
    pivot : {"mid", "quarter"} or float
        The comparison's pivot; entries for other pivots are left out (they would be
        refused by `OnnxController.check_plant` anyway).
    plant : str, optional
        Keep only entries trained on this plant kind ("linear", "ibpm"); None keeps all,
        so a policy trained on the linear plant can be shown on the IBPM plant (label it
        with `default_comparison` or `ShippedController.label`).
    registry : path, optional
        Another registry file.

    Returns
    -------
    list of dict
        ``{"type": "onnx", "path": <absolute path>}`` in registry order.

    Raises
    ------
    RegistryError
        An entry's file is missing or does not match its recorded sha256.
    """
    return [spec for _, spec in default_comparison(pivot, plant, registry)]


def ship(name: str, checkpoint: str | Path, *, description: str = "",
         files: Mapping[str, str | Path] | None = None, summary: Mapping[str, Any] | None = None,
         registry: str | Path | None = None, exported_dir: str | Path | None = None,
         replace: bool = False) -> ShippedController:
    """Export a checkpoint to ``exported/<name>.onnx`` and record it in the registry.

    ``trained_on`` is taken from the checkpoint's own configuration and plant description,
    so it says exactly what the policy was trained on. ``files`` names more artifacts
    (``{"config": ..., "learning_curve": ..., "evaluation": ...}``); the checkpoint is
    added as ``"checkpoint"``. Every file must lie under the registry root.
    """
    from gustctrl.deploy.export import export_checkpoint
    from gustctrl.rl.checkpoint import load_checkpoint

    _check_name(name)
    path = Path(registry) if registry is not None else default_registry_path()
    root = path.resolve().parent.parent
    existing = load_registry(path) if path.is_file() else []
    if any(e.name == name for e in existing) and not replace:
        raise RegistryError(f"{path} already has a controller {name!r}; pass replace=True")
    checkpoint = Path(checkpoint)
    if checkpoint.is_dir():
        checkpoint = checkpoint / "checkpoint.pt"
    state = load_checkpoint(checkpoint)
    all_files = {"checkpoint": checkpoint, **{k: Path(v) for k, v in (files or {}).items()}}
    onnx_path = Path(exported_dir or root / "exported") / f"{name}.onnx"
    for role, f in {"onnx": onnx_path, **all_files}.items():
        _relative(f, root)  # refuse files outside the root before anything is written
        if role != "onnx" and not f.is_file():
            raise RegistryError(f"{role} file {f} does not exist")
    trained_on = _trained_on(state)
    export_checkpoint(checkpoint, onnx_path)
    entry = ShippedController(
        name=name, onnx=onnx_path.resolve(), trained_on=trained_on,
        description=description, encoder=state["policy_spec"]["config"]["encoder"],
        files={k: v.resolve() for k, v in all_files.items()},
        sha256={"onnx": _sha256(onnx_path), **{k: _sha256(v) for k, v in all_files.items()}},
        summary=dict(summary or {}),
    )
    entries = [e for e in existing if e.name != name] + [entry]
    _write_registry(path, entries, root)
    return entry


def reexport(names: list[str] | None = None, registry: str | Path | None = None
             ) -> list[ShippedController]:
    """Export the ONNX file of each entry (all, or those in ``names``) again from its
    recorded checkpoint and record the new file's sha256; returns the entries re-exported.

    The checkpoint must match its recorded sha256, so the new file comes from exactly the
    policy that was shipped; the export is deterministic, so only what the exporter now
    writes differently changes (e.g. a new digest format). ``gustctrl controllers
    reexport`` runs this.
    """
    from gustctrl.deploy.export import export_checkpoint

    path = Path(registry) if registry is not None else default_registry_path()
    root = path.resolve().parent.parent
    entries = load_registry(path)
    known = {e.name for e in entries}
    unknown = sorted(set(names or ()) - known)
    if unknown:
        raise RegistryError(f"no shipped controller(s) {unknown}; known: {sorted(known)}")
    done, out = [], []
    for e in entries:
        if names and e.name not in names:
            out.append(e)
            continue
        checkpoint = e.files.get("checkpoint")
        if checkpoint is None:
            raise RegistryError(f"shipped controller {e.name!r} records no checkpoint to "
                                "export it from")
        if not checkpoint.is_file() or _sha256(checkpoint) != e.sha256.get("checkpoint"):
            raise RegistryError(f"shipped controller {e.name!r}: checkpoint {checkpoint} is "
                                "missing or does not match its recorded sha256")
        export_checkpoint(checkpoint, e.onnx)
        new = replace(e, sha256={**e.sha256, "onnx": _sha256(e.onnx)})
        out.append(new)
        done.append(new)
    _write_registry(path, out, root)
    return done


# -- internals -------------------------------------------------------------------------
def _trained_on(state: Mapping[str, Any]) -> dict[str, Any]:
    config = state.get("config") or {}
    env, meta = config.get("env") or {}, state.get("plant_meta") or {}
    if not env or not meta:
        raise RegistryError("the checkpoint has no training configuration or plant_meta, so "
                            "what it was trained on cannot be recorded")
    pretrain = config.get("pretrain") or {}
    return {
        "plant": env.get("plant"), "plant_kwargs": env.get("plant_kwargs") or {},
        "pivot": env.get("pivot"), "pivot_offset": float(meta["pivot"]),
        "n_gusts": int(env.get("n_gusts")), "gusts": "Table I samples (gustctrl.gusts)",
        "window": int(meta["window"]), "episode_steps": env.get("episode_steps"),
        "dt_control": float(meta["dt_control"]), "action_limits": list(meta["action_limits"]),
        "seed": config.get("seed"), "iterations": state.get("iteration"),
        "pretrain_expert": pretrain.get("expert"), "config_name": config.get("name"),
        # a policy refined after PPO (gustctrl.rl.refine) says after how many rounds
        **({"refine_rounds": int(state["refine_round"])} if "refine_round" in state else {}),
    }


def _parse_entry(item: Any, root: Path, where: str) -> ShippedController:
    if not isinstance(item, Mapping):
        raise RegistryError(f"{where}: expected an object, got {type(item).__name__}")
    missing = [k for k in ("name", "onnx", "trained_on") if k not in item]
    if missing:
        raise RegistryError(f"{where}: missing key(s) {missing}")
    trained_on = item["trained_on"]
    lacking = [k for k in _TRAINED_ON_KEYS if not isinstance(trained_on, Mapping)
               or trained_on.get(k) is None]
    if lacking:
        raise RegistryError(f"{where} ({item['name']!r}): trained_on must say {lacking} (which "
                            "plant, pivot and gust count the policy was trained on)")
    try:
        pivot_offset(trained_on["pivot"])
    except ValueError as exc:
        raise RegistryError(f"{where} ({item['name']!r}): trained_on.pivot: {exc}") from None
    return ShippedController(
        name=str(item["name"]), onnx=(root / item["onnx"]).resolve(),
        trained_on=dict(trained_on), description=str(item.get("description", "")),
        encoder=str(item.get("encoder", "")),
        files={k: (root / v).resolve() for k, v in (item.get("files") or {}).items()},
        sha256=dict(item.get("sha256") or {}), summary=dict(item.get("summary") or {}),
        card=_parse_card(item.get("card"), f"{where} ({item['name']!r})"),
    )


#: The fields of a model card, in the order `render_card` prints them.
CARD_KEYS = ("summary", "task", "observation", "recipe", "compute", "chosen_on", "evaluation")


def _parse_card(card: Any, where: str) -> dict[str, Any]:
    if card is None:
        return {}
    if not isinstance(card, Mapping):
        raise RegistryError(f"{where}: card must be an object, got {type(card).__name__}")
    unknown = sorted(set(card) - set(CARD_KEYS))
    if unknown:
        raise RegistryError(f"{where}: unknown card field(s) {unknown}; known: {list(CARD_KEYS)}")
    rows = card.get("evaluation", [])
    if not isinstance(rows, list) or not all(isinstance(r, list) and len(r) == 4 for r in rows):
        raise RegistryError(f"{where}: card.evaluation must be a list of [case set, this "
                            "controller, best P, best classical] rows")
    return dict(card)


def render_card(entry: ShippedController) -> str:
    """The model card of ``entry`` as Markdown (``gustctrl controllers show NAME``)."""
    c, t = entry.card, entry.trained_on
    lines = [f"# {entry.name}", "", c.get("summary") or entry.description, ""]
    facts = [("task", c.get("task", f"{t['pivot']} pivot, {t['n_gusts']} gust(s)")),
             ("plant trained on", f"{t['plant']} {t.get('plant_kwargs') or ''}".rstrip()),
             ("pivot", f"{t['pivot']} (d = {entry.pivot_offset:g} from mid-chord)"),
             ("observation", c.get("observation", f"window of {t.get('window', '?')}")),
             ("network", entry.encoder), ("recipe", c.get("recipe", "")),
             ("compute", c.get("compute", "")), ("chosen on", c.get("chosen_on", "")),
             ("ONNX", f"{entry.onnx.name}, sha256 {entry.sha256.get('onnx', '?')}")]
    lines += [f"- **{k}**: {v}" for k, v in facts if v]
    rows = c.get("evaluation", [])
    if rows:
        lines += ["", "| case set | this controller | best P | best classical |",
                  "|---|---|---|---|"] + [f"| {' | '.join(str(x) for x in r)} |" for r in rows]
    return "\n".join(lines) + "\n"


def _write_registry(path: Path, entries: list[ShippedController], root: Path) -> None:
    data = {"format": FORMAT,
            "note": "paths are relative to the directory above controllers/; see "
                    "controllers/README.md",
            "controllers": [e.to_entry(root) for e in entries]}
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps(data, indent=2) + "\n")
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _relative(path: Path, root: Path) -> str:
    try:
        return Path(path).resolve().relative_to(root).as_posix()
    except ValueError:
        raise RegistryError(f"{path} lies outside the registry root {root}; shipped files "
                            "must live in the repository (controllers/, exported/)") from None


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _check_name(name: str) -> None:
    if not isinstance(name, str) or not name or any(
            not (c.isalnum() or c in "-_") for c in name):
        raise RegistryError(f"a shipped controller's name must be letters, digits, '-' or '_', "
                            f"got {name!r}")
