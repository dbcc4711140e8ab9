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

import os
from collections.abc import Mapping
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluxcal.calibration.model import NEVER, Calibration, RangeCalibration, RotationStage, SensorCalibration, _time_ns
from fluxcal.errors import InputError

__all__ = ["alignment_stage", "from_documents", "from_parameters", "from_profile", "from_results", "load_calibration",
           "matrix_covariance"]


def _profile(profile: Any) -> Any:
    from fluxcal.profile import InstrumentProfile, load_profile

    return profile if isinstance(profile, InstrumentProfile) else load_profile(profile)


def _sensor_name(profile: Any) -> str:
    """The profile's (first) sensor name (``sensors = [...]``; default the instrument name)."""
    names = getattr(profile, "sensors", None)
    if isinstance(names, (tuple, list)) and names:
        return str(names[0])
    return str(profile.name)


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
    ci = np.asarray(np.linalg.inv(c), np.float64)
    d = -np.einsum("ij,kjl,lm->kim", ci, dc, ci).reshape(6, 9).T
    cov = d @ np.asarray(sensor_angles_cov, float) @ d.T
    return ci, 0.5 * (cov + cov.T)


def from_parameters(instrument: str, sensor: str, sensitivity: ArrayLike, sensitivity_cov: ArrayLike,
                    offset: ArrayLike, offset_sigma: ArrayLike, temperature_reference_C: ArrayLike,
                    offset_slope: ArrayLike, sensitivity_rel_slope: ArrayLike, sensor_angles_rad: ArrayLike,
                    sensor_angles_cov: ArrayLike, rotation: RotationStage | None = None,
                    valid_from_ns: int = NEVER[0], valid_to_ns: int = NEVER[1],
                    provenance: Mapping[str, Any] | None = None, adc_bits: int = 16,
                    noise_level_nT: float = 0.0, frame: str = "sensor-mirror") -> Calibration:
    """SELENE's chain as the model, from its physical parameters (the one builder of this module).

    Parameters
    ----------
    instrument, sensor : str
        Profile name and sensor name.
    sensitivity : array_like, shape (R, 3), nT/digit
        ``A`` per range along the sensor's own axes; a range with a non-finite entry is left uncalibrated.
    sensitivity_cov : array_like, shape (R, 3, 3), (nT/digit)²
    offset, offset_sigma : array_like, shape (R, 3), nT
        Zero offsets ``B_offset`` (sensor axes, **subtracted** after the gain: ``A M − B_offset``) at the
        reference temperature, and their one-sigma.
    temperature_reference_C : array_like, shape (R,), °C
        NaN where a range has no temperature model.
    offset_slope : array_like, shape (R, 3), nT/°C
    sensitivity_rel_slope : array_like, shape (R, 3), 1/°C
    sensor_angles_rad : array_like, shape (6,), rad
        (φx, φy, φz, θx, θy, θz) of Cε (eq. 3); the model's matrix is ``Mx = Cε⁻¹``.
    sensor_angles_cov : array_like, shape (6, 6), rad²
    rotation : RotationStage, optional
        The stage ``frame -> spacecraft`` (for SELENE ``B_sc = R(α, β, γ)ᵀ B_mirror``, kind
        ``"euler-eq12-transposed"``); None: no spacecraft frame (L1 ``b_sc`` = ``b_sensor``).
    valid_from_ns, valid_to_ns : int
        ``[valid_from, valid_to)``, int64 ns since 1970 UTC (open: :data:`NEVER`).
    provenance : mapping, optional
        Sources, methods (its ``version`` key, default ``"1"``, is the calibration's version).
    adc_bits : int
        ADC width (count limits ``−2^(bits−1) .. 2^(bits−1) − 1``).
    noise_level_nT : float
        White noise per component, added in quadrature to the *total* sigma.
    frame : str
        Name of the sensor's orthogonal frame (SELENE: the sensor mirror).

    Returns
    -------
    Calibration
        One sensor, one :class:`RangeCalibration` per calibrated range (``gain = A``, ``Mx = Cε⁻¹`` with the
        (9, 9) covariance of :func:`matrix_covariance`, ``offset_before = B_offset`` in nT, quantization 1 digit).
    """
    sens = np.asarray(sensitivity, float)
    scov = np.asarray(sensitivity_cov, float)
    mx, mcov = matrix_covariance(np.asarray(sensor_angles_rad, float), np.asarray(sensor_angles_cov, float))
    n_ranges = int(sens.shape[0])
    rows = {r: (sens[r], scov[r]) for r in range(n_ranges) if np.all(np.isfinite(sens[r]))}
    ranges = _ranges(rows, mx, mcov, offset, offset_sigma, temperature_reference_C, offset_slope,
                     sensitivity_rel_slope)
    return _calibration(instrument, sensor, ranges, n_ranges, rotation, valid_from_ns, valid_to_ns, provenance,
                        adc_bits, noise_level_nT, frame)


