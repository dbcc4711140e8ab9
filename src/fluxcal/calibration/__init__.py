"""The instrument-agnostic calibration: documents (RESULT/OFFSETS/ALIGNMENT/SCALAR.json) and the model."""

from __future__ import annotations

from typing import TYPE_CHECKING

from fluxcal._lazy import lazy_exports

if TYPE_CHECKING:  # the names for type checkers; at run time each loads on first use (below)
    from fluxcal.calibration.documents import (
        AlignmentDocument,
        AlignmentEvent,
        GroundDocument,
        GroundRange,
        OffsetRange,
        OffsetsDocument,
        ScalarDocument,
        TemperatureModel,
    )
    from fluxcal.calibration.model import Calibration, RangeCalibration, RotationStage, SensorCalibration

#: Where each exported name lives.  The modules load when a name is first asked for, so a command that
#: uses the model only (``apply`` of an IMAP L1A) does not import the four JSON documents' readers
#: (issue 25: start-up per process).
_EXPORTS = {
    **dict.fromkeys(("AlignmentDocument", "AlignmentEvent", "GroundDocument", "GroundRange", "OffsetRange",
                     "OffsetsDocument", "ScalarDocument", "TemperatureModel"), "fluxcal.calibration.documents"),
    **dict.fromkeys(("Calibration", "RangeCalibration", "RotationStage", "SensorCalibration"),
                    "fluxcal.calibration.model"),
}


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)


__all__ = [
    "AlignmentDocument",
    "AlignmentEvent",
    "Calibration",
    "GroundDocument",
    "GroundRange",
    "OffsetRange",
    "OffsetsDocument",
    "RangeCalibration",
    "RotationStage",
    "ScalarDocument",
    "SensorCalibration",
    "TemperatureModel",
]
