"""One process at a time per run directory: an OS lock that dies with its process.

`gustctrl.rl.training.train` and `pretrain` hold `own_run_dir` on their output directory
for the whole run. The lock is ``fcntl.flock`` on the file `LOCK_NAME` inside the
directory: the kernel drops it when the process ends, however it ends (``kill -9``
included), so a lock is never stale and there is nothing to clean up; the file itself
stays and only records the pid of the last owner, for the message. A second process
asking for the same directory gets `RunDirectoryBusy` at once, naming the directory and
the owner's pid, instead of silently overwriting the first run's checkpoints and
learning curve. Within one process the lock is re-entrant (``train`` holds it while its
pretraining takes it again).

Taking the directory also removes the temporary files (``.*.tmp``, in it and one folder
below) that an owner killed in the middle of an atomic write left behind: only the owner
writes there, and the previous one is dead.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from gustctrl.errors import GustctrlError

try:
    import fcntl
except ImportError:  # not POSIX: filelock's own OS lock (msvcrt), which also dies with us
    fcntl = None  # type: ignore[assignment]

__all__ = ["LOCK_NAME", "RunDirectoryBusy", "own_run_dir"]

#: The lock file inside a run directory.
LOCK_NAME = ".gustctrl-run.lock"

# Run directories this process owns: resolved path -> nesting depth.
_HELD: dict[str, int] = {}


class RunDirectoryBusy(GustctrlError, RuntimeError):
    """Another process is running in this run directory."""


@contextlib.contextmanager
def own_run_dir(out: str | os.PathLike) -> Iterator[Path]:
    """Hold the run directory ``out`` (created if needed) for the block.

    Raises
    ------
    RunDirectoryBusy
        Another live process holds it.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    key = str(out.resolve())
    if key in _HELD:
        _HELD[key] += 1
        try:
            yield out
        finally:
            _HELD[key] -= 1
        return
    release = _acquire(out)
    _HELD[key] = 1
    for stale in [*out.glob(".*.tmp"), *out.glob("*/.*.tmp")]:
        stale.unlink(missing_ok=True)
    try:
        yield out
    finally:
        del _HELD[key]
        release()


def _busy(out: Path, owner: str) -> RunDirectoryBusy:
    who = f" (pid {owner})" if owner else ""
    return RunDirectoryBusy(f"run directory {out} is in use by another process{who}; wait "
                            "for it to finish, or choose another output directory (--out)")


def _acquire(out: Path):
    path = out / LOCK_NAME
    if fcntl is None:
        from filelock import FileLock, Timeout

        lock = FileLock(str(path), timeout=0)
        try:
            lock.acquire()
        except Timeout:
            raise _busy(out, "") from None
        return lock.release
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        owner = os.pread(fd, 32, 0).decode(errors="replace").strip()
        os.close(fd)
        raise _busy(out, owner) from None
    except BaseException:
        os.close(fd)
        raise
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)

    def release() -> None:
        # closing the descriptor drops the lock; the file stays (unlinking it would let a
        # third process lock a new file while a second still waits on the old one)
        os.close(fd)

    return release
