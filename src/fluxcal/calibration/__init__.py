"""The instrument-agnostic calibration: documents (RESULT/OFFSETS/ALIGNMENT/SCALAR.json) and the model."""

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