def _ranges(sensitivity: Mapping[int, tuple[NDArray[np.float64], NDArray[np.float64]]], mx: NDArray[np.float64],
            mcov: NDArray[np.float64], offset: ArrayLike, offset_sigma: ArrayLike,
            temperature_reference_C: ArrayLike, offset_slope: ArrayLike, sensitivity_rel_slope: ArrayLike
            ) -> dict[int, RangeCalibration]:
    """The model's ranges: ``sensitivity`` maps each calibrated range to its ``A`` (shape (3,), nT/digit) and
    covariance ((3, 3), (nT/digit)²), taken as they are (a document's read-only arrays are not copied again:
    :func:`fluxcal.calibration.model._arr`); the other arguments as :func:`from_parameters`' (rows by range)."""
    off = np.asarray(offset, float)
    osig = np.asarray(offset_sigma, float)
    tref_all = np.asarray(temperature_reference_C, float)
    oslope = np.asarray(offset_slope, float)
    sslope = np.asarray(sensitivity_rel_slope, float)
    ranges = {}
    for r, (a, a_cov) in sensitivity.items():
        tref = float(tref_all[r])
        has_t = np.isfinite(tref)
        ranges[r] = RangeCalibration(
            matrix=mx, gain=a, offset_before=off[r], offset_before_unit="nT", offset_after=np.zeros(3),
            temperature_reference_C=tref if has_t else None,
            gain_slope_per_C=sslope[r] if has_t else np.zeros(3),
            offset_before_slope_per_C=oslope[r] if has_t else np.zeros(3),
            gain_cov=a_cov, offset_before_cov=np.diag(osig[r] ** 2),
            matrix_cov=mcov, quantization_counts=1.0)
    return ranges


def _calibration(instrument: str, sensor: str, ranges: dict[int, RangeCalibration], n_ranges: int,
                 rotation: RotationStage | None, valid_from_ns: int, valid_to_ns: int,
                 provenance: Mapping[str, Any] | None, adc_bits: int, noise_level_nT: float,
                 frame: str) -> Calibration:
    """One sensor's ranges and rotation stage as the model (arguments as :func:`from_parameters`')."""
    stages = () if rotation is None else (rotation,)
    s = SensorCalibration(sensor, ranges, n_ranges=n_ranges, adc_bits=int(adc_bits), integer_counts=True,
                          time_shift_s=0.0, frame=frame, rotations=stages, noise_level_nT=float(noise_level_nT))
    prov = dict(provenance or {})
    prov.setdefault("producer", "fluxcal.calibration.selene")
    return Calibration(instrument, {sensor: s}, int(valid_from_ns), int(valid_to_ns),
                       str(prov.get("version", "1")), prov)


def alignment_stage(nominal_rad: ArrayLike, deviation_rad: ArrayLike, sigma_rad: ArrayLike,
                    times_ns: ArrayLike | None = None, valid_from_ns: ArrayLike | None = None,
                    valid_to_ns: ArrayLike | None = None, restricted: bool = False,
                    frame: str = "sensor-mirror", output_frame: str = "spacecraft") -> RotationStage:
    """SELENE's rotation stage ``frame -> output_frame``: ``B_sc = R(α₀ + Δα, β₀ + Δβ, γ₀ + Δγ)ᵀ B_mirror``.

    Parameters
    ----------
    nominal_rad : array_like, shape (3,), rad
        The profile's nominal attitude (α₀, β₀, γ₀) of eq. (12) (``R`` maps spacecraft -> magnetometer).
    deviation_rad, sigma_rad : array_like, shape (K, 3), rad
        In-flight deviations (angles add to the nominal) and their one-sigma, one row per key.
    times_ns : array_like, shape (K,), int64 ns, optional
        Key times, increasing (slerped between keys; the nearest key holds outside them).
    valid_from_ns, valid_to_ns : array_like, shape (K,), int64 ns, optional
        Each key's validity (open: :data:`NEVER`); ``restricted``: flag samples outside all of them.
    """
    total = np.asarray(nominal_rad, float)[None, :] + np.atleast_2d(np.asarray(deviation_rad, float))
    return RotationStage.euler(total, np.atleast_2d(np.asarray(sigma_rad, float)), times_ns, transposed=True,
                               name=f"{frame} -> {output_frame}", from_frame=frame, to_frame=output_frame,
                               valid_from_ns=valid_from_ns, valid_to_ns=valid_to_ns, restricted=restricted)


