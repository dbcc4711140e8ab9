"""Capability runs: one experiment end to end, from simulated data to the files and figures it shows.

Each run simulates an experiment with a known truth, fits it with the library's estimators, draws
the figures with :mod:`fluxcal.report` and writes everything under one folder with a JSON summary.
It sits above the experiments and the report (it composes both), beside :mod:`fluxcal.demo`, which
does the same for the whole calibration at once.

Frames and units are those of the modules it calls: coil fields in the coil frame (nT, metres),
alignment angles as deviations from the nominal attitude (degrees).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal import __version__
from fluxcal.calibration.documents import AlignmentDocument
from fluxcal.coils.fit import fit_coil_model
from fluxcal.experiments.coils import nominal_field_rows, truncation_rows
from fluxcal.experiments.inflight import (
    background_leakage_rows,
    budget_rows,
    error_vs_events_study,
    noise_candidate_rows,
)
from fluxcal.inflight import alignment_document, coil_fields, events_from_columns, fit_alignment
from fluxcal.io import write_json
from fluxcal.profile import load_profile
from fluxcal.report.coils import figure_field_map, figure_fit_residuals, figure_truncation
from fluxcal.report.inflight import figure_alignment_series, figure_error_vs_events
from fluxcal.simulate.coilmap import simulate_coil_map
from fluxcal.simulate.samc import simulate_samc

__all__ = ["coil_capability", "inflight_capability"]


def _save(fig: Any, path: Path) -> str:
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return str(path)


def coil_capability(out_dir: str | os.PathLike[str], seed: int = 0, max_degree: int = 8) -> dict[str, Any]:
    """Run the coil capability end to end and write its outputs to ``out_dir``.

    Simulates the Fig. 7 map with the Table 9 SAM-C(A) coefficients as truth and fits it at degree 4
    (``samc-a-fit.toml``, with sigmas), runs the truncation study on the map of a physical coil
    (Biot–Savart loops, Fig. 8) up to ``max_degree``, draws Figs. 8-9 and the fit residuals, and writes
    ``coils-summary.json`` with the eqs. (8)/(9)/(19) comparison.

    Parameters
    ----------
    out_dir : path
        Folder of the outputs (created).
    seed : int
        Seed of the simulated maps.
    max_degree : int
        Highest degree of the truncation study.

    Returns
    -------
    dict
        The summary (also written): ``fit_back`` holds the largest \\|z\\| = \\|estimate − truth\\| / σ of
        the degree-4 coefficients; ``files`` the paths written.
    """
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    sim = simulate_coil_map("selene-samc-a", seed=seed)
    sim.write(d / "coilmap-table9")
    fit = fit_coil_model(sim.map, 4, name="samc-a-fit")
    fit.model.to_toml(d / "samc-a-fit.toml")
    z = (fit.estimates - sim.truth.parameters()) / fit.sigma
    trows = truncation_rows(seed=seed, max_degree=max_degree)
    figures = {"coils-fig8-truncation": figure_truncation(trows),
               "coils-fig8-truncation-vs-truth": figure_truncation(trows, "rms_truth_misfit_percent"),
               "coils-fig9-field-map": figure_field_map(),
               "coils-fit-residuals": figure_fit_residuals(fit.residuals_nT, sim.map, fit.degree,
                                                           fit.noise_sigma_nT)}
    files = {name: _save(fig, d / f"{name}.png") for name, fig in figures.items()}
    summary = {"instrument": "selene-lmag", "fluxcal_version": __version__, "nominal_field": nominal_field_rows(),
               "fit_back": {"degree": 4, "max_abs_z": float(np.abs(z).max()),
                            "within_3_sigma": bool(np.all(np.abs(z) < 3)), **fit.summary()},
               "truncation": trows, "files": {**files, "model": str(d / "samc-a-fit.toml")}}
    write_json(d / "coils-summary.json", summary)
    return summary


def inflight_capability(out_dir: str | os.PathLike[str], seed: int = 0) -> dict[str, Any]:
    """Run the in-flight capability end to end and write its outputs to ``out_dir``.

    Simulates two orbits of SAM-C events every 300 s with a 0.3° peak-to-peak thermal drift of β
    (0.03 nT sensor noise), writes ``EVENTS.csv`` and its ``ALIGNMENT.json``, runs the 400-event
    Monte Carlo of :func:`fluxcal.experiments.inflight.error_vs_events_study` (seed ``seed + 1``) for
    the 1/√N figure, draws both figures, and writes ``inflight-summary.json`` with the budget tables.

    Parameters
    ----------
    out_dir : path
        Folder of the outputs (created).
    seed : int
        Seed of the simulated orbits.

    Returns
    -------
    dict
        The summary (also written), with the paths of the files written.
    """
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    prof = load_profile("selene-lmag")
    sim = simulate_samc(47, seed=seed, noise_nT=0.03, spacing_s=300.0, drift_pp_deg=(0.0, 0.3, 0.0),
                        jump_probability=0.0)
    sim.write_csv(d / "EVENTS.csv")
    fit = fit_alignment(events_from_columns(sim.columns, prof), coil_fields(prof), prof.position_m,
                        prof.attitude_deg)
    doc = alignment_document(fit, prof.name, __version__, bandwidth_s=900.0)
    AlignmentDocument.from_dict(doc, str(d / "ALIGNMENT.json")).to_json(d / "ALIGNMENT.json")
    ev = error_vs_events_study(seed=seed + 1)
    files = {"series": _save(figure_alignment_series(doc, sim.truth.to_dict()), d / "inflight-alignment-series.png"),
             "error_vs_events": _save(figure_error_vs_events(ev["n"], ev["achieved_deg"], ev["predicted_deg"]),
                                      d / "inflight-error-vs-events.png")}
    summary = {"instrument": prof.name, "fluxcal_version": __version__, "budget": budget_rows(),
               "background_leakage": background_leakage_rows(), "noise_candidates": noise_candidate_rows(),
               "error_vs_events": ev, "drift_fit": {"joint": doc["sigma"], "chi2_reduced": doc["chi2_reduced"]},
               "files": {**files, "events": str(d / "EVENTS.csv"), "alignment": str(d / "ALIGNMENT.json")}}
    write_json(d / "inflight-summary.json", summary)
    return summary
