"""The telemetry pipeline: L0 digits to calibrated L1 field, with quality flags and per-vector uncertainty.

Public API
----------
load_calibration(ground, offsets, alignment=None, instrument=None) -> fluxcal.calibration.Calibration
  (sets: a list of Calibration, e.g. load_calibration(...) or Calibration.from_results(...) in memory)
apply_file(l0, out, sets, chunk_size=..., with_sigma=True) -> RunSummary   (streaming, atomic)
apply_directory(folder, out_dir, sets, out_format="cdf", scheduler=None, n_workers=None) -> list
calibrate(t_ns, range_index, digits, temp, quality, sets) -> xarray.Dataset        (one chunk, in memory, every flag)
calibrate_arrays(...) -> dict of arrays                                     (the same, numpy arrays)
calibrate_l0(l0, sets) -> dict of arrays                                     (a whole small file)
iter_l0(path, chunk_size) -> iterator of L0Chunk                             (CSV or CDF)
open_writer(path, meta) -> L1Writer                                          (.csv, .cdf, .nc)
quality: the bit mask (SATURATED, FILL, RANGE_SWITCH, ...)
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from fluxcal._lazy import lazy_exports

if TYPE_CHECKING:  # the names for type checkers; at run time each loads on first use (below)
    from fluxcal.calibration.selene import load_calibration
    from fluxcal.pipeline import quality
    from fluxcal.pipeline._memory import keep_freed_memory
    from fluxcal.pipeline.chain import calibrate, calibrate_arrays, correct_numpy, make_tables, to_dataset
    from fluxcal.pipeline.readers import L0Chunk, iter_l0
    from fluxcal.pipeline.run import RunSummary, apply_directory, apply_file, calibrate_l0, iter_calibrated
    from fluxcal.pipeline.writers import open_writer

#: Where each exported name lives.  The modules load when a name is first asked for, so a command that
#: needs one of them (``apply`` of an IMAP L1A needs neither the SELENE documents nor the CSV reader's
#: helpers) does not pay for the others' imports (issue 25: start-up per process).
_EXPORTS = {
    "load_calibration": "fluxcal.calibration.selene",
    "keep_freed_memory": "fluxcal.pipeline._memory",
    **dict.fromkeys(("calibrate", "calibrate_arrays", "correct_numpy", "make_tables", "to_dataset"),
                    "fluxcal.pipeline.chain"),
    **dict.fromkeys(("L0Chunk", "iter_l0"), "fluxcal.pipeline.readers"),
    **dict.fromkeys(("RunSummary", "apply_directory", "apply_file", "calibrate_l0", "iter_calibrated"),
                    "fluxcal.pipeline.run"),
    "open_writer": "fluxcal.pipeline.writers",
}


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, ("quality",))


__all__ = [
    "L0Chunk",
    "RunSummary",
    "apply_directory",
    "apply_file",
    "calibrate",
    "calibrate_arrays",
    "calibrate_l0",
    "correct_numpy",
    "iter_calibrated",
    "iter_l0",
    "keep_freed_memory",
    "load_calibration",
    "make_tables",
    "open_writer",
    "quality",
    "to_dataset",
]
