"""fluxcal.inflight."""
