"""fluxcal.simulate."""
