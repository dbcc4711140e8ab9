"""In-flight alignment of the magnetometer from the SAM-C calibration coils (seed paper, section 3).

Public interface
----------------
Error budget (eqs. 13-23): :func:`error_budget`, :func:`budget_for_profile`,
:func:`design_matrix`, :func:`q_abg`, :func:`q_xyz`, :class:`ErrorBudget`, :data:`PAPER_NOISE_NT`.

Estimation: :func:`read_events` and :func:`build_event_set` (EVENTS.csv, checks, per-run
separation of the coil signal from the natural field, :func:`separate_runs`),
:func:`fit_alignment` (nonlinear, per event and joint; :class:`AlignmentFit`),
(:func:`fit_groups`: joint fits of groups of events, e.g. per orbit),
:func:`fit_events` (all of it from a file or columns), :func:`forward` (the model).

Time series: :func:`alignment_document` (ALIGNMENT.json), :func:`validity_intervals`,
:func:`smooth_series`.
"""

from fluxcal.inflight.api import events_from_columns, fit_events
from fluxcal.inflight.budget import (
    PAPER_NOISE_NT,
    ErrorBudget,
    budget_for_profile,
    design_matrix,
    error_budget,
    q_abg,
    q_xyz,
)
from fluxcal.inflight.events import EventSet, build_event_set, read_events
from fluxcal.inflight.fit import COND_WARN, AlignmentFit, fit_alignment, fit_groups
from fluxcal.inflight.model import coil_fields, forward
from fluxcal.inflight.params import ALL_PARAMS, DEFAULT_FREE, PARAM_KEYS, parse_free
from fluxcal.inflight.separate import CoilSignals, legendre_basis, separate_runs
from fluxcal.inflight.series import alignment_document, smooth_series, validity_intervals

__all__ = [
    "ALL_PARAMS",
    "COND_WARN",
    "DEFAULT_FREE",
    "PAPER_NOISE_NT",
    "PARAM_KEYS",
    "AlignmentFit",
    "CoilSignals",
    "ErrorBudget",
    "EventSet",
    "alignment_document",
    "budget_for_profile",
    "build_event_set",
    "coil_fields",
    "design_matrix",
    "error_budget",
    "events_from_columns",
    "fit_alignment",
    "fit_events",
    "fit_groups",
    "forward",
    "legendre_basis",
    "parse_free",
    "q_abg",
    "q_xyz",
    "read_events",
    "separate_runs",
    "smooth_series",
    "validity_intervals",
]
