"""The instrument-agnostic calibration: documents (RESULT/OFFSETS/ALIGNMENT/SCALAR.json) and the model."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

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


def __getattr__(name: str) -> Any:
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(mod), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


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
