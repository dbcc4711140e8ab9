"""fluxcal.offsets."""
