"""SCALAR.json of ``scalar fit`` (contract section 6): :class:`ScalarDocument`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from fluxcal.calibration.documents._common import (
    SCALAR_KEYS,
    _copy_json,
    _Document,
    _instrument,
    _is_num,
    _key,
    _num,
    _obj,
    _ro,
    iso_ms,
    span_end,
)
from fluxcal.errors import InputError
from fluxcal.io import bounds


# --------------------------------------------------------------------------- SCALAR.json
@dataclass(frozen=True, eq=False)
class ScalarDocument(_Document):
    """SCALAR.json of ``fluxcal scalar fit`` (contract section 6).

    Attributes
    ----------
    parameters : ndarray, shape (9,)
        In the order of :data:`SCALAR_KEYS` (scales dimensionless, offsets nT, angles deg).
    sigma : ndarray, shape (9,), or None
        NaN where the document has ``null``.
    condition_number : float or None
    undetermined : tuple of str
    instrument : str or None
    raw : dict
    source : str
    """

    KIND: ClassVar[str] = "SCALAR.json"
    parameters: NDArray[np.float64]
    sigma: NDArray[np.float64] | None
    condition_number: float | None
    undetermined: tuple[str, ...]
    instrument: str | None
    raw: dict[str, Any] = field(repr=False)
    source: str = "SCALAR.json"
    NAMES: ClassVar[tuple[str, ...]] = SCALAR_KEYS

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> ScalarDocument:
        """Validate and parse a SCALAR.json object (the nine ``parameters`` required, scales positive and
        every parameter within the bounds of :meth:`_check_parameters`)."""
        src = source or cls.KIND
        if not isinstance(data, Mapping):
            raise InputError(src, None, "a JSON object", type(data).__name__)
        d = dict(data)
        inst = _instrument(d, src)
        tab = _obj(d, "parameters", src, "", "an object with the nine scalar-calibration parameters")
        vals = [_num(tab, k, src, "parameters") for k in SCALAR_KEYS]
        if not all(v is not None and v > 0 for v in vals[:3]):
            raise InputError(src, _key("parameters.scale_*"), "positive scales", vals[:3])
        cls._check_parameters(vals, src, None)
        sig = None
        s = d.get("sigma")
        if s is not None:
            if not isinstance(s, dict):
                raise InputError(src, _key("sigma"), "an object of one-sigma values", repr(s)[:80])
            sv = []
            for k in SCALAR_KEYS:
                v = s.get(k)
                if v is not None and not _is_num(v):
                    raise InputError(src, _key(f"sigma.{k}"), "a number or null", repr(v))
                sv.append(np.nan if v is None else float(v))
            sig = _ro(sv)
        cond = d.get("condition_number")
        if cond is not None and not _is_num(cond):
            raise InputError(src, _key("condition_number"), "a number", repr(cond))
        und = d.get("undetermined", [])
        if not isinstance(und, list):
            raise InputError(src, _key("undetermined"), "a list of parameter combinations", repr(und)[:80])
        return cls(_ro(vals), sig, None if cond is None else float(cond), tuple(str(u) for u in und), inst,
                   _copy_json(d), src)

    @classmethod
    def _check_parameters(cls, vals: Sequence[float | None], src: str, dynamic_range_nT: float | None) -> None:
        """The physical bounds of the nine parameters (:mod:`fluxcal.io.bounds`): scales within
        ``SCALE_LIMITS`` (0.9..1.1), offsets within ±``dynamic_range_nT`` (the profile's widest range;
        ±``MAX_FIELD_NT`` without one), non-orthogonality angles within ±``MAX_ANGLE_DEG``."""
        for k, v in zip(SCALAR_KEYS, vals, strict=True):
            where = _key(f"parameters.{k}")
            if k.startswith("scale_"):
                bounds.check_scales([v], src, where)
            elif k.startswith("offset_"):
                bounds.check_offsets([v], src, where, dynamic_range_nT)
            else:
                bounds.check_angles([v], src, where)

    @classmethod
    def check_raw_bounds(cls, data: Mapping[str, Any], source: str, profile: Any) -> None:
        """:meth:`from_dict`'s bounds with the offsets within the widest range of ``profile`` (the scalar
        calibration applies to every range); only numbers are checked."""
        tab = data.get("parameters") if isinstance(data, Mapping) else None
        if not isinstance(tab, Mapping):
            return
        ranges = getattr(profile, "ranges", None) or {}
        dyn = max((bounds.range_limits(profile, r)["dynamic_range_nT"] or 0.0 for r in ranges), default=0.0)
        vals = [float(tab[k]) if _is_num(tab.get(k)) else 1.0 if k.startswith("scale_") else 0.0
                for k in SCALAR_KEYS]
        cls._check_parameters(vals, source, dyn or None)

    @classmethod
    def from_result(cls, result: Any, data: Any, instrument: str, version: str = "",
                    source: str = "SCALAR.json") -> ScalarDocument:
        """The SCALAR.json document (contract section 6) of a scalar fit in memory.

        Parameters
        ----------
        result : fluxcal.natural.scalar.ScalarCalibration
            The fit (:func:`fluxcal.natural.fit_scalar`); its :meth:`to_dict` gives the result's keys.
        data : object with ``time`` (datetime64, shape (N,)) and ``dropped`` (int)
            The samples fitted (:func:`fluxcal.natural._data.read_natural`); ``valid_from``/``valid_to``
            are their span, the last sample's interval included.
        instrument : str
            Instrument profile name written to ``instrument``.
        version : str
            ``fluxcal_version``; the installed version when empty.
        """
        if not version:
            from fluxcal import __version__ as version
        res = result
        names = res.parameter_names
        doc = {
            "parameters": dict(zip(names, res.parameters.tolist(), strict=True)),
            "sigma": dict(zip(names, res.sigma.tolist(), strict=True)),
            "condition_number": res.condition_number,
            "undetermined": list(res.undetermined),
            **{k: v for k, v in res.to_dict().items() if k in (
                "determined", "undetermined_combinations", "sigma_method", "sigma_method_detail",
                "residual_autocorrelation_lag1", "tolerance_nT")},
            "residual_std_nT_before": res.residual_std_before,
            "residual_std_nT_after": res.residual_std_after,
            "residual_mean_nT_before": res.residual_mean_before,
            "residual_mean_nT_after": res.residual_mean_after,
            "instrument": instrument,
            "fluxcal_version": version,
            "model": "B = C(nonorth) diag(scale) (reading - offset); rows of C^-1: e_x=(1,0,0), "
                     "e_y=(sin e_xy, cos e_xy, 0), e_z=(sin e_xz, sin e_yz, sqrt(1-sin^2 e_xz-sin^2 e_yz))",
            "combination_units": f"nT-equivalent: offsets in nT, scales and angles (rad) times mean F "
                                 f"{res.f_mean_nT:.1f} nT",
            "combinations": [{"combination": c, "sigma_nT": s, "singular_value": sv}
                             for c, s, sv in zip(res.combinations, res.combination_sigma_nT.tolist(),
                                                 res.singular_values.tolist(), strict=True)],
            "free": list(res.free),
            "held": {n: float(v) for n, v in zip(names, res.parameters.tolist(), strict=True) if n not in res.free},
            "prior": dict(zip(names, res.prior.tolist(), strict=True)),
            "covariance": res.covariance.tolist(),
            "samples": res.n,
            "samples_dropped": int(data.dropped),
            "valid_from": iso_ms(data.time[0]),
            "valid_to": iso_ms(span_end(data.time)),
            "status": res.status,
            "message": res.message,
        }
        return cls.from_dict(doc, source)
