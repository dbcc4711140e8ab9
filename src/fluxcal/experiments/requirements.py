"""The pass/fail overview: each requirement, its measured value and its limit.

Requirements come from the seed paper (Table 1 and sections 1, 2.1 and 3.1): the field to
about 0.1 nT, the sensor and mast directions to about 0.1 degree, linearity better than 1e-3,
the degree-4 coil model to better than 3 %, and from statistics: a fit's χ²/dof consistent
with its noise. Each function reads a contract document (or a result object) and returns
:class:`Requirement` rows; :func:`requirements_of` collects them for a report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from fluxcal._results import chi2_limit
from fluxcal.ground.model import lack_of_fit_dof as ground_lack_of_fit_dof

if TYPE_CHECKING:
    from fluxcal.experiments.coils import TruncationStudy
    from fluxcal.experiments.telemetry import EndToEndAccuracy
    from fluxcal.pipeline.l1 import L1Data

__all__ = ["ALIGNMENT_GOAL_DEG", "FIELD_GOAL_NT", "LINEARITY", "PASS", "FAIL", "NOT_RESOLVED", "Requirement",
           "chi2_limit", "lack_of_fit_dof", "requirements_of"]

#: The seed paper's accuracy goal for the calibrated field (abstract, section 4), nT.
FIELD_GOAL_NT = 0.1
#: Required accuracy of the sensor and mast directions (sections 2.1 and 3.1), degrees.
ALIGNMENT_GOAL_DEG = 0.1
#: Table 1: linearity better than 1e-3 of the full reading.
LINEARITY = 1e-3
#: The paper's accuracy of the degree-4 coil model at magnetometers 1-4 (Fig. 8), percent.
COIL_MODEL_PERCENT = 3.0

PASS, FAIL, NOT_RESOLVED = "pass", "fail", "not resolved"


@dataclass(frozen=True)
class Requirement:
    """One line of the overview.

    Attributes
    ----------
    area : str
        Calibration step (``ground``, ``offsets``, ...).
    name : str
        What is required, in words.
    measured : float
        The measured value, in ``unit``.
    limit : float
        The limit, in ``unit``; ``comparison`` says which side passes.
    unit : str
        Unit of ``measured`` and ``limit`` ("" for a ratio).
    status : str
        ``pass``, ``fail`` or ``not resolved`` (the measurement cannot decide: its upper bound
        lies above the limit while the data are consistent with it).
    basis : str
        Where the limit comes from.
    comparison : str
        ``<=`` (measured at most the limit) or ``>=``.
    """

    area: str
    name: str
    measured: float
    limit: float
    unit: str
    status: str
    basis: str
    comparison: str = "<="


def _le(area: str, name: str, measured: float, limit: float, unit: str, basis: str) -> Requirement:
    ok = math.isfinite(measured) and measured <= limit
    return Requirement(area, name, float(measured), float(limit), unit, PASS if ok else FAIL, basis)


def _chi2(area: str, what: str, chi2_red: Any, dof: Any) -> list[Requirement]:
    if chi2_red is None or dof is None:
        return []
    return [_le(area, f"{what}: χ²/dof consistent with the noise", float(chi2_red), chi2_limit(float(dof)), "",
                f"3σ of the reduced χ² with {int(dof)} degrees of freedom")]


def lack_of_fit_dof(range_doc: dict[str, Any]) -> int | None:
    """Degrees of freedom of a RESULT.json range's lack-of-fit χ² (:attr:`fluxcal.ground.RangeFit.lack_of_fit_dof`
    of its ``setups``); None without them."""
    setups = range_doc.get("setups")
    return None if not isinstance(setups, list) or not setups else ground_lack_of_fit_dof(len(setups))


def ground_requirements(result: dict[str, Any]) -> list[Requirement]:
    """Angle sigmas of the averaged ranges, linearity per range, χ²/dof per range (RESULT.json)."""
    out: list[Requirement] = []
    avg = result.get("average", {})
    used = [str(r) for r in avg.get("ranges_used", [])]
    sig = [s for k in ("sensor_angles_sigma_deg", "coil_angles_sigma_deg") for s in avg.get(k, {}).values()]
    if sig:
        out.append(_le("ground", f"sensor and coil angles of the average (ranges {', '.join(used)}), largest σ",
                       max(sig), ALIGNMENT_GOAL_DEG, "deg", "0.1° required direction accuracy (section 2.1)"))
    for r, v in sorted(result.get("ranges", {}).items()):
        if "max_nonlinearity" in v:
            verdict = str(v.get("linearity_verdict", ""))
            nl = float(v["max_nonlinearity"])
            # the verdict of the calibrated test (fluxcal.ground.linearity): out of spec only when the
            # non-linearity is detected and exceeds 1e-3 with significance; the residual bound is shown beside it
            if verdict in ("within spec", "out of spec", "not resolved"):
                status = {"within spec": PASS, "out of spec": FAIL, "not resolved": NOT_RESOLVED}[verdict]
            else:  # a RESULT.json without the test: the residual bound alone
                status = PASS if nl <= LINEARITY else NOT_RESOLVED
            out.append(Requirement("ground", f"range-{r} linearity (largest level residual / full reading)", nl,
                                   LINEARITY, "", status, "Table 1: better than 1e-3"
                                   + ("; the data cannot tell (the residual bound includes the facility's ambient "
                                      "field and noise; the calibrated test is not significant)"
                                      if status == NOT_RESOLVED else "")))
        out += _chi2("ground", f"range-{r} fit (slopes about the model)", v.get("lack_of_fit_chi2_reduced"),
                     lack_of_fit_dof(v))
    return out


def offset_requirements(offsets: dict[str, Any], what: str = "zero offsets", area: str = "offsets"
                        ) -> list[Requirement]:
    """Offset sigma per range against the 0.1 nT goal (OFFSETS.json of a shield or in-flight fit)."""
    out = []
    for r, v in sorted(offsets.get("ranges", {}).items()):
        s = v.get("offset_sigma_nT", {})
        if s:
            out.append(_le(area, f"range-{r} {what}, largest σ", max(map(float, s.values())), FIELD_GOAL_NT,
                           "nT", "0.1 nT field accuracy (abstract)"))
    return out


def coil_requirements(truncation: TruncationStudy) -> list[Requirement]:
    """The degree-4 model at magnetometers 1-4 within 3 % (Fig. 8)."""
    vals = [truncation.misfit(4, m) for m in ("1", "2", "3", "4")]
    vals = [v for v in vals if v is not None]
    if not vals:
        return []
    return [_le("coils", "degree-4 model, rms misfit of |B| at magnetometers 1-4 (largest)", max(vals),
                COIL_MODEL_PERCENT, "%", "Fig. 8: degree 4 fits magnetometers 1-4 to better than 3 %")]


def alignment_requirements(alignment: dict[str, Any]) -> list[Requirement]:
    """Joint alignment angle sigmas against 0.1 degree, and the fit's χ²/dof (ALIGNMENT.json)."""
    sig = alignment.get("sigma", {})
    ang = [float(v) for k, v in sig.items() if k.endswith("_deg")]
    out = []
    if ang:
        out.append(_le("in-flight alignment", "joint α, β, γ, largest σ", max(ang), ALIGNMENT_GOAL_DEG, "deg",
                       "0.1° required mast-direction accuracy (section 3.1)"))
    out += _chi2("in-flight alignment", "joint fit", alignment.get("chi2_reduced"), alignment.get("dof"))
    return out


