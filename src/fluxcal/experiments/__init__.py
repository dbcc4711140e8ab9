"""Capability studies: the computations behind the report, apart from its presentation.

Each module runs one kind of study — a comparison with the seed paper's printed values, a
Monte Carlo, a truncation study, an error budget, a refit of a campaign for its figures, the
end-to-end accuracy of a calibrated day — and returns frozen result objects. The report
(:mod:`fluxcal.report`) only draws these objects; it computes no science.

Modules: :mod:`~fluxcal.experiments.coils` (eqs. 8, 9, 19 and the Fig. 8 truncation study),
:mod:`~fluxcal.experiments.inflight` (eqs. 24-27 budget, noise assumptions, background leakage,
the 1/√N Monte Carlo), :mod:`~fluxcal.experiments.offsets` (Figs. 5-6 refits of the campaign
files with the settings recorded in OFFSETS.json), :mod:`~fluxcal.experiments.natural`
(Monte Carlo of in-flight offset accuracy), :mod:`~fluxcal.experiments.telemetry` (end-to-end
accuracy of an L1 file against a known truth), :mod:`~fluxcal.experiments.requirements` (the
pass/fail overview), :mod:`~fluxcal.experiments.provenance` (date, version, checksums, seeds,
settings) and :mod:`~fluxcal.experiments.results` (everything a report shows, read from a
user's files).
"""
