"""``python -m gustctrl.cli``: the ``gustctrl`` command without the installed script."""

import sys

from gustctrl.cli import main

sys.exit(main())
