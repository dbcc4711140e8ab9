"""The ``fluxcal`` command line: a thin layer over the library."""

from fluxcal.cli.main import main

__all__ = ["main"]
