"""fluxcal.ground."""
