"""The calibration store: versioned calibration sets with validity intervals and provenance (SQLite)."""

from fluxcal.store.sqlite import CalibrationStore, StoredSet

__all__ = ["CalibrationStore", "StoredSet"]
