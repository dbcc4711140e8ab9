"""fluxcal.pipeline."""
