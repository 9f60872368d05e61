"""Alias of `gustctrl.aero.theodorsen` (its old home), kept for older imports."""

import sys

from gustctrl.aero import theodorsen as _module

# The very module object, not a copy: its globals (and monkeypatching them) are shared.
sys.modules[__name__] = _module
