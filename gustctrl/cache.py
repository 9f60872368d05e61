"""The one on-disk cache of gustctrl: where entries live, how they are keyed, written and checked.

Every disk cache of the package (lattice Green's function tables, developed flows,
recorded open-loop responses, evaluation metrics) goes through this module, so they share
one set of rules:

Location
    One root, ``$GUSTCTRL_CACHE`` when set, else ``$XDG_CACHE_HOME/gustctrl`` (by default
    ``~/.cache/gustctrl``), with a named subfolder per kind of entry (`SUBFOLDERS`). The
    layout is the same whether or not the variable is set.
Keys
    `cache_key` is a sha256 of the canonical JSON of what the entry depends on; for an
    entry the flow solver computed, the solver's revision is part of it, so a solver
    change never serves an entry computed by the old code.
Integrity
    An entry is one file: a header line ``gustctrl-cache-1 <sha256 of the payload>``
    followed by the payload bytes. It is written atomically (temporary file and
    ``os.replace``), so a reader never sees half an entry, and the checksum is verified
    on every read. A missing header, a wrong checksum or a payload its decoder refuses
    (truncation, flipped bits, an edited value, a foreign file) makes `read_entry` warn
    once, in one line naming the file, and report a miss; `cached` then recomputes the
    entry and overwrites it. A damaged entry is never used.
Concurrency
    `entry_lock` is a `filelock.FileLock` beside the entry: `cached` computes under it
    and reads again after taking it, so a second process asking for the same entry waits
    for the first one's result instead of computing it again.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from filelock import FileLock

__all__ = [
    "CACHE_ENV",
    "SUBFOLDERS",
    "CacheWarning",
    "cache_dir",
    "cache_key",
    "cache_root",
    "cached",
    "decode_arrays",
    "decode_json",
    "encode_arrays",
    "encode_json",
    "entry_lock",
    "read_entry",
    "write_entry",
]

T = TypeVar("T")

#: Environment variable naming the cache root.
CACHE_ENV = "GUSTCTRL_CACHE"

#: The subfolders of the cache root, by what they hold.
SUBFOLDERS = {
    "lgf": "lattice Green's function tables (gustctrl.flow.lgf)",
    "developed": "developed undisturbed flows of the IBPM plant (gustctrl.plant.ibpm)",
    "responses": "recorded open-loop responses (gustctrl.studies.responses)",
    "evaluation": "per-case evaluation metrics (gustctrl.evaluation)",
}

_MAGIC = b"gustctrl-cache-1"


class CacheWarning(UserWarning):
    """A cache entry failed its check and is being recomputed."""


def cache_root() -> Path:
    """The cache root: ``$GUSTCTRL_CACHE``, else ``$XDG_CACHE_HOME/gustctrl`` or
    ``~/.cache/gustctrl`` (not created)."""
    root = os.environ.get(CACHE_ENV)
    if root:
        return Path(root).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(xdg) / "gustctrl"


def cache_dir(name: str | None = None, create: bool = True) -> Path:
    """The cache root, or its subfolder ``name`` (one of `SUBFOLDERS`), created on demand.

    Raises
    ------
    ValueError
        ``name`` is not a known subfolder.
    OSError
        The folder cannot be created (the message names it).
    """
    if name is not None and name not in SUBFOLDERS:
        raise ValueError(f"unknown cache subfolder {name!r}; known: {sorted(SUBFOLDERS)}")
    path = cache_root() if name is None else cache_root() / name
    if create:
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OSError(f"cannot create the cache folder {path} ({exc.strerror or exc}); set "
                          f"{CACHE_ENV} to a writable folder") from None
    return path


def cache_key(obj: Any, *, solver_revision: int | str | None = None, length: int = 32) -> str:
    """Hex sha256 prefix of the canonical JSON of ``obj`` (sorted keys).

    Parameters
    ----------
    obj
        What the entry depends on (JSON-serialisable; other objects are ``str``-ed).
    solver_revision : int or str, optional
        `gustctrl.flow.solver.SOLVER_REVISION` for entries computed by the flow solver, so
        that a solver change never serves an entry of the old code; None for pure
        mathematics such as the LGF table. The caller passes it (this module sits below
        the solver and imports nothing of the package).
    length : int
        Number of hex digits kept (at most 64).
    """
    payload: Any = obj
    if solver_revision is not None:
        payload = {"key": obj, "solver_revision": solver_revision}
    text = json.dumps(payload, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:length]


# -- entries -------------------------------------------------------------------------------
def write_entry(path: str | os.PathLike, payload: bytes) -> Path:
    """Write ``payload`` with its checksum header to ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = _MAGIC + b" " + hashlib.sha256(payload).hexdigest().encode() + b"\n"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(header)
            fh.write(payload)
        os.replace(tmp, path)  # atomic: a concurrent reader sees the old entry or the new one
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_entry(path: str | os.PathLike, decode: Callable[[bytes], T] | None = None
               ) -> T | bytes | None:
    """The verified payload of the entry at ``path`` (decoded), or None.

    None means a miss: the file does not exist, or it failed its check (no header, a
    checksum that does not match, or ``decode`` raised), in which case a `CacheWarning`
    names the file and the reason. ``decode`` should raise (any exception) on a payload
    whose content is not what the caller expects (a schema check).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        _warn_damaged(path, f"unreadable ({exc.strerror or exc})")
        return None
    head, sep, payload = data.partition(b"\n")
    parts = head.split(b" ")
    if not sep or len(parts) != 2 or parts[0] != _MAGIC:
        _warn_damaged(path, "no gustctrl checksum header (foreign, old or truncated file)")
        return None
    if hashlib.sha256(payload).hexdigest().encode() != parts[1]:
        _warn_damaged(path, "checksum mismatch (truncated, corrupted or edited)")
        return None
    if decode is None:
        return payload
    try:
        return decode(payload)
    except Exception as exc:  # any decoder failure means the entry cannot be trusted
        _warn_damaged(path, f"content refused ({_one_line(exc)})")
        return None


def entry_lock(path: str | os.PathLike, timeout: float = -1) -> FileLock:
    """The inter-process lock of the entry at ``path`` (a ``.lock`` file beside it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return FileLock(str(path) + ".lock", timeout=timeout)


def cached(path: str | os.PathLike | None, compute: Callable[[], T], encode: Callable[[T], bytes],
           decode: Callable[[bytes], T], use_cache: bool = True) -> T:
    """The entry at ``path``, computed (under its lock) and stored when missing or damaged.

    With ``use_cache=False`` (or no ``path``) it only computes. The value returned after a
    computation is the one ``compute`` gave (not a decoded copy).
    """
    if not use_cache or path is None:
        return compute()
    hit = read_entry(path, decode)
    if hit is not None:
        return hit
    with entry_lock(path):
        # Another process may have written the entry while this one waited for the lock.
        # Its damage (if any) was already reported above, so this read stays quiet.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CacheWarning)
            hit = read_entry(path, decode)
        if hit is not None:
            return hit
        value = compute()
        write_entry(path, encode(value))
    return value


# -- payload formats -----------------------------------------------------------------------
def encode_arrays(arrays: Mapping[str, Any]) -> bytes:
    """An ``.npz`` archive of ``arrays`` as bytes."""
    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    return buf.getvalue()


def decode_arrays(payload: bytes, required: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """The arrays of an `encode_arrays` payload; KeyError if one of ``required`` is absent."""
    with np.load(io.BytesIO(payload), allow_pickle=False) as z:
        out = {k: z[k] for k in z.files}
    missing = [k for k in required if k not in out]
    if missing:
        raise KeyError(f"missing array(s) {missing}")
    return out


def encode_json(obj: Any) -> bytes:
    """Canonical JSON bytes of ``obj``."""
    return json.dumps(obj, sort_keys=True).encode()


def decode_json(payload: bytes) -> Any:
    """The object of an `encode_json` payload."""
    return json.loads(payload.decode())


# -- internals -----------------------------------------------------------------------------
def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def _warn_damaged(path: Path, reason: str) -> None:
    warnings.warn(f"cache entry {path} is damaged: {reason}; recomputing it", CacheWarning,
                  stacklevel=3)
