"""Deployable controllers: ONNX export, the onnxruntime controller and the shipped set.

Modules:

- `metadata`: the keys an exported model carries (window, features, pivot, control step,
  limits, training config and hash, version) and their parser.
- `export`: torch -> one self-contained, verified ``.onnx`` file (imports torch).
- `runtime`: `OnnxController`, onnxruntime only (no torch anywhere on this path); the
  controller spec type ``"onnx"`` builds one (registered by import path in
  `gustctrl.controllers.spec`).
- `registry`: the shipped controllers listed in ``controllers/registry.json``.

Importing this package is cheap and never imports torch or onnxruntime; the names below
load their module on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "OnnxController": "gustctrl.deploy.runtime",
    "OnnxModelError": "gustctrl.deploy.runtime",
    "MetadataError": "gustctrl.deploy.metadata",
    "ModelInfo": "gustctrl.deploy.metadata",
    "export_checkpoint": "gustctrl.deploy.export",
    "export_policy": "gustctrl.deploy.export",
    "ExportError": "gustctrl.deploy.export",
    "ShippedController": "gustctrl.deploy.registry",
    "load_registry": "gustctrl.deploy.registry",
    "shipped_controllers": "gustctrl.deploy.registry",
    "default_comparison": "gustctrl.deploy.registry",
    "default_comparison_specs": "gustctrl.deploy.registry",
    "comparison_lineup": "gustctrl.deploy.registry",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = sorted(_LAZY)
