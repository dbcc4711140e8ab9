"""Zero-offset studies: the per-range fits behind Figs. 5-6, and the paper's two experiments simulated.

:func:`refit_for_figures` refits a user's shield campaign and sensitivity sweep with the
settings recorded in their OFFSETS.json (``alpha``, ``reference_C``, ``temperature_fit``), so
that the figures show the same fit as the file; :func:`simulated_paper_experiments` simulates
the flips and the cooled-box sweep with Table 7 as truth and fits them.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from fluxcal.calibration.documents import GroundDocument
from fluxcal.offsets.campaign import (
    analyse_sweep,
    fit_shield_campaign,
    load_sensitivities,
    read_shield_campaign,
    read_sweep_campaign,
)
from fluxcal.offsets.fit import fit_offsets
from fluxcal.offsets.model import assign_blocks, orientation_array
from fluxcal.offsets.sensitivity import sensitivity_vs_temperature
from fluxcal.profile import load_profile
from fluxcal.simulate.shield import simulate_sensitivity, simulate_shield

if TYPE_CHECKING:
    from fluxcal.offsets.campaign import RangeOffsets
    from fluxcal.offsets.fit import OffsetFit
    from fluxcal.offsets.sensitivity import SensitivityTemperatureResult

__all__ = ["OffsetRefit", "refit_for_figures", "simulated_paper_experiments"]

PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class OffsetRefit:
    """Per-range offset fits of a shield campaign and the sensitivity-sweep analysis.

    Attributes
    ----------
    fits : dict of int to RangeOffsets, or None
        Fits per range (offsets in the sensor-mirror frame, nT; slopes nT/°C), None without a campaign.
    sweep : SensitivityTemperatureResult or None
        Relative sensitivity against temperature, None without a sweep.
    diagnosis : str or None
        The sweep's diagnosis (from the sensitivity file when given, else from ``sweep``).
    settings : dict
        The fit settings used (``alpha``, ``reference_C``, ``temperature_fit``, ``tolerance_C``)
        and where each came from.
    """

    fits: dict[int, RangeOffsets] | None
    sweep: SensitivityTemperatureResult | None
    diagnosis: str | None
    settings: dict[str, Any] = field(default_factory=dict)


def refit_for_figures(offsets_doc: dict[str, Any], ground: PathLike | None = None,
                      shield_campaign: PathLike | None = None, sweep_campaign: PathLike | None = None,
                      sensitivity_doc: dict[str, Any] | None = None,
                      tolerance_C: float = 0.5) -> OffsetRefit:
    """Refit the campaign files behind an OFFSETS.json with the settings it records.

    Parameters
    ----------
    offsets_doc : dict
        The OFFSETS.json document of ``fluxcal offset fit`` (its ``alpha``, ``reference_C`` and
        per-range ``temperature_fit`` are reused).
    ground : path, optional
        The ground RESULT.json the offsets were fitted with (else the instrument profile's values).
    shield_campaign, sweep_campaign : path, optional
        CAMPAIGN.toml of the shield flips, SWEEP.toml of the cooled-box sweep.
    sensitivity_doc : dict, optional
        The JSON of ``fluxcal offset temperature`` (its ``alpha`` and diagnosis are reused).
    tolerance_C : float
        Block tolerance (°C); OFFSETS.json does not record it, ``fluxcal offset fit`` uses 0.5.
    """
    ground_doc = GroundDocument.from_json(ground) if ground is not None else None
    fits = sweep = None
    diag = None if sensitivity_doc is None else sensitivity_doc.get("diagnosis")
    ranges = offsets_doc.get("ranges", {})
    temperature_fit = all(bool(v.get("temperature_fit", True)) for v in ranges.values())
    settings: dict[str, Any] = {"alpha": float(offsets_doc.get("alpha", 0.05)),
                                "reference_C": offsets_doc.get("reference_C"),
                                "temperature_fit": temperature_fit, "tolerance_C": tolerance_C,
                                "source": "OFFSETS.json (tolerance_C: the command's default)"}
    if shield_campaign is not None:
        camp = read_shield_campaign(shield_campaign)
        cal = load_sensitivities(camp.profile, ground_doc, sorted(set(camp.range.tolist())))
        fits = fit_shield_campaign(camp, cal, reference_C=settings["reference_C"], alpha=settings["alpha"],
                                   temperature_fit=temperature_fit, tolerance_C=tolerance_C)
    if sweep_campaign is not None:
        sw = read_sweep_campaign(sweep_campaign)
        cal = load_sensitivities(sw.profile, ground_doc, [sw.range])
        alpha = float((sensitivity_doc or {}).get("alpha", settings["alpha"]))
        sweep = analyse_sweep(sw, cal, alpha=alpha, tolerance_C=tolerance_C)
        diag = diag or sweep.diagnosis
    return OffsetRefit(fits, sweep, diag, settings)


def simulated_paper_experiments(seed: int = 0) -> tuple[dict[int, OffsetFit], SensitivityTemperatureResult]:
    """Simulate the paper's two experiments and fit them: (offset fits per range, sensitivity sweep).

    Flips with Table 7 offsets (ranges 0-2, Fig. 4 orientations for every axis, -35..33 °C), and a
    sensitivity sweep (-45..32 °C, reference: the profile's 14.7 °C of Fig. 6) with a 0.7-degree
    movement of the sensor, about what the paper's 1.7 % component change implies.
    """
    prof = load_profile("selene-lmag")
    data, truth = simulate_shield(prof, seed=seed)
    fits = {}
    for r in (0, 1, 2):
        s = data.range == r
        blocks = assign_blocks(data.orientation[s], data.temperature_C[s])
        fits[r] = fit_offsets(data.digits[s] * truth.sensitivity[r],
                              orientation_array(data.orientation[s], data.orientations), data.temperature_C[s],
                              blocks, c_eps=truth.c_eps, orientation_names=data.orientation[s])
    sweep, _ = simulate_sensitivity(prof, seed=seed, rotation_deg=0.7)
    res = sensitivity_vs_temperature(sweep.temperature_C, sweep.applied_nT, sweep.digits,
                                     prof.ranges[0].sensitivity, truth.c_eps, reference_C=prof.sensitivity_reference_C)
    return fits, res