def l1_requirements(l1: L1Data) -> list[Requirement]:
    """Mean reported calibration-only σ (``B_sc_sigma``, spacecraft frame) of the good samples against the
    0.1 nT goal (an L1 file); the report's end-to-end table shows it beside the total σ."""
    import numpy as np

    good = l1.good
    if not good.any():
        return [Requirement("telemetry", "good samples (quality = 0)", 0.0, 1.0, "samples", FAIL, "", ">=")]
    sig = float(np.nanmax(np.nanmean(l1.sigma_sc[good], axis=0)))  # the calibration-only sigma, B_sc_sigma
    return [_le("telemetry", "mean reported calibration-only σ (B_sc_sigma) of the good samples, largest component",
                sig, FIELD_GOAL_NT, "nT",
                "0.1 nT field accuracy (abstract)")]


def accuracy_requirements(acc: EndToEndAccuracy) -> list[Requirement]:
    """End-to-end rms error against the truth, against 0.1 nT."""
    return [_le("end to end", "calibrated field minus truth, rms (largest component)", float(max(acc.rms_nT)),
                FIELD_GOAL_NT, "nT", "the paper's goal: the field to about 0.1 nT (abstract, section 4)")]


def scalar_requirements(scalar: dict[str, Any]) -> list[Requirement]:
    """The scalar calibration lowers the rms of |B| − F (SCALAR.json: its means and standard deviations)."""
    keys = ("residual_mean_nT_before", "residual_std_nT_before", "residual_mean_nT_after", "residual_std_nT_after")
    if any(scalar.get(k) is None for k in keys):
        return []
    mb, sb, ma, sa = (float(scalar[k]) for k in keys)
    return [_le("scalar calibration", "rms of |B| − F after the fit (limit: before it)", math.hypot(ma, sa),
                math.hypot(mb, sb), "nT", "a calibration must not worsen the agreement with the scalar reference")]


def requirements_of(ground: dict[str, Any] | None = None, offsets: dict[str, Any] | None = None,
                    truncation: TruncationStudy | None = None, alignment: dict[str, Any] | None = None,
                    inflight_offsets: dict[str, Any] | None = None, scalar: dict[str, Any] | None = None,
                    l1: L1Data | None = None, accuracy: EndToEndAccuracy | None = None) -> tuple[Requirement, ...]:
    """Every requirement the given results can be checked against, in report order."""
    out: list[Requirement] = []
    if ground is not None:
        out += ground_requirements(ground)
    if offsets is not None:
        out += offset_requirements(offsets)
    if truncation is not None:
        out += coil_requirements(truncation)
    if alignment is not None:
        out += alignment_requirements(alignment)
    if inflight_offsets is not None:
        out += offset_requirements(inflight_offsets, "in-flight offsets", "in-flight offsets")
    if scalar is not None:
        out += scalar_requirements(scalar)
    if l1 is not None:
        out += l1_requirements(l1)
    if accuracy is not None:
        out += accuracy_requirements(accuracy)
    return tuple(out)
