"""Files of the zero-offset and temperature experiments (CONTRACT §2) and OFFSETS.json.

* ``CAMPAIGN.toml``: ``instrument``, ``data`` (offset.csv, relative to the TOML file) and an
  ``[orientations]`` table, name -> 3x3 matrix, shield frame -> sensor-mirror frame.
* ``offset.csv``: ``orientation, range, temperature_C, mx, my, mz`` (+ optional ``block``).
* Sensitivities and Cε from ``--ground RESULT.json`` (CONTRACT §1: ``ranges.<r>.sensitivity_nT_per_digit``
  and ``average.sensor_angles_deg``) or from the instrument profile.
* ``SWEEP.toml`` (``offset temperature``): ``instrument``, ``data`` (sweep.csv:
  ``temperature_C, applied_nT, mx, my, mz``), ``range`` (default 0), ``reference_C`` (default
  the profile's 14.7 °C), optional ``coil_axis`` and ``setup`` (coil-mirror -> sensor-mirror).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fluxcal.errors import InputError
from fluxcal.geometry import c_epsilon_from_angles
from fluxcal.io import Column, get_key, load_toml, read_csv, resolve_path
from fluxcal.io.limits import load_json
from fluxcal.offsets.fit import OffsetFit, axis_dict, fit_offsets
from fluxcal.offsets.model import AXES, assign_blocks, orientation_array
from fluxcal.offsets.sensitivity import SensitivityTemperatureResult, sensitivity_vs_temperature
from fluxcal.profile import InstrumentProfile, load_profile

if TYPE_CHECKING:
    from fluxcal.calibration.documents import GroundDocument

__all__ = [
    "Sensitivities",
    "RangeOffsets",
    "ShieldCampaign",
    "SweepCampaign",
    "analyse_sweep",
    "fit_shield_campaign",
    "load_sensitivities",
    "offsets_document",
    "read_sensitivity_models",
    "read_shield_campaign",
    "read_sweep_campaign",
    "sweep_document",
]

#: Tolerance on ``OᵀO = I`` and ``det O = 1`` for orientation matrices read from files.
ROTATION_TOL = 1e-3


@dataclass(frozen=True)
class Sensitivities:
    """Sensitivities (per range) and Cε used to turn digits into sensor-frame nT (``u = A M``, then Cε).

    Only the part of a ground calibration the sensor-flip fit needs (not the pipeline's
    :class:`fluxcal.calibration.model.Calibration`).

    Attributes
    ----------
    sensitivity, sensitivity_sigma : dict of int to ndarray, shape (3,), nT/digit
        ``A`` per range along the sensor's own axes, and its one-sigma.
    c_eps : ndarray, shape (3, 3)
        Cε of eq. (3): rows are the sensor axes' unit vectors in the sensor-mirror frame.
    source : str
        Where they come from (a RESULT.json, the profile).
    """

    sensitivity: dict[int, NDArray[np.float64]]
    sensitivity_sigma: dict[int, NDArray[np.float64]]
    c_eps: NDArray[np.float64]
    source: str


@dataclass(frozen=True)
class ShieldCampaign:
    """A parsed CAMPAIGN.toml with its offset.csv."""

    path: Path
    profile: InstrumentProfile
    orientations: dict[str, NDArray[np.float64]]
    orientation: NDArray[np.object_]
    range: NDArray[np.int64]
    temperature_C: NDArray[np.float64]
    digits: NDArray[np.float64]
    block: NDArray[np.object_] | None
    data_path: Path


@dataclass(frozen=True)
class SweepCampaign:
    """A parsed SWEEP.toml with its sweep.csv."""

    path: Path
    profile: InstrumentProfile
    range: int
    reference_C: float
    coil_axis: str
    setup: NDArray[np.float64] | None
    temperature_C: NDArray[np.float64]
    applied_nT: NDArray[np.float64]
    digits: NDArray[np.float64]
    data_path: Path


def _matrix(value: Any, src: str, where: str, proper_rotation: bool = True) -> NDArray[np.float64]:
    ok = (isinstance(value, list) and len(value) == 3
          and all(isinstance(r, list) and len(r) == 3 for r in value)
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for r in value for v in r))
    if not ok:
        raise InputError(src, where, "a 3x3 matrix [[..], [..], [..]] of numbers", repr(value))
    m = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(m)):
        raise InputError(src, where, "finite numbers", repr(value))
    if proper_rotation:
        err = float(np.max(np.abs(m.T @ m - np.eye(3))))
        det = float(np.linalg.det(m))
        if err > ROTATION_TOL:
            raise InputError(src, where, f"a rotation matrix (orthonormal rows within {ROTATION_TOL:g})",
                             f"max |MᵀM − I| = {err:.3g}", "give the orientation as a rotation matrix")
        if abs(det - 1.0) > ROTATION_TOL:
            raise InputError(src, where, "a proper rotation (determinant +1)", f"determinant {det:.3g}",
                             "a determinant of -1 is a mirror image, not a sensor orientation")
        u, _, vt = np.linalg.svd(m)
        m = u @ vt                    # nearest rotation
    return m


def read_shield_campaign(path: str | os.PathLike[str]) -> ShieldCampaign:
    """Read and validate CAMPAIGN.toml and its offset.csv (CONTRACT §2).

    Raises
    ------
    InputError
        A missing key or file, a matrix that is not a proper rotation, an unknown orientation or
        range, a reading outside the ADC range, a missing or non-finite temperature.
    """
    p = Path(path)
    src = str(p)
    tab = load_toml(p)
    instrument = get_key(tab, "instrument", src, str)
    profile = load_profile(instrument if not instrument.endswith(".toml") else resolve_path(p, instrument))
    data_rel = get_key(tab, "data", src, str)
    ors_tab = get_key(tab, "orientations", src, dict)
    if not ors_tab:
        raise InputError(src, "table 'orientations'", "at least one orientation", "an empty table")
    ors = {str(k): _matrix(v, src, f"orientation {k!r}") for k, v in ors_tab.items()}
    data_path = resolve_path(p, data_rel)
    ranges = tuple(str(r) for r in profile.ranges)
    cols = [Column("orientation", "str", choices=tuple(ors)),
            Column("range", "str", choices=ranges),
            Column("temperature_C", "float", lo=-273.15, hi=1000.0),
            *(Column(c, "float", lo=profile.digit_min, hi=profile.digit_max) for c in ("mx", "my", "mz")),
            Column("block", "str", required=False)]
    d = read_csv(data_path, cols, min_rows=2)
    digits = np.stack([d["mx"], d["my"], d["mz"]], axis=1)
    return ShieldCampaign(path=p, profile=profile, orientations=ors, orientation=d["orientation"],
                          range=d["range"].astype(np.int64), temperature_C=d["temperature_C"], digits=digits,
                          block=d.get("block"), data_path=data_path)


def load_sensitivities(profile: InstrumentProfile, ground: GroundDocument | None = None,
                     ranges: list[int] | None = None) -> Sensitivities:
    """Sensitivities and Cε from a ground result (CONTRACT §1) or from the profile.

    Cε is built from the ``average`` sensor angles (the paper's practice, and what the
    telemetry chain of CONTRACT §5 uses), and the sensitivities are the ones that go with it
    (:attr:`fluxcal.calibration.documents.GroundRange.sensitivity`: refitted at the average
    angles when RESULT.json has them).

    Parameters
    ----------
    profile : InstrumentProfile
        The instrument; its nominal sensitivities and sensor angles when ``ground`` is None, and the
        bounds the ground result's sensitivities must keep.
    ground : GroundDocument or None
        RESULT.json as read by :meth:`fluxcal.calibration.documents.GroundDocument.from_json` (the caller
        reads it: the document layer sits above the offsets); it must name this instrument, or none.
    ranges : list of int or None
        The ranges needed (default: every range of ``ground``); a missing one is an error.

    Raises
    ------
    InputError
        A ground result of another instrument, a needed range missing from it, a sensitivity beyond the
        profile's bounds, or a profile without sensor angles when ``ground`` is None.
    """
    if ground is None:
        profile.require("alignment", command="offsets without --ground (the nominal Cε)")
        return Sensitivities(
            sensitivity={r: s.sensitivity.copy() for r, s in profile.ranges.items()},
            sensitivity_sigma={r: s.sensitivity_sigma.copy() for r, s in profile.ranges.items()},
            c_eps=c_epsilon_from_angles(profile.sensor_angles_rad), source=f"profile {profile.name}")
    doc = ground
    if doc.instrument is not None and doc.instrument != profile.name and Path(doc.instrument).stem != profile.name:
        raise InputError(doc.source, "key 'instrument'", f"calibrations of {profile.name!r}", repr(doc.instrument),
                         "use the RESULT.json of this instrument's ground calibration")
    doc.check_bounds(profile)
    sens: dict[int, NDArray[np.float64]] = {}
    sig: dict[int, NDArray[np.float64]] = {}
    for r in ranges if ranges is not None else list(doc.ranges):
        rt = doc.range(r, "the offset data use it")
        sens[r] = np.array(rt.sensitivity)
        sig[r] = np.array(rt.sensitivity_sigma)
    return Sensitivities(sensitivity=sens, sensitivity_sigma=sig, c_eps=np.array(doc.c_epsilon),
                       source=f"ground {doc.source}")


def _xyz(obj: Any, src: str, where: str, positive: bool = False) -> NDArray[np.float64]:
    if not isinstance(obj, dict):
        raise InputError(src, f"key {where!r}", "an object {x, y, z}", repr(obj))
    out = []
    for a in AXES:
        v = obj.get(a)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or (positive and v <= 0):
            raise InputError(src, f"key '{where}.{a}'", "a positive finite number" if positive else "a finite number",
                             repr(v))
        out.append(float(v))
    return np.asarray(out)


@dataclass(frozen=True)
class RangeOffsets:
    """Both fits of one range: ``full`` (slopes on every axis: the test) and ``reported``
    (slopes only where significant: the written model)."""

    range: int
    full: OffsetFit
    reported: OffsetFit
    sensitivity: NDArray[np.float64]
    sensitivity_sigma: NDArray[np.float64]
    orientations_used: tuple[str, ...]
    temperature_fit: bool


def fit_shield_campaign(campaign: ShieldCampaign, calibration: Sensitivities, *, reference_C: float | None = None,
                        alpha: float = 0.05, temperature_fit: bool = True,
                        tolerance_C: float = 0.5, residual_field: str = "auto",
                        model_alpha: float = 0.001) -> dict[int, RangeOffsets]:
    """Fit every range of a campaign (Table 7 layout).

    ``residual_field`` (``auto``, ``constant`` or ``per_step``) and ``model_alpha`` choose the
    shield residual-field model (:func:`~fluxcal.offsets.fit.fit_offsets`); the reported fit
    (slopes only where significant) uses the model the full fit chose.

    ``reference_C`` defaults to the profile's ground-calibration temperature (``[ground]
    temperature_C``, 20 °C for SELENE), so that ``A`` of RESULT.json and the offsets refer to
    the same temperature; a profile without it needs ``reference_C``.
    """
    ref_prof = campaign.profile.ground_temperature_C
    if reference_C is None and ref_prof is None:
        raise InputError(campaign.profile.source, "key 'ground.temperature_C'",
                         "the ground-calibration temperature the offsets refer to", "it is missing",
                         "pass --reference-C")
    ref = float(reference_C if reference_C is not None else ref_prof)
    out: dict[int, RangeOffsets] = {}
    src = str(campaign.path)
    for r in sorted(set(campaign.range.tolist())):
        sel = campaign.range == r
        if r not in calibration.sensitivity:
            raise InputError(calibration.source, f"range {r}", "a sensitivity for every range in the data",
                             "none for this range")
        a = calibration.sensitivity[r]
        y = campaign.digits[sel] * a
        names = campaign.orientation[sel]
        o = orientation_array(names, campaign.orientations)
        t = campaign.temperature_C[sel]
        blocks = assign_blocks(names, t, None if campaign.block is None else campaign.block[sel], tolerance_C)
        ctx = f"{src}: range {r}"
        axes = (True, True, True) if temperature_fit else None
        full = fit_offsets(y, o, t, blocks, c_eps=calibration.c_eps, reference_C=ref, slope_axes=axes, alpha=alpha,
                           orientation_names=names, resolution_nT=a, context=ctx, residual_field=residual_field,
                           model_alpha=model_alpha)
        reported = full
        if temperature_fit and not np.all(full.slope_significant):
            keep = tuple(bool(v) for v in full.slope_significant)
            reported = fit_offsets(y, o, t, blocks, c_eps=calibration.c_eps, reference_C=ref,
                                   slope_axes=keep if any(keep) else None, alpha=alpha, orientation_names=names,
                                   resolution_nT=a, context=ctx, residual_field=full.residual_field_model)
        out[r] = RangeOffsets(range=r, full=full, reported=reported, sensitivity=a,
                              sensitivity_sigma=calibration.sensitivity_sigma.get(r, np.zeros(3)),
                              orientations_used=tuple(sorted(set(names.tolist()))), temperature_fit=temperature_fit)
    return out


def _finite(v: float) -> float | None:
    """``v``, or None for NaN (JSON has no NaN)."""
    return float(v) if math.isfinite(v) else None


def _convert_sensitivity_slope(s: NDArray[np.float64], from_ref: float, to_ref: float) -> NDArray[np.float64]:
    """``A(1 + s (T − r0)) = A'(1 + s' (T − r1))`` with ``A' = A(1 + s (r1 − r0))``: returns ``s'``."""
    return s / (1.0 + s * (to_ref - from_ref))


def offsets_document(results: dict[int, RangeOffsets], profile: InstrumentProfile, calibration: Sensitivities,
                     sensitivity_models: dict[int, tuple[float, NDArray[np.float64]]] | None = None,
                     version: str = "") -> dict[str, Any]:
    """OFFSETS.json (CONTRACT §2 plus the temperature model and diagnostics).

    Parameters
    ----------
    sensitivity_models : dict of int to (reference_C, slopes (3,)), optional
        Relative-sensitivity slopes per range from ``offset temperature`` (only significant
        ones non-zero); converted to the offsets' reference temperature.
    """
    ranges: dict[str, Any] = {}
    for r, res in results.items():
        full, rep = res.full, res.reported
        sens_sys = np.abs(rep.offset_nT) * res.sensitivity_sigma / res.sensitivity
        total = np.sqrt(rep.offset_sigma_nT ** 2 + sens_sys ** 2)
        s_model = np.zeros(3)
        if sensitivity_models and r in sensitivity_models:
            r0, s = sensitivity_models[r]
            s_model = _convert_sensitivity_slope(np.asarray(s, dtype=float), r0, rep.reference_C)
        slope_model = np.where(full.slope_significant, rep.slope_nT_per_C, 0.0)
        ranges[str(r)] = {
            "offset_nT": axis_dict(rep.offset_nT),
            "offset_sigma_nT": axis_dict(total),
            "temperature_slope_nT_per_C": axis_dict(full.slope_nT_per_C),
            "temperature_slope_sigma": axis_dict(full.slope_sigma),
            "temperature_dependence_significant": {a: bool(v) for a, v in zip(AXES, full.slope_significant)},
            "temperature_slope_p_value": axis_dict(full.slope_p),
            "temperature_slope_dof": axis_dict(full.slope_dof),
            "offset_sigma_statistical_nT": axis_dict(rep.offset_sigma_nT),
            "offset_sigma_from_sensitivity_nT": axis_dict(sens_sys),
            "residual_field_nT": axis_dict(rep.residual_field_nT),
            "residual_field_sigma_nT": axis_dict(rep.residual_field_sigma_nT),
            "temperature_model": {
                "reference_C": rep.reference_C,
                "offset_slope_nT_per_C": axis_dict(slope_model),
                "sensitivity_rel_slope_per_C": axis_dict(s_model),
            },
            "temperature_fit": res.temperature_fit,
            "temperature_range_C": [float(np.min(full.block_temperature_C)), float(np.max(full.block_temperature_C))],
            "n_samples": full.n_samples,
            "n_blocks": full.n_blocks,
            "orientations_used": list(res.orientations_used),
            "sensitivity_nT_per_digit": axis_dict(res.sensitivity),
            "noise": {"block_mean_nT": axis_dict(full.noise_block_nT),
                      "within_block_nT": axis_dict(np.nan_to_num(full.noise_within_nT, nan=0.0)),
                      "correlation_inflation": axis_dict(np.nan_to_num(full.correlation_inflation, nan=1.0))},
            "condition_number": full.condition_number,
            "residual_field_model": full.residual_field_model,
            "residual_field_test": {
                "F": _finite(full.residual_field_test_F), "p_value": _finite(full.residual_field_test_p),
                "steps": full.n_steps, "alpha": full.model_alpha,
                "null": "one residual field for every temperature step"},
            "status": rep.status,
            "message": rep.message,
        }
    first = next(iter(results.values()))
    return {
        "instrument": profile.name,
        "fluxcal_version": version,
        "method": ("least squares over block means (orientation x temperature step): offset (sensor frame), "
                   "shield residual field (shield frame; one per temperature step when an F test rejects a "
                   "single field, see residual_field_model) and per-axis temperature slopes; readings are not "
                   "corrected by Ceps^-1, Ceps enters the residual-field design"),
        "sensitivity_source": calibration.source,
        "alpha": first.full.alpha,
        "reference_C": first.full.reference_C,
        "ranges": ranges,
    }


def read_sweep_campaign(path: str | os.PathLike[str]) -> SweepCampaign:
    """Read and validate SWEEP.toml and its sweep.csv (``offset temperature``)."""
    p = Path(path)
    src = str(p)
    tab = load_toml(p)
    instrument = get_key(tab, "instrument", src, str)
    profile = load_profile(instrument if not instrument.endswith(".toml") else resolve_path(p, instrument))
    data_rel = get_key(tab, "data", src, str)
    range_index = int(get_key(tab, "range", src, int, default=profile.default_range))
    if range_index not in profile.ranges:
        raise InputError(src, "key 'range'", f"one of the ranges {sorted(profile.ranges)}", range_index)
    ref_default = profile.sensitivity_reference_C
    if ref_default is None and "reference_C" not in tab:
        raise InputError(src, "key 'reference_C'", "the reference temperature of the sweep (the profile "
                         f"{profile.name!r} has no [temperature] sensitivity_reference_C)", "it is missing")
    ref = float(get_key(tab, "reference_C", src, float, default=ref_default))
    axis = get_key(tab, "coil_axis", src, str, default="x")
    if axis not in AXES:
        raise InputError(src, "key 'coil_axis'", "one of x, y, z", repr(axis))
    setup = _matrix(tab["setup"], src, "key 'setup'") if "setup" in tab else None
    data_path = resolve_path(p, data_rel)
    cols = [Column("temperature_C", "float", lo=-273.15, hi=1000.0), Column("applied_nT", "float", lo=-1e6, hi=1e6),
            *(Column(c, "float", lo=profile.digit_min, hi=profile.digit_max) for c in ("mx", "my", "mz"))]
    d = read_csv(data_path, cols, min_rows=6)
    return SweepCampaign(path=p, profile=profile, range=range_index, reference_C=ref, coil_axis=axis, setup=setup,
                         temperature_C=d["temperature_C"], applied_nT=d["applied_nT"],
                         digits=np.stack([d["mx"], d["my"], d["mz"]], axis=1), data_path=data_path)


def analyse_sweep(sweep: SweepCampaign, calibration: Sensitivities, alpha: float = 0.05,
                  tolerance_C: float = 0.5) -> SensitivityTemperatureResult:
    """Run :func:`~fluxcal.offsets.sensitivity.sensitivity_vs_temperature` on a parsed sweep."""
    if sweep.range not in calibration.sensitivity:
        raise InputError(calibration.source, f"range {sweep.range}", "a sensitivity for the sweep's range",
                         "none for this range")
    return sensitivity_vs_temperature(sweep.temperature_C, sweep.applied_nT, sweep.digits,
                                      calibration.sensitivity[sweep.range], calibration.c_eps,
                                      reference_C=sweep.reference_C, alpha=alpha, tolerance_C=tolerance_C,
                                      source=str(sweep.data_path))


def sweep_document(result: SensitivityTemperatureResult, sweep: SweepCampaign, calibration: Sensitivities,
                   version: str = "") -> dict[str, Any]:
    """The JSON written by ``fluxcal offset temperature``."""
    doc = {"instrument": sweep.profile.name, "fluxcal_version": version, "range": sweep.range,
           "coil_axis": sweep.coil_axis, "sensitivity_source": calibration.source}
    doc.update(result.to_dict())
    return doc


def read_sensitivity_models(path: str | os.PathLike[str]) -> dict[int, tuple[float, NDArray[np.float64]]]:
    """Read the temperature model of an ``offset temperature`` JSON: {range: (reference_C, slopes)}."""
    src = str(path)
    doc = load_json(path)
    if not isinstance(doc, dict):
        raise InputError(src, None, "a JSON object", type(doc).__name__)
    tm = doc.get("temperature_model") if isinstance(doc, dict) else None
    r = doc.get("range") if isinstance(doc, dict) else None
    if not isinstance(tm, dict) or not isinstance(r, int) or isinstance(r, bool):
        raise InputError(src, "keys 'range' and 'temperature_model'", "the output of 'fluxcal offset temperature'",
                         "they are missing")
    ref = tm.get("reference_C")
    if not isinstance(ref, (int, float)) or not math.isfinite(ref):
        raise InputError(src, "key 'temperature_model.reference_C'", "a finite number", repr(ref))
    s = _xyz(tm.get("sensitivity_rel_slope_per_C"), src, "temperature_model.sensitivity_rel_slope_per_C")
    return {int(r): (float(ref), s)}
