"""Observatory fluxgates: absolute observations, baselines and adjusted data (contract section 9).

* :mod:`fluxcal.observatory.readings` — the DI-flux reading model (USGS geomag-algorithms' reading
  JSON, MagPy's DI text) and its parsers with the contract's one-line errors.
* :mod:`fluxcal.observatory.absolutes` — DI-flux reduction: absolute D, H, Z and baselines with
  sigmas from the redundancy of the four declination and four inclination positions.
* :mod:`fluxcal.observatory.baselines` — baseline series over time and INTERMAGNET's IBFV 2.00 file.
* :mod:`fluxcal.observatory.adjusted` — adjusted-data matrices HEZ -> XYZ with USGS's transforms and
  time weighting, their covariance, the combinations the readings do not determine, a block-spread check.

Frames: variometer ordinates H (magnetic north-ish), E (east), Z (down), nT; geographic X north,
Y east, Z down; declination D east of north and inclination I positive downward, degrees.
"""

import importlib
from typing import Any

#: Where each exported name lives: the submodules load when a name is first asked for, so the
#: observatory ``apply`` (``fluxcal.observatory.apply``) does not import the DI-flux and adjusted-fit
#: modules it never uses (issue 25: start-up per process).
_EXPORTS = {
    "Absolute": "readings",
    "AdjustedFit": "adjusted",
    "AdjustedInputs": "adjusted",
    "AdjustedMatrix": "adjusted",
    "BaselineSeries": "baselines",
    "BlockSpread": "adjusted",
    "DEFAULT_STAGES": "adjusted",
    "Measurement": "readings",
    "Reading": "readings",
    "ReducedReading": "absolutes",
    "Stage": "adjusted",
    "adopted_daily": "baselines",
    "baseline_series": "baselines",
    "block_spread": "adjusted",
    "compare_with_stored": "absolutes",
    "field_at": "absolutes",
    "fit_adjusted": "adjusted",
    "format_ibfv": "baselines",
    "inputs_from_readings": "adjusted",
    "parse_readings": "readings",
    "read_ibfv": "baselines",
    "read_magpy_di": "readings",
    "read_readings": "readings",
    "reading_to_dict": "readings",
    "reduce_reading": "absolutes",
    "reduce_readings": "absolutes",
    "write_ibfv": "baselines",
}


def __getattr__(name: str) -> Any:
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{mod}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__all__ = [
    "DEFAULT_STAGES",
    "Absolute",
    "AdjustedFit",
    "AdjustedInputs",
    "AdjustedMatrix",
    "BlockSpread",
    "BaselineSeries",
    "Measurement",
    "Reading",
    "ReducedReading",
    "Stage",
    "adopted_daily",
    "baseline_series",
    "block_spread",
    "compare_with_stored",
    "field_at",
    "fit_adjusted",
    "format_ibfv",
    "inputs_from_readings",
    "parse_readings",
    "read_ibfv",
    "read_magpy_di",
    "read_readings",
    "reading_to_dict",
    "reduce_reading",
    "reduce_readings",
    "write_ibfv",
]
