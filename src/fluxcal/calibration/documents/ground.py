"""RESULT.json of ``fluxcal ground fit`` (contract section 1): :class:`GroundDocument`, :class:`GroundRange`.

The sensitivity that goes with Cε: see :mod:`fluxcal.calibration.documents`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from fluxcal.calibration.documents._common import (
    AXES,
    COIL_ANGLE_KEYS,
    SENSOR_ANGLE_KEYS,
    _copy_json,
    _Document,
    _instrument,
    _is_num,
    _key,
    _num,
    _obj,
    _range_index,
    _ranges_table,
    _ro,
    _vec,
)
from fluxcal.errors import InputError
from fluxcal.io import bounds


# --------------------------------------------------------------------------- RESULT.json
@dataclass(frozen=True, eq=False)
class GroundRange:
    """One range of RESULT.json.

    Attributes
    ----------
    index : int
    sensitivity_fit, sensitivity_fit_sigma : ndarray, shape (3,), nT/digit
        ``sensitivity_nT_per_digit`` / ``sensitivity_sigma``: the per-range joint fit (sigma zeros if absent).
    sensitivity_at_average, sensitivity_at_average_sigma : ndarray, shape (3,), nT/digit, or None
        ``sensitivity_at_average_angles_nT_per_digit`` / ``..._sigma``: refitted at the average angles.
    sensor_angles_deg, sensor_angles_sigma_deg : ndarray, shape (6,), deg, or None
        φx, φy, φz, θx, θy, θz of this range (eq. 3).
    coil_angles_deg, coil_angles_sigma_deg : ndarray, shape (6,), deg, or None
        ϕx, ϕy, ϕz, λx, λy, λz (eq. 4).
    min_correlation : float or None
    used_in_average : bool or None
    covariance_parameters : tuple of str
        Names of the joint fit's covariance (empty when the document has none).
    covariance : ndarray, shape (P, P), or None
        In the document's units (nT/digit for ``A_*``, degrees for angles).
    """

    index: int
    sensitivity_fit: NDArray[np.float64]
    sensitivity_fit_sigma: NDArray[np.float64]
    sensitivity_at_average: NDArray[np.float64] | None = None
    sensitivity_at_average_sigma: NDArray[np.float64] | None = None
    sensor_angles_deg: NDArray[np.float64] | None = None
    sensor_angles_sigma_deg: NDArray[np.float64] | None = None
    coil_angles_deg: NDArray[np.float64] | None = None
    coil_angles_sigma_deg: NDArray[np.float64] | None = None
    min_correlation: float | None = None
    used_in_average: bool | None = None
    covariance_parameters: tuple[str, ...] = ()
    covariance: NDArray[np.float64] | None = None
    _has_at_average_sigma: bool = field(default=False, repr=False)

    @property
    def sensitivity_source(self) -> str:
        """``"at_average_angles"`` or ``"range_fit"``: which value :attr:`sensitivity` is."""
        return "at_average_angles" if self.sensitivity_at_average is not None else "range_fit"

    @property
    def sensitivity(self) -> NDArray[np.float64]:
        """The sensitivity A (nT/digit, shape (3,)) that goes with Cε of the average angles (module docstring)."""
        return self.sensitivity_at_average if self.sensitivity_at_average is not None else self.sensitivity_fit

    @property
    def sensitivity_sigma(self) -> NDArray[np.float64]:
        """One-sigma of :attr:`sensitivity` (nT/digit, shape (3,)).

        The at-average sigma when the at-average value is used and the document gives its sigma, else the
        per-range fit's ``sensitivity_sigma`` (zeros when absent).
        """
        if self.sensitivity_at_average_sigma is not None and self._has_at_average_sigma:
            return self.sensitivity_at_average_sigma
        return self.sensitivity_fit_sigma

    @property
    def sensitivity_covariance(self) -> NDArray[np.float64]:
        """Covariance of :attr:`sensitivity`, shape (3, 3), (nT/digit)².

        ``diag(sensitivity_sigma²)``, with every ``A_i, A_j`` entry of the range's joint-fit ``covariance``
        (parameter names ``A_x`` / ``sensitivity_x`` ..., case-insensitive) put in place where the document
        has one: the rule the telemetry chain has always used for the per-vector sigma.
        """
        cov = np.diag(np.asarray(self.sensitivity_sigma) ** 2)
        if self.covariance is not None:
            idx: dict[int, int] = {}
            for k, n in enumerate(self.covariance_parameters):
                low = n.lower()
                for i, a in enumerate(AXES):
                    if low in (f"a_{a}", f"sensitivity_{a}", f"sensitivity_nt_per_digit_{a}",
                               f"sensitivity_nt_per_digit.{a}"):
                        idx[i] = k
            for i, ki in idx.items():
                for j, kj in idx.items():
                    cov[i, j] = self.covariance[ki, kj]
        cov.setflags(write=False)
        return cov


_SENSITIVITY_KEYS = ("sensitivity_nT_per_digit", "sensitivity_at_average_angles_nT_per_digit")
_ANGLE_KEYS = ("sensor_angles_deg", "coil_angles_deg")


def _bound_range(key: Any, tab: Any, src: str, profile: Any) -> None:
    """The profile's bounds on one range's raw JSON values (the rules of :meth:`GroundDocument.check_raw_bounds`):
    each sensitivity component within a factor 10 of the profile's nominal (absolute limits without one), the
    range's sensor and coil angles within ±10 degrees.  Only numbers are checked (types are the parser's)."""
    if not isinstance(tab, dict):
        return
    try:
        nominal = bounds.range_limits(profile, int(key))["sensitivity_nT_per_digit"]
    except (TypeError, ValueError):
        nominal = None
    for name in _SENSITIVITY_KEYS:
        got = bounds.xyz_values(tab.get(name))
        for i, (k, v) in enumerate(zip(*got, strict=True)) if got else ():
            nom = None if nominal is None or nominal.size != 3 else [nominal[min(i, 2)]]
            bounds.check_gains([v], src, f"key 'ranges.{key}.{name}.{k}'", nom)
    for name in _ANGLE_KEYS:
        bounds.check_each(tab.get(name), src, f"ranges.{key}.{name}", bounds.check_angles)


def _bound_average(avg: Any, src: str) -> None:
    """The bounds on the raw ``average`` object: its sensor and coil angles within ±10 degrees."""
    if isinstance(avg, dict):
        for name in _ANGLE_KEYS:
            bounds.check_each(avg.get(name), src, f"average.{name}", bounds.check_angles)


def _ground_range(r: int, key: str, tab: Any, src: str, profile: Any = None) -> GroundRange:
    """One range parsed; with a ``profile`` its values are bounded here, as they are parsed (one pass)."""
    w = f"ranges.{key}"
    if not isinstance(tab, dict):
        raise InputError(src, _key(w), "an object with the range's results", repr(tab)[:80])
    if profile is not None:
        _bound_range(key, tab, src, profile)
    sens = _vec(tab, "sensitivity_nT_per_digit", AXES, src, w, positive=True)
    assert sens is not None  # required: _vec refused its absence
    if profile is None:  # the instrument-independent limits (with a profile: its nominal, checked above)
        bounds.check_gains(sens, src, _key(f"{w}.sensitivity_nT_per_digit"))
    ssig = _vec(tab, "sensitivity_sigma", AXES, src, w, required=False)
    avg = _vec(tab, "sensitivity_at_average_angles_nT_per_digit", AXES, src, w, positive=True, required=False)
    if avg is not None and profile is None:
        bounds.check_gains(avg, src, _key(f"{w}.sensitivity_at_average_angles_nT_per_digit"))
    asig = _vec(tab, "sensitivity_at_average_angles_sigma", AXES, src, w, required=False) if avg is not None else None
    ang = _vec(tab, "sensor_angles_deg", SENSOR_ANGLE_KEYS, src, w, required=False)
    angs = _vec(tab, "sensor_angles_sigma_deg", SENSOR_ANGLE_KEYS, src, w, required=False)
    coil = _vec(tab, "coil_angles_deg", COIL_ANGLE_KEYS, src, w, required=False)
    coils = _vec(tab, "coil_angles_sigma_deg", COIL_ANGLE_KEYS, src, w, required=False)
    minc = _num(tab, "min_correlation", src, w, required=False) if tab.get("min_correlation") is not None else None
    used = tab.get("used_in_average")
    if used is not None and not isinstance(used, (bool, np.bool_)):
        raise InputError(src, _key(f"{w}.used_in_average"), "true or false", repr(used))
    names: tuple[str, ...] = ()
    cov = None
    c = tab.get("covariance")
    if c is not None:
        cw = f"{w}.covariance"
        if not isinstance(c, dict) or not isinstance(c.get("parameters"), list) or not isinstance(
                c.get("matrix"), list):
            raise InputError(src, _key(cw), "an object with 'parameters' and 'matrix'", repr(c)[:80])
        names = tuple(str(n) for n in c["parameters"])
        try:
            mat = np.array(c["matrix"], dtype=float)
        except (TypeError, ValueError):
            raise InputError(src, _key(f"{cw}.matrix"), "a square numeric matrix", "non-numeric entries") from None
        if mat.shape != (len(names), len(names)) or not np.all(np.isfinite(mat)):
            raise InputError(src, _key(f"{cw}.matrix"), f"a finite {len(names)}x{len(names)} matrix", str(mat.shape))
        cov = _ro(mat)
    return GroundRange(r, sens, ssig if ssig is not None else _ro(np.zeros(3)), avg,
                       asig if asig is not None else (None if avg is None else _ro(np.zeros(3))),
                       ang, angs, coil, coils, minc, None if used is None else bool(used), names, cov,
                       asig is not None)


@dataclass(frozen=True, eq=False)
class GroundDocument(_Document):
    """RESULT.json of ``fluxcal ground fit`` (contract section 1).

    Attributes
    ----------
    ranges : dict of int to GroundRange
        Sorted by range number.
    average_sensor_angles_deg : ndarray, shape (6,), deg
        ``average.sensor_angles_deg`` (φx, φy, φz, θx, θy, θz): the angles of Cε.
    average_sensor_angles_sigma_deg : ndarray, shape (6,), deg, or None
    average_coil_angles_deg : ndarray, shape (6,), deg, or None
    ranges_used : tuple of int
        ``average.ranges_used`` (empty when absent).
    instrument : str or None
    raw : dict
        The whole document.
    source : str
        Where it came from (file name or a label), used in error messages.
    """

    KIND: ClassVar[str] = "RESULT.json"
    ranges: dict[int, GroundRange]
    average_sensor_angles_deg: NDArray[np.float64]
    average_sensor_angles_sigma_deg: NDArray[np.float64] | None
    average_coil_angles_deg: NDArray[np.float64] | None
    ranges_used: tuple[int, ...]
    instrument: str | None
    raw: dict[str, Any] = field(repr=False)
    source: str = "RESULT.json"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None, profile: Any = None) -> GroundDocument:
        """Validate and parse a RESULT.json object, in one pass.

        Required: ``ranges`` (each with a positive ``sensitivity_nT_per_digit``) and
        ``average.sensor_angles_deg``; every other contract key is checked when present.  With a ``profile``
        (:class:`fluxcal.profile.InstrumentProfile`), the instrument's physical bounds
        (:meth:`check_raw_bounds`' rules) are applied to each range and to ``average`` where they are parsed;
        without one, the instrument-independent limits.  The parsed arrays are read-only and owned by the
        document (the model keeps them as they are: :class:`fluxcal.calibration.model.RangeCalibration`).
        """
        src = source or cls.KIND
        if not isinstance(data, Mapping):
            raise InputError(src, None, "a JSON object", type(data).__name__)
        d = dict(data)
        inst = _instrument(d, src)
        ranges: dict[int, GroundRange] = {}
        for key, tab in _ranges_table(d, src, "results").items():
            r = _range_index(key, src)
            ranges[r] = _ground_range(r, key, tab, src, profile)
        if profile is not None:
            _bound_average(d.get("average"), src)
        avg = _obj(d, "average", src, "", "an object with sensor_angles_deg")
        ang = _vec(avg, "sensor_angles_deg", SENSOR_ANGLE_KEYS, src, "average")
        bounds.check_angles(ang, src, _key("average.sensor_angles_deg"))
        asig = _vec(avg, "sensor_angles_sigma_deg", SENSOR_ANGLE_KEYS, src, "average", required=False)
        coil = _vec(avg, "coil_angles_deg", COIL_ANGLE_KEYS, src, "average", required=False)
        used = avg.get("ranges_used") if avg is not None else None
        if used is None:
            used_t: tuple[int, ...] = ()
        elif isinstance(used, list) and all(_is_num(u) and float(u) == int(u) for u in used):
            used_t = tuple(int(u) for u in used)
        else:
            raise InputError(src, _key("average.ranges_used"), "a list of range numbers", repr(used)[:80])
        return cls(dict(sorted(ranges.items())), _ro(ang), asig, coil, used_t, inst, _copy_json(d), src)

    @classmethod
    def from_checked(cls, data: Mapping[str, Any], source: str | None = None, profile: Any = None) -> GroundDocument:
        """:meth:`from_dict` with the bounds of ``profile`` applied as each value is parsed (no second walk)."""
        return cls.from_dict(data, source, profile)

    @classmethod
    def from_result(cls, result: Any, source: str = "RESULT.json") -> GroundDocument:
        """The document of a :class:`fluxcal.ground.GroundResult` in memory (its ``to_dict()``, validated)."""
        return cls.from_dict(result.to_dict(), source)

    # ---------------------------------------------------------------- derived quantities
    def range(self, r: int, purpose: str = "the data use it") -> GroundRange:
        """The result of range ``r``, or the one-line error naming the missing ``ranges.r``."""
        if r not in self.ranges:
            raise InputError(self.source, _key(f"ranges.{r}"), f"the ground result of range {r} ({purpose})",
                             "it is missing")
        return self.ranges[r]

    @classmethod
    def check_raw_bounds(cls, data: Mapping[str, Any], source: str, profile: Any) -> None:
        """Sensitivities (``sensitivity_nT_per_digit`` and ``sensitivity_at_average_angles_nT_per_digit``, per
        component) within a factor 10 of the profile's nominal ones (absolute limits without one); sensor and
        coil angles of each range and of the ``average`` within ±10 degrees.  The same rules as
        :meth:`from_dict` with a profile applies while parsing; this walk serves a document already parsed
        (:meth:`check_bounds`)."""
        ranges = data.get("ranges")
        for r, tab in ranges.items() if isinstance(ranges, dict) else ():
            _bound_range(r, tab, source, profile)
        _bound_average(data.get("average"), source)

    def check_ranges(self, n_ranges: int) -> None:
        """Refuse range numbers outside ``0 .. n_ranges-1`` (the instrument's ranges)."""
        for r in self.ranges:
            if not 0 <= r < n_ranges:
                raise InputError(self.source, _key(f"ranges.{r}"), f"a range number 0-{n_ranges - 1}", repr(str(r)))

    @property
    def sensor_angles_rad(self) -> NDArray[np.float64]:
        """The average sensor angles (φx, φy, φz, θx, θy, θz) in rad, shape (6,): the angles of Cε."""
        return _ro(np.radians(self.average_sensor_angles_deg))

    @property
    def sensor_angles_sigma_deg(self) -> NDArray[np.float64]:
        """One-sigma of the average angles, deg, shape (6,).

        ``average.sensor_angles_sigma_deg`` when given; else propagated from the per-range sigmas of the
        ranges averaged (``average.ranges_used``, all ranges when absent) as the standard error of a mean,
        ``sqrt(Σ σ²) / n``; zeros when no range has sigmas.
        """
        if self.average_sensor_angles_sigma_deg is not None:
            return self.average_sensor_angles_sigma_deg
        used = self.ranges_used or tuple(self.ranges)
        sigs = [self.ranges[r].sensor_angles_sigma_deg for r in used if r in self.ranges]
        sig2 = [s ** 2 for s in sigs if s is not None]
        return _ro(np.sqrt(np.sum(sig2, axis=0)) / len(sig2) if sig2 else np.zeros(6))

    @property
    def sensor_angles_cov(self) -> NDArray[np.float64]:
        """Covariance of :attr:`sensor_angles_rad`, shape (6, 6), rad² (diagonal)."""
        return _ro(np.diag(np.radians(self.sensor_angles_sigma_deg) ** 2))

    @property
    def c_epsilon(self) -> NDArray[np.float64]:
        """Cε of eq. (3) from the average sensor angles, shape (3, 3) (rows: sensor axes in the mirror frame)."""
        from fluxcal.geometry import c_epsilon_from_angles

        return _ro(c_epsilon_from_angles(self.sensor_angles_rad))

    def sensitivity_array(self, n_ranges: int) -> NDArray[np.float64]:
        """:attr:`GroundRange.sensitivity` of every range, shape (n_ranges, 3), NaN where a range is absent."""
        out = np.full((n_ranges, 3), np.nan)
        for r, g in self.ranges.items():
            if r < n_ranges:
                out[r] = g.sensitivity
        return _ro(out)
