"""fluxcal.report."""
