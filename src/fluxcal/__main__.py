"""``python -m fluxcal``."""

import sys

from fluxcal.cli.main import entry

sys.exit(entry())
