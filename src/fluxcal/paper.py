"""The seed paper's printed values, as shipped data (``fluxcal/data/paper_tables.toml``).

Used by the report (our values beside the paper's) and by the reference tests.  Values are
exactly as printed, misprints included; ``docs/paper-reproduction.md`` records where a
careful computation disagrees.
"""

from __future__ import annotations

import tomllib
from functools import lru_cache
from importlib import resources
from typing import Any

__all__ = ["CITATION", "paper_tables"]

#: The seed paper, cited in full.
CITATION = ("Shimizu, H., et al.: Ground calibration of the high-sensitivity SELENE lunar magnetometer LMAG, "
            "Earth Planets Space, 60, 353–363, 2008")


@lru_cache(maxsize=1)
def paper_tables() -> dict[str, Any]:
    """All transcribed tables, keyed as in the data file (e.g. ``table3_sensor_angles_deg``)."""
    text = resources.files("fluxcal.data").joinpath("paper_tables.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)
