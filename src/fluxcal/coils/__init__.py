"""fluxcal.coils."""
