"""Exception types for expected failures: what the ``gustctrl`` command line reports in one line.

Code anywhere in the package raises `GustctrlError` (or a subclass) for a failure that is
the user's to fix, not a bug: a bad argument, a missing or damaged file, an impossible
request. ``gustctrl.cli.main`` prints such errors as one line and exits with status 2;
``--debug`` (or ``GUSTCTRL_DEBUG=1``) shows the traceback instead.
"""

from __future__ import annotations

__all__ = ["GustctrlError", "UsageError"]


class GustctrlError(Exception):
    """An expected failure whose message tells the user what to change."""


class UsageError(GustctrlError, ValueError):
    """A bad argument or option value (the message names the option)."""