# --------------------------------------------------------------------------- documents -> model
def _document(cls: Any, x: Any, default_source: str) -> Any:
    """``x`` as a document of class ``cls``: the document itself, a dict (parsed), or a path (read once)."""
    if isinstance(x, cls):
        return x
    if isinstance(x, Mapping):
        return cls.from_dict(x, default_source)
    if isinstance(x, (str, os.PathLike)):
        return cls.from_json(x)
    raise InputError(default_source, None, f"a fit result, a {cls.KIND} document, its dict or its path",
                     type(x).__name__)


def _document_data(x: Any, source: str) -> Mapping[str, Any]:
    """``x`` if it is a JSON object (a dict), else the one-line error naming ``source``."""
    if not isinstance(x, Mapping):
        raise InputError(source, None, "a JSON object (a calibration document)", type(x).__name__)
    return x


def _range_key(key: Any, src: str, nr: int) -> int:
    try:
        r = int(key)
    except (TypeError, ValueError):
        raise InputError(src, f"key ranges.{key}", f"a range number 0-{nr - 1}", repr(key)) from None
    if not 0 <= r < nr:
        raise InputError(src, f"key ranges.{key}", f"a range number 0-{nr - 1}", repr(key))
    return r


def from_documents(ground: Any, offsets: Any, alignment: Any = None, profile: Any = "selene-lmag",
                   alignment_source: str = "events", valid_from: int | str | None = None,
                   valid_to: int | str | None = None, provenance: Mapping[str, Any] | None = None,
                   sources: Mapping[str, Any] | None = None) -> Calibration:
    """The model from the contract's RESULT/OFFSETS/ALIGNMENT documents, as ``fluxcal apply`` uses them.

    Parameters
    ----------
    ground : GroundDocument, dict or path
        Its ``sensitivity`` (at the average angles where given) and ``sensitivity_covariance`` per range,
        the ``average`` sensor angles and their covariance (Cε).
    offsets : OffsetsDocument, dict or path
        Offsets, sigmas and temperature models; a range it does not list takes the profile's nominal offset
        (recorded in the provenance's ``offset_fallback_ranges``).  Its ``valid_from``/``valid_to`` are the
        calibration's validity unless ``valid_from``/``valid_to`` are given.
    alignment : AlignmentDocument, dict, path or None
        In-flight deviations from the nominal attitude; None: the nominal attitude.
    profile : InstrumentProfile or name/path
    alignment_source : {"events", "trend", "joint"}
        Which alignment of the document is interpolated (:meth:`AlignmentDocument.select`).
    valid_from, valid_to : int ns or ISO 8601 str, optional
    provenance : mapping, optional
        Merged into the provenance (``label``, ``store``, ...).
    sources : mapping, optional
        Names of the documents' origins (default ``"in memory"``).

    Raises
    ------
    InputError
        A malformed document, a range number outside the instrument's, ``valid_to`` not after ``valid_from``,
        two alignment events at the same time.
    """
    from fluxcal.calibration.documents import AlignmentDocument, GroundDocument, OffsetsDocument

    prof = _profile(profile)
    if sources is None:
        sources = {"ground": "in memory", "offsets": "in memory",
                   "alignment": None if alignment is None else "in memory", "alignment_source": alignment_source}
    sources = dict(sources)
    g = _document(GroundDocument, ground, str(sources.get("ground") or "RESULT.json"))
    o = _document(OffsetsDocument, offsets, str(sources.get("offsets") or "OFFSETS.json"))
    a = None if alignment is None else _document(AlignmentDocument, alignment,
                                                 str(sources.get("alignment") or "ALIGNMENT.json"))
    if a is not None:
        a = a.select(alignment_source)
    vf_arg = None if valid_from is None else _time_ns(valid_from, "--valid-from", None, NEVER[0])
    vt_arg = None if valid_to is None else _time_ns(valid_to, "--valid-to", None, NEVER[1])
    nr = max(prof.ranges) + 1 if prof.ranges else 4
    g.check_ranges(nr)
    off = np.zeros((nr, 3))
    osig = np.zeros((nr, 3))
    tref = np.full(nr, np.nan)
    oslope = np.zeros((nr, 3))
    sslope = np.zeros((nr, 3))
    for r, spec in prof.ranges.items():
        off[r], osig[r] = spec.offset_nT, spec.offset_sigma_nT
    osrc = str(sources.get("offsets") or o.source)
    for r in o.ranges:
        _range_key(r, osrc, nr)
    for r, orng in o.ranges.items():
        off[r] = orng.offset_nT
        osig[r] = np.abs(orng.offset_sigma_nT)
        tm = orng.temperature_model
        if tm is not None:
            tref[r] = tm.reference_C
            oslope[r] = tm.offset_slope_nT_per_C
            sslope[r] = tm.sensitivity_rel_slope_per_C
    fallback = sorted(set(prof.ranges) - set(o.ranges))
    vf = NEVER[0] if vf_arg is None else vf_arg
    vt = NEVER[1] if vt_arg is None else vt_arg
    if vf_arg is None and o.valid_from_ns is not None:
        vf = o.valid_from_ns
    if vt_arg is None and o.valid_to_ns is not None:
        vt = o.valid_to_ns
    if vt <= vf:
        raise InputError(osrc, "keys 'valid_from'/'valid_to'", "valid_to later than valid_from",
                         f"{o.raw.get('valid_from')!r} .. {o.raw.get('valid_to')!r}")
    nominal = np.zeros(3) if prof.attitude_deg is None else np.radians(prof.attitude_deg)
    stage: RotationStage | None = None
    if a is None:
        if prof.attitude_deg is not None:
            stage = alignment_stage(nominal, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1, np.int64),
                                    np.array([NEVER[0]]), np.array([NEVER[1]]))
    elif not a.is_series:
        stage = alignment_stage(nominal, np.radians(a.deviation_deg)[None], np.abs(np.radians(a.sigma_deg))[None],
                                np.zeros(1, np.int64), np.array([NEVER[0]]), np.array([NEVER[1]]))
    else:
        ev = a.series
        t = np.array([e.time_ns for e in ev], np.int64)
        order = np.argsort(t, kind="stable")
        ts = t[order]
        if np.any(np.diff(ts) <= 0):
            raise InputError(str(sources.get("alignment") or a.source), "key 'series'", "events with distinct times",
                             "two events at the same time")
        restricted = any(e.valid_from_ns is not None or e.valid_to_ns is not None for e in ev)
        stage = alignment_stage(
            nominal, np.radians([e.deviation_deg for e in ev])[order],
            np.abs(np.radians([e.sigma_deg for e in ev]))[order], ts,
            np.array([NEVER[0] if e.valid_from_ns is None else e.valid_from_ns for e in ev], np.int64)[order],
            np.array([NEVER[1] if e.valid_to_ns is None else e.valid_to_ns for e in ev], np.int64)[order],
            restricted)
    prov = {"instrument": prof.name, "sources": sources, "offset_fallback_ranges": fallback,
            "offset_method": o.method or "sensor flips (ground)",
            "ground_fluxcal_version": g.raw.get("fluxcal_version")}
    prov.update(provenance or {})
    noise = prof.raw.get("noise_level_nT", 0.0) if isinstance(prof.raw, dict) else 0.0
    noise = float(noise) if isinstance(noise, (int, float)) and not isinstance(noise, bool) else 0.0
    # each range's A is the document's own parsed array, kept by the model's range (not copied again)
    mx, mcov = matrix_covariance(np.array(g.sensor_angles_rad, dtype=float), np.array(g.sensor_angles_cov, dtype=float))
    ranges = _ranges({r: (rg.sensitivity, rg.sensitivity_covariance) for r, rg in g.ranges.items()}, mx, mcov,
                     off, osig, tref, oslope, sslope)
    return _calibration(prof.name, _sensor_name(prof), ranges, nr, stage, int(vf), int(vt), prov,
                        int(prof.adc_bits), noise, "sensor-mirror")


