"""Precision and placement of the flow fields: dtype and device names, the defaults a
`precision` block sets for solvers built inside it, and the flush of subnormal numbers
while the solver steps.

The fields are torch tensors in float64 (the reference) or float32, on the CPU or a CUDA
device; `Placement` is the pair a solver holds and makes its tensors with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["DTYPES", "IF_TOL", "Placement", "default_dtype", "flush_subnormals", "precision",
           "resolve_device", "resolve_dtype"]

#: Field precisions by name.
DTYPES = {"float64": torch.float64, "float32": torch.float32}
#: Cut-off of the integrating-factor kernel: below the round-off of each precision.
IF_TOL = {torch.float64: 1e-14, torch.float32: 1e-7}

_DEFAULTS: dict[str, str | torch.dtype | torch.device] = {"dtype": "float64", "device": "cpu"}


class precision:
    """Within the block, solvers built without ``dtype``/``device`` use these.

    For running code that builds its own solvers in another precision, e.g. the
    validation cases in float32 (``gustctrl validate --dtype float32``)::

        with precision("float32"):
            rows = run_cases(["plate"])
    """

    def __init__(self, dtype: str | torch.dtype = "float64",
                 device: str | torch.device = "cpu") -> None:
        resolve_dtype(dtype)
        resolve_device(device)
        self._new = {"dtype": dtype, "device": device}

    def __enter__(self) -> precision:
        self._old = dict(_DEFAULTS)
        _DEFAULTS.update(self._new)
        return self

    def __exit__(self, *exc) -> None:
        _DEFAULTS.update(self._old)


def default_dtype() -> torch.dtype:
    """The precision solvers built now get without a ``dtype`` (see `precision`)."""
    return resolve_dtype(_DEFAULTS["dtype"])


def resolve_dtype(dtype: str | torch.dtype) -> torch.dtype:
    """A field precision from its name ("float64", "float32") or a torch dtype."""
    if isinstance(dtype, torch.dtype) and dtype in DTYPES.values():
        return dtype
    if isinstance(dtype, str) and dtype in DTYPES:
        return DTYPES[dtype]
    raise ValueError(f"dtype must be one of {sorted(DTYPES)}, got {dtype!r}")


def resolve_device(device: str | torch.device) -> torch.device:
    """A torch device from "cpu", "cuda" or "cuda:N"; CUDA only where torch sees one."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {device!r}") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device {device!r} was asked for, but torch sees no CUDA device "
                             "(use device='cpu')")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise ValueError(f"device {device!r}: only {torch.cuda.device_count()} CUDA "
                             "device(s) present")
    elif dev.type != "cpu":
        raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {device!r}")
    return dev


@dataclass(frozen=True)
class Placement:
    """Precision and device of a solver's fields, and the tensors made in them.

    Attributes
    ----------
    dtype : torch.dtype
        Precision of the fields (float64 or float32).
    device : torch.device
        Where they live.
    """

    dtype: torch.dtype
    device: torch.device

    @classmethod
    def resolve(cls, dtype: str | torch.dtype | None = None,
                device: str | torch.device | None = None) -> Placement:
        """The placement asked for, with what an enclosing `precision` block (or the
        default, float64 on the CPU) sets for what is None."""
        return cls(resolve_dtype(_DEFAULTS["dtype"] if dtype is None else dtype),
                   resolve_device(_DEFAULTS["device"] if device is None else device))

    @property
    def reference(self) -> bool:
        """Whether these are the reference fields: float64 on the CPU."""
        return self.dtype == torch.float64 and self.device.type == "cpu"

    def tensor(self, x, dtype: torch.dtype | None = None) -> torch.Tensor:
        """``x`` as a tensor on the device, in the field precision or ``dtype``."""
        return torch.as_tensor(np.asarray(x), dtype=dtype or self.dtype, device=self.device)

    def column(self, values, dtype: torch.dtype | None = None) -> torch.Tensor:
        """Per-plate scalars as a (B, 1, 1) tensor that broadcasts over a field."""
        return self.tensor(values, dtype).reshape(-1, 1, 1)

    def zeros(self, shape: tuple[int, ...], dtype: torch.dtype | None = None) -> torch.Tensor:
        return torch.zeros(shape, dtype=dtype or self.dtype, device=self.device)


class flush_subnormals:
    """Flush subnormal numbers to zero while the solver steps.

    The integrating factor's tails and the far field of a gust leave values below the
    smallest normal number (1e-38 in float32), far below the round-off of the fields,
    and x86 arithmetic on them is tens of times slower: without this a float32 batch is
    no faster than float64. The previous setting cannot be read back, so it is left
    off afterwards (its default).
    """

    def __enter__(self) -> None:
        torch.set_flush_denormal(True)

    def __exit__(self, *exc) -> None:
        torch.set_flush_denormal(False)
