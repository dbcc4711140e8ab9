"""fluxcal.natural."""