def load_calibration(ground: Any, offsets: Any, alignment: Any = None, instrument: Any = None,
                     alignment_source: str = "events") -> Calibration:
    """The calibration of ``fluxcal apply --ground --offsets [--alignment]``: each document read once,
    bounded and parsed by its own class against the instrument's profile (``from_checked``: RESULT.json's
    bounds applied as each value is parsed, in one pass), then built into the model, whose ranges keep the
    document's parsed sensitivity arrays.

    Parameters
    ----------
    ground : path, dict or GroundDocument
        RESULT.json of ``fluxcal ground fit`` (contract section 1).
    offsets : path, dict or OffsetsDocument
        OFFSETS.json of ``fluxcal offset fit`` or ``offset inflight`` (sections 2 and 6).
    alignment : path, dict or AlignmentDocument, optional
        ALIGNMENT.json of ``fluxcal inflight fit`` (section 4).  Without it: the nominal attitude.
    instrument : str or path, optional
        Profile name or file; default the ``instrument`` key of RESULT.json (an unknown one is refused),
        ``selene-lmag`` for a RESULT.json that names none.
    alignment_source : {"events", "trend", "joint"}
        The per-event ``series`` (default), the smoothed ``trend`` at the same events, or the joint estimate.

    Returns
    -------
    Calibration

    Raises
    ------
    InputError
        A missing or malformed key, a value outside the profile's physical bounds, a file of another instrument.
    """
    from fluxcal.calibration.documents import (
        AlignmentDocument,
        GroundDocument,
        OffsetsDocument,
        check_instrument,
        read_json,
    )
    from fluxcal.profile import load_profile

    def name(x: Any, default: str) -> str:
        if isinstance(x, (str, os.PathLike)):
            return str(x)
        return str(getattr(x, "source", default)) if not isinstance(x, Mapping) else default

    def read(cls: Any, x: Any, source: str) -> Any:
        """The document, its physical bounds checked first (a path is read once)."""
        if isinstance(x, cls):
            x.check_bounds(profile)
            return x
        if isinstance(x, (str, os.PathLike)):
            return cls.from_json(x, profile)
        return cls.from_checked(_document_data(x, source), source, profile)

    gsrc = name(ground, "RESULT.json")
    graw = read_json(ground) if isinstance(ground, (str, os.PathLike)) else ground  # the one read of RESULT.json
    inst = graw.instrument if isinstance(graw, GroundDocument) else _document_data(graw, gsrc).get("instrument")
    if inst is not None and not isinstance(inst, str):
        raise InputError(gsrc, "key 'instrument'", "a profile name", repr(inst))
    if instrument is None:
        # a document that names an unknown instrument is refused (load_profile's one-line error), never
        # replaced by another; one that names none (another tool's file) is read with the default profile
        try:
            profile = load_profile(inst if inst else "selene-lmag")
        except InputError as exc:
            raise InputError(gsrc, "key 'instrument'", "the name of a known instrument profile", repr(inst),
                             "pass --instrument NAME_OR_PROFILE.toml") from exc
    else:
        profile = load_profile(instrument)
    g = read(GroundDocument, graw, gsrc)
    o = read(OffsetsDocument, offsets, name(offsets, "OFFSETS.json"))
    a = None if alignment is None else read(AlignmentDocument, alignment, name(alignment, "ALIGNMENT.json"))
    for d, x, default in ((g, ground, "RESULT.json"), (o, offsets, "OFFSETS.json"), (a, alignment, "ALIGNMENT.json")):
        if d is not None:
            check_instrument(d, profile.name, name(x, default))
    sources = {"ground": gsrc, "offsets": name(offsets, "OFFSETS.json"),
               "alignment": None if a is None else name(alignment, "ALIGNMENT.json"),
               "alignment_source": alignment_source}
    return from_documents(g, o, a, profile, alignment_source, sources=sources)


