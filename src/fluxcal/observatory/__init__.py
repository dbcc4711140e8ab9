"""Observatory fluxgates: absolute observations, baselines and adjusted data (contract section 9).

* :mod:`fluxcal.observatory.readings` — the DI-flux reading model (USGS geomag-algorithms' reading
  JSON, MagPy's DI text) and its parsers with the contract's one-line errors.
* :mod:`fluxcal.observatory.absolutes` — DI-flux reduction: absolute D, H, Z and baselines with
  sigmas from the redundancy of the four declination and four inclination positions.
* :mod:`fluxcal.observatory.baselines` — baseline series over time and INTERMAGNET's IBFV 2.00 file.

Frames: variometer ordinates H (magnetic north-ish), E (east), Z (down), nT; geographic X north,
Y east, Z down; declination D east of north and inclination I positive downward, degrees.
"""

from fluxcal.observatory.absolutes import ReducedReading, compare_with_stored, field_at, reduce_reading, reduce_readings
from fluxcal.observatory.baselines import (
    BaselineSeries,
    adopted_daily,
    baseline_series,
    format_ibfv,
    read_ibfv,
    write_ibfv,
)
from fluxcal.observatory.readings import (
    Absolute,
    Measurement,
    Reading,
    parse_readings,
    read_magpy_di,
    read_readings,
    reading_to_dict,
)

__all__ = [
    "Absolute",
    "BaselineSeries",
    "Measurement",
    "Reading",
    "ReducedReading",
    "adopted_daily",
    "baseline_series",
    "compare_with_stored",
    "field_at",
    "format_ibfv",
    "parse_readings",
    "read_ibfv",
    "read_magpy_di",
    "read_readings",
    "reading_to_dict",
    "reduce_reading",
    "reduce_readings",
    "write_ibfv",
]
