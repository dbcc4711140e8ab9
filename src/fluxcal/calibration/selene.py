"""SELENE's calibration chain as a producer of the instrument-agnostic model.

The seed paper's correction (eqs. 2, 3, 12) in the model's terms (:mod:`fluxcal.calibration.model`),
per range ``r``::

    gain            = A_r (RESULT.json; the sensitivities at the average angles where given)
    matrix (Mx)     = Cε⁻¹ of the average sensor angles (eq. 3)
    offset_before   = B_offset,r (OFFSETS.json, nT, subtracted after the gain)
    offset_after    = 0
    temperature     = OFFSETS.json temperature_model (reference, offset slope, relative sensitivity slope)
    rotation chain  = one stage "sensor-mirror -> spacecraft", B_sc = R(α₀ + Δα, β₀ + Δβ, γ₀ + Δγ)ᵀ B_mirror
                      (kind "euler-eq12-transposed"; a series of in-flight events is slerped)

Covariances: the sensitivities' (3, 3) covariance, the offsets' sigmas, the Cε-angle covariance
propagated to the (9, 9) covariance of the elements of Cε⁻¹ through the analytic derivative
``∂Cε⁻¹/∂ε_k = −Cε⁻¹ (∂Cε/∂ε_k) Cε⁻¹``, the alignment angle sigmas and the 1-digit quantization:
first-order propagation through the model gives exactly the pipeline's per-vector sigma.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fluxcal.calibration.model import Calibration, RangeCalibration, RotationStage, SensorCalibration
from fluxcal.errors import InputError

__all__ = ["from_calibration_set", "from_documents", "from_profile", "from_results", "matrix_covariance"]


def _profile(profile: Any) -> Any:
    from fluxcal.profile import InstrumentProfile, load_profile

    return profile if isinstance(profile, InstrumentProfile) else load_profile(profile)


def _sensor_name(profile: Any) -> str:
    """The profile's (first) sensor name (``sensors = [...]``; default the instrument name)."""
    names = getattr(profile, "sensors", None)
    if isinstance(names, (tuple, list)) and names:
        return str(names[0])
    return str(profile.name)


@functools.lru_cache(maxsize=64)
def _sensor_name_of(instrument: str) -> str:
    try:
        return _sensor_name(_profile(instrument))
    except InputError:
        return instrument