def from_results(ground_result: Any, offsets_result: Any, alignment_result: Any = None,
                 profile: Any = "selene-lmag", alignment_source: str = "events",
                 sensitivity_models: Any = None, valid_from: int | str | None = None,
                 valid_to: int | str | None = None) -> Calibration:
    """SELENE's chain from the fit objects in memory — no file written or read.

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
    from fluxcal import __version__
    from fluxcal.calibration.documents import AlignmentDocument, GroundDocument, OffsetsDocument

    prof = _profile(profile)
    if hasattr(ground_result, "ranges") and hasattr(ground_result, "to_dict") and not isinstance(
            ground_result, GroundDocument):
        g: Any = GroundDocument.from_result(ground_result, "in memory")   # a GroundResult in memory
    else:
        g = _document(GroundDocument, ground_result, "in memory")
    o: Any = offsets_result
    if isinstance(o, Mapping) and o and all(isinstance(k, (int, np.integer)) for k in o):
        # dict of RangeOffsets (fluxcal.offsets.campaign.fit_shield_campaign): the document `offset fit` writes
        o = OffsetsDocument.from_results(dict(o), prof, SimpleNamespace(source="in memory"), sensitivity_models,
                                         version=__version__, source="in memory")
    else:
        o = _document(OffsetsDocument, o, "in memory")
    a: Any = alignment_result
    if a is not None and hasattr(a, "event_estimates") and hasattr(a, "parameters"):  # an AlignmentFit in memory
        a = AlignmentDocument.from_fit(a, prof.name, __version__, source="in memory")
    elif a is not None:
        a = _document(AlignmentDocument, a, "in memory")
    for d, kind in ((g, "ground"), (o, "offsets"), (a, "alignment")):
        inst = None if d is None else d.instrument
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
        mx = np.asarray(np.linalg.inv(c_epsilon(a[:3], a[3:])), np.float64)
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
