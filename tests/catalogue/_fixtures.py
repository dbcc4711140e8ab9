"""Small, valid inputs of every command, simulated once per test process and copied into each case.

:func:`inputs` copies the cached tree into a case's folder and returns the paths by name; the
simulations are seeded, so every copy is the same. Building the cache takes about 3 s in-process.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from tests.catalogue.harness import run_cli

__all__ = ["FILES", "inputs"]

_CACHE: Path | None = None

#: name -> path relative to the fixture folder.
FILES = {
    "campaign": "g/CAMPAIGN.toml", "ground_csv": "g/alignment.csv",
    "shield": "sh/campaign.toml", "shield_csv": "sh/offset.csv",
    "sweep": "sw/sweep.toml", "sweep_csv": "sw/sweep.csv",
    "solarwind": "solarwind.csv", "scalar": "scalar.csv", "events": "events.csv",
    "map": "cm/map.toml", "map_csv": "cm/map.csv", "model": "cm/truth.toml",
    "l0": "l0.csv", "ground": "RESULT.json", "offsets": "OFFSETS.json", "alignment": "ALIGNMENT.json",
    "db": "cal.sqlite",
}

_BUILD = [
    ["simulate", "ground", "--out", "g", "--samples-per-level", "4", "--ranges", "0", "--seed", "1"],
    ["simulate", "shield", "--out", "sh", "--ranges", "0", "--samples", "2", "--temperatures", "10,20"],
    ["simulate", "sensitivity", "--out", "sw", "--samples", "4"],
    ["simulate", "solarwind", "--out", "solarwind.csv", "--duration-s", "3600"],
    ["simulate", "scalar", "--out", "scalar.csv", "--samples", "300"],
    ["simulate", "samc", "--out", "events.csv", "--events", "4", "--truth", "events-truth.json"],
    ["simulate", "coilmap", "--out", "cm", "--samples", "1"],
    ["simulate", "telemetry", "--out", "l0.csv", "--samples", "200", "--calibration-dir", "."],
    ["store", "import", "--db", "cal.sqlite", "--ground", "RESULT.json", "--offsets", "OFFSETS.json",
     "--alignment", "ALIGNMENT.json"],
]


def _build() -> Path:
    global _CACHE
    if _CACHE is None:
        import os

        d = Path(tempfile.mkdtemp(prefix="fluxcal-catalogue-"))
        cwd = os.getcwd()
        os.chdir(d)
        try:
            for argv in _BUILD:
                res = run_cli(argv)
                if res.code != 0:
                    raise RuntimeError(f"fixture {argv}: {res.stderr}")
        finally:
            os.chdir(cwd)
        _CACHE = d
    return _CACHE


def inputs(tmp: Path) -> dict[str, Path]:
    """Copy every fixture into ``tmp``; returns ``{name: path}`` (see :data:`FILES`) plus ``root``."""
    src = _build()
    for p in src.iterdir():
        if p.is_dir():
            shutil.copytree(p, tmp / p.name, dirs_exist_ok=True)
        else:
            shutil.copy2(p, tmp / p.name)
    out = {k: tmp / v for k, v in FILES.items()}
    out["root"] = tmp
    return out
