"""OFFSETS.json of ``offset fit`` / ``offset inflight`` (contract sections 2 and 6): :class:`OffsetsDocument`,
:class:`OffsetRange`, :class:`TemperatureModel`.

Offsets are in the sensor frame, nT, subtracted (``A M − B_offset``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from fluxcal.calibration.documents._common import (
    AXES,
    _bools,
    _copy_json,
    _Document,
    _instrument,
    _key,
    _num,
    _optional_time,
    _range_index,
    _ranges_table,
    _ro,
    _vec,
    iso_ms,
    span_end,
)
from fluxcal.errors import InputError
from fluxcal.io import bounds


# --------------------------------------------------------------------------- OFFSETS.json
@dataclass(frozen=True, eq=False)
class TemperatureModel:
    """The linear temperature model of a range (OFFSETS.json ``temperature_model``).

    ``offset(T) = offset_nT + offset_slope_nT_per_C (T − reference_C)``,
    ``A(T) = A (1 + sensitivity_rel_slope_per_C (T − reference_C))``.
    """

    reference_C: float
    offset_slope_nT_per_C: NDArray[np.float64]
    sensitivity_rel_slope_per_C: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class OffsetRange:
    """One range of OFFSETS.json.

    Attributes
    ----------
    index : int
    offset_nT : ndarray, shape (3,), nT
        Sensor frame, subtracted (``A M − B_offset``); at ``temperature_model.reference_C`` when there is one.
    offset_sigma_nT : ndarray, shape (3,), nT
        Zeros when the document gives none.
    temperature_slope_nT_per_C, temperature_slope_sigma : ndarray, shape (3,), or None
    temperature_dependence_significant : tuple of 3 bool, or None
    temperature_model : TemperatureModel or None
    covariance_nT2 : ndarray, shape (3, 3), nT², or None
        ``offset_covariance_nT2`` (natural-field offsets).
    """

    index: int
    offset_nT: NDArray[np.float64]
    offset_sigma_nT: NDArray[np.float64]
    temperature_slope_nT_per_C: NDArray[np.float64] | None = None
    temperature_slope_sigma: NDArray[np.float64] | None = None
    temperature_dependence_significant: tuple[bool, bool, bool] | None = None
    temperature_model: TemperatureModel | None = None
    covariance_nT2: NDArray[np.float64] | None = None


def _offset_range(r: int, key: str, tab: Any, src: str) -> OffsetRange:
    w = f"ranges.{key}"
    if not isinstance(tab, dict):
        raise InputError(src, _key(w), "an object with offset_nT", repr(tab)[:80])
    off = _vec(tab, "offset_nT", AXES, src, w)
    bounds.check_offsets(off, src, _key(f"{w}.offset_nT"))
    sig = _vec(tab, "offset_sigma_nT", AXES, src, w, required=False)
    slope = _vec(tab, "temperature_slope_nT_per_C", AXES, src, w, required=False)
    if slope is not None:
        bounds.check_slopes(slope, src, _key(f"{w}.temperature_slope_nT_per_C"))
    ssig = _vec(tab, "temperature_slope_sigma", AXES, src, w, required=False)
    signif = _bools(tab, "temperature_dependence_significant", src, w)
    tm = None
    t = tab.get("temperature_model")
    if t is not None:
        tw = f"{w}.temperature_model"
        if not isinstance(t, dict):
            raise InputError(src, _key(tw), "an object with reference_C", repr(t)[:80])
        ref = _num(t, "reference_C", src, tw)
        bounds.check_temperature(ref, src, _key(f"{tw}.reference_C"))
        os_ = _vec(t, "offset_slope_nT_per_C", AXES, src, tw, required=False)
        ss = _vec(t, "sensitivity_rel_slope_per_C", AXES, src, tw, required=False)
        if os_ is not None:
            bounds.check_slopes(os_, src, _key(f"{tw}.offset_slope_nT_per_C"))
        if ss is not None:
            bounds.check_slopes(ss, src, _key(f"{tw}.sensitivity_rel_slope_per_C"), relative=True)
        tm = TemperatureModel(float(ref or 0.0), os_ if os_ is not None else _ro(np.zeros(3)),
                              ss if ss is not None else _ro(np.zeros(3)))
    cov = None
    c = tab.get("offset_covariance_nT2")
    if c is not None:
        try:
            m = np.array(c, dtype=float)
        except (TypeError, ValueError):
            m = np.zeros(0)
        if m.shape != (3, 3) or not np.all(np.isfinite(m)):
            raise InputError(src, _key(f"{w}.offset_covariance_nT2"), "a finite 3x3 matrix", repr(c)[:80])
        cov = _ro(m)
    return OffsetRange(r, _ro(off), _ro(np.abs(sig)) if sig is not None else _ro(np.zeros(3)), slope, ssig, signif, tm,
                       cov)


@dataclass(frozen=True, eq=False)
class OffsetsDocument(_Document):
    """OFFSETS.json of ``fluxcal offset fit`` (section 2) or ``offset inflight`` (section 6).

    Attributes
    ----------
    ranges : dict of int to OffsetRange
    instrument : str or None
    method : str or None
    valid_from_ns, valid_to_ns : int or None
        The validity ``[valid_from, valid_to)`` in int64 ns since 1970 (None: open).
    raw : dict
    source : str
    """

    KIND: ClassVar[str] = "OFFSETS.json"
    ranges: dict[int, OffsetRange]
    instrument: str | None
    method: str | None
    valid_from_ns: int | None
    valid_to_ns: int | None
    raw: dict[str, Any] = field(repr=False)
    source: str = "OFFSETS.json"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> OffsetsDocument:
        """Validate and parse an OFFSETS.json object (``ranges`` with ``offset_nT`` each required)."""
        src = source or cls.KIND
        if not isinstance(data, Mapping):
            raise InputError(src, None, "a JSON object", type(data).__name__)
        d = dict(data)
        inst = _instrument(d, src)
        ranges: dict[int, OffsetRange] = {}
        for key, tab in _ranges_table(d, src, "offsets").items():
            r = _range_index(key, src)
            ranges[r] = _offset_range(r, key, tab, src)
        meth = d.get("method")
        if meth is not None and not isinstance(meth, str):
            raise InputError(src, _key("method"), "a string", repr(meth))
        vf = _optional_time(d, "valid_from", src)
        vt = _optional_time(d, "valid_to", src)
        if vf is not None and vt is not None and vt <= vf:
            raise InputError(src, "keys 'valid_from'/'valid_to'", "valid_to later than valid_from",
                             f"{d.get('valid_from')!r} .. {d.get('valid_to')!r}")
        return cls(dict(sorted(ranges.items())), inst, meth, vf, vt, _copy_json(d), src)

    @classmethod
    def from_results(cls, results: Any, profile: Any, calibration: Any, models: Any = None, version: str = "",
                     source: str = "OFFSETS.json") -> OffsetsDocument:
        """The document of sensor-flip fits in memory (:func:`fluxcal.offsets.campaign.offsets_document`)."""
        from fluxcal.offsets.campaign import offsets_document

        return cls.from_dict(offsets_document(results, profile, calibration, models, version=version), source)

    @classmethod
    def from_inflight(cls, result: Any, data: Any, instrument: str, range_index: int, version: str = "",
                      source: str = "OFFSETS.json") -> OffsetsDocument:
        """The document of in-flight (natural-field) offsets in memory, for one range.

        Parameters
        ----------
        result : fluxcal.natural.davis_smith result
            :func:`fluxcal.natural.davis_smith.estimate_offsets`; offsets in the frame of the input vectors
            (``B_true = B_meas - O``).
        data : object with ``time`` (datetime64, shape (N,)), ``b`` (N, 3) and ``dropped`` (int)
            The samples used (:func:`fluxcal.natural._data.read_natural`); ``valid_from``/``valid_to`` are
            their span, the last sample's interval included.
        instrument : str
            Instrument profile name.
        range_index : int
            The measurement range the offsets are for.
        version : str
            ``fluxcal_version``; the installed version when empty.
        """
        if not version:
            from fluxcal import __version__ as version
        res = result
        xyz = dict(zip(AXES, res.offset_nT.tolist(), strict=True))
        sig = dict(zip(AXES, res.sigma_nT.tolist(), strict=True))
        zeros = dict.fromkeys(AXES, 0.0)
        used = set(res.used)
        doc = {
            "ranges": {str(range_index): {
                "offset_nT": xyz, "offset_sigma_nT": sig,
                "temperature_slope_nT_per_C": dict(zeros), "temperature_slope_sigma": dict(zeros),
                "temperature_dependence_significant": dict.fromkeys(AXES, False),
                "offset_covariance_nT2": res.covariance.tolist(),
            }},
            "method": res.method,
            "intervals_used": res.intervals_used,
            "intervals_total": len(res.intervals),
            "interval_s": res.interval_s,
            "valid_from": iso_ms(data.time[0]),
            "valid_to": iso_ms(span_end(data.time)),
            "validity": "[valid_from, valid_to): the span of the data, the last sample's interval included",
            "instrument": instrument,
            "fluxcal_version": version,
            "frame": "the frame of the input vectors; offset subtracted: B_true = B_meas - O",
            "birge_ratio": res.birge_ratio,
            "status": res.status,
            "message": res.message,
            "samples": int(data.b.shape[0]),
            "samples_dropped": int(data.dropped),
            "intervals": [
                {"start": iso_ms(data.time[0] + np.timedelta64(int(e.start_s * 1e9), "ns")),
                 "samples": e.n, "offset_nT": e.offset_nT.tolist(),
                 "offset_sigma_nT": np.sqrt(np.abs(np.diag(e.covariance))).tolist(),
                 "rotation": e.rotation, "compressibility": e.compressibility,
                 "accepted": e.accepted, "used": i in used, "reason": e.reason}
                for i, e in enumerate(res.intervals)],
        }
        return cls.from_dict(doc, source)

    @property
    def valid_from(self) -> str | None:
        """``valid_from`` as written (ISO 8601), or None."""
        return self.raw.get("valid_from")

    @property
    def valid_to(self) -> str | None:
        """``valid_to`` as written (ISO 8601), or None."""
        return self.raw.get("valid_to")

    @classmethod
    def check_raw_bounds(cls, data: Mapping[str, Any], source: str, profile: Any) -> None:
        """Offsets (per component) within the range's dynamic range of the profile (±1e6 nT without one);
        temperature slopes within ±100 nT/°C."""
        ranges = data.get("ranges")
        for r, tab in ranges.items() if isinstance(ranges, dict) else ():
            if not isinstance(tab, dict):
                continue
            try:
                dyn = bounds.range_limits(profile, int(r))["dynamic_range_nT"]
            except (TypeError, ValueError):
                dyn = None
            bounds.check_each(tab.get("offset_nT"), source, f"ranges.{r}.offset_nT", bounds.check_offsets, dyn)
            bounds.check_each(tab.get("temperature_slope_nT_per_C"), source,
                              f"ranges.{r}.temperature_slope_nT_per_C", bounds.check_slopes)

    def range(self, r: int, purpose: str = "the range in use") -> OffsetRange:
        """The offsets of range ``r``, or the one-line error naming ``ranges.r.offset_nT``."""
        if r not in self.ranges:
            raise InputError(self.source, _key(f"ranges.{r}.offset_nT"), f"offsets x, y, z in nT ({purpose})",
                             "it is missing")
        return self.ranges[r]