def _c_eps_and_derivatives(angles: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cε of eq. (3) and ∂Cε/∂(φx, φy, φz, θx, θy, θz) (6, 3, 3), analytic (:mod:`fluxcal.geometry`)."""
    from fluxcal.geometry import c_epsilon_derivatives, c_epsilon_from_angles

    a = np.asarray(angles, float)
    return c_epsilon_from_angles(a), np.asarray(c_epsilon_derivatives(a), float)


def matrix_covariance(sensor_angles_rad: NDArray[np.float64], sensor_angles_cov: NDArray[np.float64]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``Mx = Cε⁻¹`` and the (9, 9) covariance of its row-major elements.

    Parameters
    ----------
    sensor_angles_rad : ndarray, shape (6,), rad
    sensor_angles_cov : ndarray, shape (6, 6), rad²

    Returns
    -------
    mx : ndarray, shape (3, 3)
    cov : ndarray, shape (9, 9)
        ``D Σε Dᵀ`` with ``D[:, k] = vec(−Cε⁻¹ ∂Cε/∂ε_k Cε⁻¹)``.
    """
    c, dc = _c_eps_and_derivatives(sensor_angles_rad)
    ci = np.linalg.inv(c)
    d = -np.einsum("ij,kjl,lm->kim", ci, dc, ci).reshape(6, 9).T
    cov = d @ np.asarray(sensor_angles_cov, float) @ d.T
    return ci, 0.5 * (cov + cov.T)


def from_calibration_set(cs: Any, sensor: str | None = None, frame: str = "sensor-mirror",
                         output_frame: str = "spacecraft") -> Calibration:
    """The model of a :class:`fluxcal.pipeline.calibration.CalibrationSet` (SELENE's parsed documents).

    Parameters
    ----------
    cs : CalibrationSet
    sensor : str, optional
        Sensor name (default: the profile's ``sensor_name``, else the instrument name).
    """
    if sensor is None:
        sensor = getattr(cs, "sensor", "") or _sensor_name_of(str(cs.instrument))
    mx, mcov = matrix_covariance(cs.sensor_angles_rad, cs.sensor_angles_cov)
    ranges = {}
    for r in range(cs.n_ranges):
        a = np.asarray(cs.sensitivity[r], float)
        if not np.all(np.isfinite(a)):
            continue
        tref = float(cs.temperature_reference_C[r])
        has_t = np.isfinite(tref)
        ranges[r] = RangeCalibration(
            matrix=mx, gain=a, offset_before=cs.offset[r], offset_before_unit="nT", offset_after=np.zeros(3),
            temperature_reference_C=tref if has_t else None,
            gain_slope_per_C=cs.sensitivity_rel_slope[r] if has_t else np.zeros(3),
            offset_before_slope_per_C=cs.offset_slope[r] if has_t else np.zeros(3),
            gain_cov=cs.sensitivity_cov[r], offset_before_cov=np.diag(np.asarray(cs.offset_sigma[r], float) ** 2),
            matrix_cov=mcov, quantization_counts=1.0)
    al = cs.alignment
    stages: tuple[RotationStage, ...] = ()
    if getattr(cs, "has_rotation", True):
        total = al.nominal_rad[None, :] + al.deviation_rad
        stages = (RotationStage.euler(total, al.sigma_rad, al.times_ns, transposed=True,
                                      name=f"{frame} -> {output_frame}", from_frame=frame, to_frame=output_frame,
                                      valid_from_ns=al.valid_from_ns, valid_to_ns=al.valid_to_ns,
                                      restricted=al.restricted),)
    adc = getattr(cs, "adc_bits", 16)
    s = SensorCalibration(sensor, ranges, n_ranges=cs.n_ranges, adc_bits=adc, integer_counts=True, time_shift_s=0.0,
                          frame=frame, rotations=stages, noise_level_nT=float(getattr(cs, "noise_level_nT", 0.0)))
    prov = dict(cs.provenance)
    prov.setdefault("producer", "fluxcal.calibration.selene")
    return Calibration(cs.instrument, {sensor: s}, int(cs.valid_from_ns), int(cs.valid_to_ns),
                       str(prov.get("version", "1")), prov)


# --------------------------------------------------------------------------- documents in memory
def _as_dict(x: Any, kind: str) -> dict[str, Any] | None:
    """A contract document as a dict: a dict, a document object (``to_dict``), a fit result, or a path."""
    if x is None:
        return None
    if isinstance(x, Mapping) and (not x or all(isinstance(k, str) for k in x)):
        return dict(x)
    if isinstance(x, (str, os.PathLike)):
        from fluxcal.calibration.documents import read_json

        return read_json(x)
    to_dict = getattr(x, "to_dict", None)
    if callable(to_dict):
        d = to_dict()
        if isinstance(d, Mapping):
            return dict(d)
    raise InputError(f"{kind} result", None, "a fit result, a parsed document, a dict or a path",
                     type(x).__name__)


def _ground_dict(g: Any) -> dict[str, Any]:
    return _as_dict(g, "ground")  # GroundResult and GroundDocument both have to_dict()


def _offsets_dict(o: Any, profile: Any, sensitivity_models: Any = None) -> dict[str, Any]:
    if isinstance(o, Mapping) and o and all(isinstance(k, (int, np.integer)) for k in o):
        from fluxcal import __version__
        from fluxcal.offsets.campaign import offsets_document

        # dict of RangeOffsets (fluxcal.offsets.campaign.fit_shield_campaign): the document `offset fit` writes
        return offsets_document(dict(o), profile, SimpleNamespace(source="in memory"), sensitivity_models,
                                version=__version__)
    return _as_dict(o, "offsets")


def _alignment_dict(a: Any, profile: Any) -> dict[str, Any] | None:
    if a is None:
        return None
    if hasattr(a, "event_estimates") and hasattr(a, "parameters"):  # an AlignmentFit in memory
        from fluxcal import __version__
        from fluxcal.inflight.series import alignment_document

        return alignment_document(a, profile.name, __version__)
    return _as_dict(a, "alignment")


def from_documents(ground: Mapping[str, Any], offsets: Mapping[str, Any], alignment: Mapping[str, Any] | None,
                   profile: Any = "selene-lmag", alignment_source: str = "events",
                   valid_from: int | str | None = None, valid_to: int | str | None = None,
                   provenance: dict[str, Any] | None = None) -> Calibration:
    """The model from the contract's RESULT/OFFSETS/ALIGNMENT contents (dicts), as ``fluxcal apply`` reads them."""
    from fluxcal.calibration.model import NEVER, _time_ns
    from fluxcal.pipeline.calibration import calibration_from_dicts, select_alignment

    prof = _profile(profile)
    adat = select_alignment(dict(alignment), alignment_source) if alignment is not None else None
    vf = None if valid_from is None else _time_ns(valid_from, "--valid-from", None, NEVER[0])
    vt = None if valid_to is None else _time_ns(valid_to, "--valid-to", None, NEVER[1])
    cs = calibration_from_dicts(dict(ground), dict(offsets), adat, prof,
                                sources={"ground": "in memory", "offsets": "in memory",
                                         "alignment": None if alignment is None else "in memory",
                                         "alignment_source": alignment_source},
                                valid_from_ns=vf, valid_to_ns=vt, provenance=provenance)
    return from_calibration_set(cs, _sensor_name(prof))


def from_results(ground_result: Any, offsets_result: Any, alignment_result: Any = None,
                 profile: Any = "selene-lmag", alignment_source: str = "events",
                 sensitivity_models: Any = None, valid_from: int | str | None = None,
                 valid_to: int | str | None = None) -> Calibration:
    """SELENE's chain from the fit objects in memory — no file written.

    Parameters
    ----------
    ground_result : GroundResult, GroundDocument, dict or path
        ``fluxcal.ground.fit_campaign`` output (or RESULT.json content).
    offsets_result : dict of int to RangeOffsets, OffsetsDocument, dict or path
        ``fluxcal.offsets.campaign.fit_shield_campaign`` output (or OFFSETS.json content).
    alignment_result : AlignmentFit, AlignmentDocument, dict, path or None
        ``fluxcal.inflight.fit_events`` output (or ALIGNMENT.json content); None: nominal attitude.
    profile : InstrumentProfile or name/path
    alignment_source : {"events", "trend", "joint"}
        As ``fluxcal apply --alignment-source``.
    sensitivity_models : dict, optional
        ``offset temperature`` slopes for an in-memory offsets fit (see ``offsets_document``).

    Returns
    -------
    Calibration
        The same numbers (and per-vector sigma) as ``fluxcal apply`` with the files these results write.
    """
    prof = _profile(profile)
    g = _ground_dict(ground_result)
    o = _offsets_dict(offsets_result, prof, sensitivity_models)
    a = _alignment_dict(alignment_result, prof)
    for d, kind in ((g, "ground"), (o, "offsets"), (a, "alignment")):
        inst = None if d is None else d.get("instrument")
        if isinstance(inst, str) and inst != prof.name:
            raise InputError(f"{kind} result", "instrument", f"results of {prof.name!r}", repr(inst))
    return from_documents(g, o, a, prof, alignment_source, valid_from, valid_to,
                          provenance={"producer": "fluxcal.calibration.selene.from_results"})


def from_profile(profile: Any) -> Calibration:
    """The nominal calibration of a profile: its sensitivities and offsets, its average sensor angles
    (identity without them) and its nominal attitude (no rotation without a mounting).

    For an instrument described only by a profile file (no ground campaign yet).
    """
    from fluxcal.geometry import c_epsilon
    from fluxcal.profile import SENSOR_ANGLE_KEYS

    prof = _profile(profile)
    ang = getattr(prof, "sensor_angles_deg", None) or {}
    if ang and all(k in ang for k in SENSOR_ANGLE_KEYS):
        a = np.radians([ang[k] for k in SENSOR_ANGLE_KEYS])
        mx = np.linalg.inv(c_epsilon(a[:3], a[3:]))
    else:
        mx = np.eye(3)
    ranges = {}
    for r, spec in prof.ranges.items():
        ranges[r] = RangeCalibration(matrix=mx, gain=spec.sensitivity, offset_before=spec.offset_nT,
                                     gain_cov=np.diag(np.asarray(spec.sensitivity_sigma, float) ** 2),
                                     offset_before_cov=np.diag(np.asarray(spec.offset_sigma_nT, float) ** 2),
                                     quantization_counts=1.0)
    att = getattr(prof, "attitude_deg", None)
    stages: tuple[RotationStage, ...] = ()
    if att is not None and np.size(att) == 3:
        stages = (RotationStage.euler(np.radians(att), None, transposed=True),)
    noise = float(prof.raw.get("noise_level_nT", 0.0) or 0.0) if isinstance(prof.raw, Mapping) else 0.0
    nr = max(prof.ranges) + 1 if prof.ranges else 1
    s = SensorCalibration(_sensor_name(prof), ranges, n_ranges=nr, adc_bits=prof.adc_bits,
                          frame="sensor-mirror" if stages else "sensor", rotations=stages, noise_level_nT=noise)
    return Calibration(prof.name, {s.name: s}, version="nominal",
                       provenance={"producer": "fluxcal.calibration.selene.from_profile", "profile": prof.source})
