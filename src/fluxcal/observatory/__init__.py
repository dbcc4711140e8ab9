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

from fluxcal.observatory.absolutes import ReducedReading, compare_with_stored, field_at, reduce_reading, reduce_readings
from fluxcal.observatory.adjusted import (
    DEFAULT_STAGES,
    AdjustedFit,
    AdjustedInputs,
    AdjustedMatrix,
    BlockSpread,
    Stage,
    block_spread,
    fit_adjusted,
    inputs_from_readings,
)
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
