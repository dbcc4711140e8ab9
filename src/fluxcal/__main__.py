"""``python -m fluxcal``."""

import sys

from fluxcal.cli.main import main

sys.exit(main())
