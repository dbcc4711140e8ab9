"""The one reader and writer of fluxcal's JSON documents: RESULT.json, OFFSETS.json, ALIGNMENT.json, SCALAR.json.

Every other module reads and writes these files through the frozen document objects here:

* :class:`GroundDocument` — RESULT.json of ``fluxcal ground fit`` (contract section 1);
* :class:`OffsetsDocument` — OFFSETS.json of ``offset fit`` / ``offset inflight`` (sections 2 and 6);
* :class:`AlignmentDocument` — ALIGNMENT.json of ``inflight fit`` (section 4);
* :class:`ScalarDocument` — SCALAR.json of ``scalar fit`` (section 6).

Each has ``from_dict(data, source)`` / ``from_json(path)`` (strict: a missing or malformed key raises
:class:`~fluxcal.errors.InputError` naming the file, the key, what was expected and what was found) and
``to_dict()`` / ``to_json(path)``.  A document keeps the whole JSON object it was made from in
:attr:`raw` (the contract's keys *and* fluxcal's extra keys, unchanged), so writing a document writes
the same bytes the producers wrote before this module existed; the typed attributes are parsed from it
(numpy arrays are read-only; documents compare by identity, compare ``to_dict()`` for content).

The sensitivity that goes with Cε
---------------------------------
The telemetry chain (contract section 5) builds Cε from the ``average`` sensor angles of RESULT.json,
the paper's practice.  The sensitivity that belongs with that Cε is the one *refitted with the angles
held at the average* (the paper's Table 6 practice; fluxcal's extra key
``sensitivity_at_average_angles_nT_per_digit``); the per-range joint fit's ``sensitivity_nT_per_digit``
belongs with that range's own angles.  :attr:`GroundRange.sensitivity` is therefore the at-average value
when the document has it, else the per-range fit's value (a RESULT.json written by another tool), and
every consumer (the telemetry chain, the offset fits, the natural-field tools) uses that property.

Units: nT, nT/digit, degrees in the files (``*_deg`` attributes), radians where the name says ``_rad``.
Frames: offsets are in the sensor frame, subtracted (``A M − B_offset``); alignment deviations are the
Euler angles (α, β, γ) of eq. (12) added to the profile's nominal attitude (``B_mag = R B_sc``).
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from fluxcal.errors import InputError
from fluxcal.io import bounds

__all__ = [
    "AlignmentDocument",
    "AlignmentEvent",
    "GroundDocument",
    "GroundRange",
    "OffsetRange",
    "OffsetsDocument",
    "ScalarDocument",
    "TemperatureModel",
    "DOCUMENTS",
    "check_instrument",
    "parse_json_text",
    "parse_time",
    "sensitivity_keys",
    "read_json",
]

AXES = ("x", "y", "z")
SENSOR_ANGLE_KEYS = ("phi_x", "phi_y", "phi_z", "theta_x", "theta_y", "theta_z")
COIL_ANGLE_KEYS = ("varphi_x", "varphi_y", "varphi_z", "lambda_x", "lambda_y", "lambda_z")
EULER_KEYS = ("alpha_deg", "beta_deg", "gamma_deg")
POSITION_KEYS = ("dx_m", "dy_m", "dz_m")
SCALAR_KEYS = ("scale_x", "scale_y", "scale_z", "offset_x_nT", "offset_y_nT", "offset_z_nT",
               "nonorth_xy_deg", "nonorth_xz_deg", "nonorth_yz_deg")


# --------------------------------------------------------------------------- generic helpers
def _copy_json(x: Any) -> Any:
    """A deep copy of JSON-like data (dicts, lists, tuples of them, immutable scalars), several times faster
    than :func:`copy.deepcopy` on the event series of a long ALIGNMENT.json; any other value is deep-copied."""
    t = type(x)
    if t is dict:
        return {k: _copy_json(v) for k, v in x.items()}
    if t is list:
        return [_copy_json(v) for v in x]
    if t in (str, int, float, bool) or x is None:
        return x
    return copy.deepcopy(x)


def read_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a JSON object, or raise the contract's one-line :class:`InputError`.

    Goes through :func:`fluxcal.io.limits.load_json` (a regular file only, bounded size and nesting,
    integers too long to be numbers read as floats so that the finite checks refuse them).

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    dict
        The parsed top-level object.
    """
    from fluxcal.io.limits import load_json

    data = load_json(path)
    if not isinstance(data, dict):
        raise InputError(str(path), None, "a JSON object", type(data).__name__)
    return data


def parse_json_text(text: str, source: str) -> dict[str, Any]:
    """Parse JSON text holding one object (e.g. a document kept in the calibration store).

    Raises
    ------
    InputError
        Not JSON (or beyond the limits of :func:`fluxcal.io.limits.parse_json`), or not an object;
        ``source`` names where the text came from.
    """
    from fluxcal.io.limits import parse_json

    data = parse_json(text, source)
    if not isinstance(data, dict):
        raise InputError(source, None, "a JSON object", type(data).__name__)
    return data


def parse_time(value: Any, src: str, where: str | None) -> int:
    """ISO 8601 UTC string (trailing ``Z`` or ``+00:00`` allowed) -> int64 ns since 1970."""
    if not isinstance(value, str):
        raise InputError(src, where, "an ISO 8601 UTC time string", repr(value))
    s = value.strip()
    if s.endswith(("Z", "z")):
        s = s[:-1]
    if s.endswith("+00:00"):
        s = s[:-6]
    try:
        t = np.datetime64(s, "ns")
    except ValueError:
        raise InputError(src, where, "an ISO 8601 UTC time such as 2008-01-01T00:00:00Z", repr(value)) from None
    if np.isnat(t):
        raise InputError(src, where, "an ISO 8601 UTC time", repr(value))
    from fluxcal.io.tables import check_time_span

    check_time_span(s, t, src, where, value)  # numpy wraps years outside 1678-2261 silently
    return int(t.astype(np.int64))


def sensitivity_keys(range_table: Any) -> tuple[str, str]:
    """The keys of the sensitivity (and its sigma) that go with Cε of the average angles, in one RESULT.json range.

    The module's one documented choice (module docstring): ``sensitivity_at_average_angles_nT_per_digit`` when
    the range has it, else ``sensitivity_nT_per_digit``; the sigma key of the same fit when present, else
    ``sensitivity_sigma``.  For code that shows a raw document (summaries) without parsing it.
    """
    tab = range_table if isinstance(range_table, Mapping) else {}
    if isinstance(tab.get("sensitivity_at_average_angles_nT_per_digit"), Mapping):
        sig = "sensitivity_at_average_angles_sigma"
        return ("sensitivity_at_average_angles_nT_per_digit",
                sig if isinstance(tab.get(sig), Mapping) else "sensitivity_sigma")
    return "sensitivity_nT_per_digit", "sensitivity_sigma"


def check_instrument(doc: Any, profile_name: str, source: str | None = None,
                     fix: str = "use the calibration files of this instrument or pass --instrument") -> None:
    """Refuse a document that names another instrument than ``profile_name``.

    A document without an ``instrument`` key is accepted (a file written by another tool).
    """
    inst = getattr(doc, "instrument", None)
    src = str(source or getattr(doc, "source", None) or "document")
    if inst is None:
        return
    if inst != profile_name and Path(inst).stem != profile_name:
        raise InputError(src, "key 'instrument'", f"calibrations of {profile_name!r}", repr(inst), fix)


def _ro(a: Any) -> NDArray[np.float64]:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def _key(where: str) -> str:
    return f"key {where!r}"


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _obj(tab: Any, key: str, src: str, where: str, expected: str, required: bool = True) -> dict[str, Any] | None:
    w = _join(where, key)
    if not isinstance(tab, dict) or key not in tab or tab[key] is None:
        if not required:
            return None
        raise InputError(src, _key(w), expected, "it is missing")
    v = tab[key]
    if not isinstance(v, dict):
        raise InputError(src, _key(w), expected, repr(v)[:80])
    return v


def _num(tab: Any, key: str, src: str, where: str, positive: bool = False, required: bool = True) -> float | None:
    w = _join(where, key)
    if not isinstance(tab, dict) or key not in tab:
        if not required:
            return None
        raise InputError(src, _key(w), "this key to be present", "it is missing")
    v = tab[key]
    if not _is_num(v) or not math.isfinite(float(v)):
        raise InputError(src, _key(w), "a finite number", repr(v))
    if positive and float(v) <= 0:
        raise InputError(src, _key(w), "a positive number", repr(v))
    return float(v)


def _vec(tab: Any, key: str, keys: tuple[str, ...], src: str, where: str, positive: bool = False,
         required: bool = True) -> NDArray[np.float64] | None:
    sub = _obj(tab, key, src, where, f"an object with keys {', '.join(keys)}", required)
    if sub is None:
        return None
    return _ro([_num(sub, k, src, _join(where, key), positive) for k in keys])


def _bools(tab: Any, key: str, src: str, where: str) -> tuple[bool, bool, bool] | None:
    sub = _obj(tab, key, src, where, "an object with booleans x, y, z", required=False)
    if sub is None:
        return None
    out = []
    for a in AXES:
        v = sub.get(a)
        if not isinstance(v, (bool, np.bool_)):
            raise InputError(src, _key(_join(_join(where, key), a)), "true or false", repr(v))
        out.append(bool(v))
    return out[0], out[1], out[2]


def _range_index(key: Any, src: str) -> int:
    try:
        r = int(key)
    except (TypeError, ValueError):
        raise InputError(src, _key(f"ranges.{key}"), "a range number (0, 1, ...)", repr(key)) from None
    if r < 0 or str(r) != str(key).strip():
        raise InputError(src, _key(f"ranges.{key}"), "a range number (0, 1, ...)", repr(key))
    return r


def _ranges_table(data: dict[str, Any], src: str, what: str) -> dict[str, Any]:
    tab = data.get("ranges")
    if not isinstance(tab, dict) or not tab:
        raise InputError(src, _key("ranges"), f"an object of per-range {what}", repr(tab)[:80])
    return tab


def _instrument(data: dict[str, Any], src: str) -> str | None:
    inst = data.get("instrument")
    if inst is not None and not isinstance(inst, str):
        raise InputError(src, _key("instrument"), "a profile name", repr(inst))
    return inst


def _optional_time(data: dict[str, Any], key: str, src: str, where: str = "") -> int | None:
    v = data.get(key)
    return None if v is None else parse_time(v, src, _key(_join(where, key)))


class _Document:
    """Shared I/O of the documents: ``from_json``/``to_json`` around ``from_dict``/``to_dict``."""

    KIND: ClassVar[str] = "document"
    raw: dict[str, Any]
    source: str

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    @classmethod
    def from_json(cls, path: str | os.PathLike[str], profile: Any = None) -> Any:
        """Read and validate the file (one-line :class:`InputError` on any problem); with a ``profile``, its
        values are bounded first (:meth:`check_raw_bounds`).  The file is read once."""
        return cls.from_checked(read_json(path), str(path), profile)

    @classmethod
    def from_checked(cls, data: Mapping[str, Any], source: str | None = None, profile: Any = None) -> Any:
        """:meth:`from_dict` after the physical bounds of ``profile`` (None: no bounds, as ``from_dict``)."""
        if profile is not None:
            cls.check_raw_bounds(data, source or cls.KIND, profile)
        return cls.from_dict(data, source)

    @classmethod
    def check_raw_bounds(cls, data: Mapping[str, Any], source: str, profile: Any) -> None:
        """Refuse a value beyond the physical bounds (:mod:`fluxcal.io.bounds`) of the instrument ``profile``
        (None: the instrument-independent limits), on the document's JSON object before it is parsed: only
        numbers are checked (a value of the wrong type is left to :meth:`from_dict`'s messages).  The
        document kinds without physical bounds check nothing."""
        return None

    def check_bounds(self, profile: Any) -> None:
        """:meth:`check_raw_bounds` on this document's JSON object."""
        type(self).check_raw_bounds(self.raw, self.source, profile)

    def to_dict(self) -> dict[str, Any]:
        """The whole JSON object (contract keys and extras), a deep copy."""
        return _copy_json(self.raw)

    def to_json(self, path: str | os.PathLike[str] | None = None) -> str:
        """JSON text of the document (indented; NaN and inf become ``null``), written atomically to ``path``
        when given (the bytes of :func:`fluxcal.io.write_json`)."""
        import json

        from fluxcal.io.atomic import _jsonable, write_text

        text = json.dumps(_jsonable(self.raw), indent=2, sort_keys=False) + "\n"
        if path is not None:
            write_text(path, text)
        return text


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


def _ground_range(r: int, key: str, tab: Any, src: str) -> GroundRange:
    w = f"ranges.{key}"
    if not isinstance(tab, dict):
        raise InputError(src, _key(w), "an object with the range's results", repr(tab)[:80])
    sens = _vec(tab, "sensitivity_nT_per_digit", AXES, src, w, positive=True)
    assert sens is not None  # required: _vec refused its absence
    bounds.check_gains(sens, src, _key(f"{w}.sensitivity_nT_per_digit"))
    ssig = _vec(tab, "sensitivity_sigma", AXES, src, w, required=False)
    avg = _vec(tab, "sensitivity_at_average_angles_nT_per_digit", AXES, src, w, positive=True, required=False)
    if avg is not None:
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
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> GroundDocument:
        """Validate and parse a RESULT.json object.

        Required: ``ranges`` (each with a positive ``sensitivity_nT_per_digit``) and
        ``average.sensor_angles_deg``; every other contract key is checked when present.
        """
        src = source or cls.KIND
        if not isinstance(data, Mapping):
            raise InputError(src, None, "a JSON object", type(data).__name__)
        d = dict(data)
        inst = _instrument(d, src)
        ranges: dict[int, GroundRange] = {}
        for key, tab in _ranges_table(d, src, "results").items():
            r = _range_index(key, src)
            ranges[r] = _ground_range(r, key, tab, src)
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
        coil angles of each range and of the ``average`` within ±10 degrees."""
        ranges = data.get("ranges")
        for r, tab in ranges.items() if isinstance(ranges, dict) else ():
            if not isinstance(tab, dict):
                continue
            try:
                nominal = bounds.range_limits(profile, int(r))["sensitivity_nT_per_digit"]
            except (TypeError, ValueError):
                nominal = None
            for key in ("sensitivity_nT_per_digit", "sensitivity_at_average_angles_nT_per_digit"):
                got = bounds.xyz_values(tab.get(key))
                for i, (k, v) in enumerate(zip(*got, strict=True)) if got else ():
                    nom = None if nominal is None or nominal.size != 3 else [nominal[min(i, 2)]]
                    bounds.check_gains([v], source, f"key 'ranges.{r}.{key}.{k}'", nom)
            for key in ("sensor_angles_deg", "coil_angles_deg"):
                bounds.check_each(tab.get(key), source, f"ranges.{r}.{key}", bounds.check_angles)
        avg = data.get("average")
        if isinstance(avg, dict):
            for key in ("sensor_angles_deg", "coil_angles_deg"):
                bounds.check_each(avg.get(key), source, f"average.{key}", bounds.check_angles)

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


# --------------------------------------------------------------------------- ALIGNMENT.json
@dataclass(frozen=True, eq=False)
class AlignmentEvent:
    """One entry of ALIGNMENT.json's ``series`` (per-event alignment placed in time).

    Attributes
    ----------
    event : str or None
    time_ns : int or None
        Event time, int64 ns since 1970 (None: the EVENTS.csv had no absolute times).
    deviation_deg, sigma_deg : ndarray, shape (3,), deg
        (α, β, γ) deviations from the nominal attitude and their sigmas (zeros when absent).
    valid_from_ns, valid_to_ns : int or None
    """

    event: str | None
    time_ns: int | None
    deviation_deg: NDArray[np.float64]
    sigma_deg: NDArray[np.float64]
    valid_from_ns: int | None = None
    valid_to_ns: int | None = None


def _euler(tab: Any, src: str, where: str, held: tuple[str, ...] = ()) -> tuple[NDArray[np.float64],
                                                                             NDArray[np.float64]]:
    dev = [0.0 if k in held and k not in tab else _num(tab, k, src, where) for k in EULER_KEYS]
    for k, v in zip(EULER_KEYS, dev, strict=True):
        bounds.check_angles(v, src, _key(_join(where, k)))
    sig = tab.get("sigma") if isinstance(tab, dict) else None
    s = np.zeros(3)
    if sig is not None:
        if not isinstance(sig, dict):
            raise InputError(src, _key(_join(where, "sigma")), "an object of one-sigma values", repr(sig)[:80])
        s = np.array([abs(_num(sig, k, src, _join(where, "sigma")) or 0.0) if k in sig else 0.0 for k in EULER_KEYS])
    return _ro(dev), _ro(s)


def _series_fast(series_raw: list[Any]) -> tuple[AlignmentEvent, ...] | None:
    """ALIGNMENT.json's ``series`` as :meth:`AlignmentDocument.from_dict` parses it entry by entry, in one lean
    pass, or None where an entry needs the full checks (anything refused, and values of unusual types: JSON
    ints, dict subclasses, ``+``/``-`` years), which then name the first problem.

    Accepted here exactly what the full checks accept: objects whose angles (and ``sigma`` entries) are finite
    floats, angles within :data:`fluxcal.io.bounds.MAX_ANGLE_DEG`, times strings that
    :func:`parse_time` takes (the same ``np.datetime64`` parse and year test).
    """
    isfinite, dt64, limit = math.isfinite, np.datetime64, bounds.MAX_ANGLE_DEG
    vals: list[float] = []          # 6 per entry: the angles, then |sigma|
    texts: list[str] = []           # each time string as parsed (stripped, no Z / +00:00)
    parsed: list[np.datetime64] = []
    slots: list[int | None] = []    # 3 per entry: index into parsed, or None
    labels: list[str | None] = []
    for ev in series_raw:
        if type(ev) is not dict:
            return None
        for k in EULER_KEYS:
            v = ev.get(k)
            if type(v) is not float or not isfinite(v) or not abs(v) <= limit:
                return None
            vals.append(v)
        sig = ev.get("sigma")
        if sig is None:
            vals += (0.0, 0.0, 0.0)
        elif type(sig) is dict:
            for k in EULER_KEYS:
                v = sig[k] if k in sig else 0.0
                if type(v) is not float or not isfinite(v):
                    return None
                vals.append(abs(v))
        else:
            return None
        for k in ("time", "valid_from", "valid_to"):
            v = ev.get(k)
            if v is None:
                slots.append(None)
                continue
            if type(v) is not str:
                return None
            t = v.strip()
            if t.endswith(("Z", "z")):
                t = t[:-1]
            if t.endswith("+00:00"):
                t = t[:-6]
            if not t[:4].isdigit():
                return None
            try:
                parsed.append(dt64(t, "ns"))
            except ValueError:
                return None
            texts.append(t)
            slots.append(len(parsed) - 1)
        lab = ev.get("event")
        labels.append(None if lab is None else str(lab))
    ns = np.array(parsed, dtype="datetime64[ns]")
    if np.any(np.isnat(ns)):
        return None
    years = (ns.astype("datetime64[Y]").astype(np.int64) + 1970).tolist()
    if any(int(t[:4]) != y for t, y in zip(texts, years)):   # check_time_span: numpy wraps other years
        return None
    ints = ns.astype(np.int64).tolist()
    table = np.array(vals, dtype=float).reshape(-1, 6)
    table.setflags(write=False)   # read-only views, as _ro gives
    tv = [None if j is None else ints[j] for j in slots]
    return tuple(AlignmentEvent(lab, tv[3 * i], table[i, :3], table[i, 3:], tv[3 * i + 1], tv[3 * i + 2])
                 for i, lab in enumerate(labels))


@dataclass(frozen=True, eq=False)
class AlignmentDocument(_Document):
    """ALIGNMENT.json of ``fluxcal inflight fit`` (contract section 4, plus the series and trend extras).

    Attributes
    ----------
    deviation_deg, sigma_deg : ndarray, shape (3,), deg
        The joint estimate of (α, β, γ) (deviations from the profile's nominal attitude) and one-sigma.
    position_deviation_m : dict of str to float
        The free ones of ``dx_m, dy_m, dz_m``.
    chi2_reduced : float or None
    series : tuple of AlignmentEvent, or None
    instrument : str or None
    raw : dict
    source : str
    """

    KIND: ClassVar[str] = "ALIGNMENT.json"
    deviation_deg: NDArray[np.float64]
    sigma_deg: NDArray[np.float64]
    position_deviation_m: dict[str, float]
    chi2_reduced: float | None
    series: tuple[AlignmentEvent, ...] | None
    instrument: str | None
    raw: dict[str, Any] = field(repr=False)
    source: str = "ALIGNMENT.json"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> AlignmentDocument:
        """Validate and parse an ALIGNMENT.json object.

        Required: ``alpha_deg, beta_deg, gamma_deg`` (the joint estimate), unless a non-empty ``series``
        carries the alignment or the document's ``free`` list says an angle was held at the nominal attitude
        (then its deviation is 0); each series entry needs the three angles, and its ``time`` / ``valid_*``
        must be ISO 8601 when present.
        """
        return cls._parse(data, source, own=False)

    @classmethod
    def _parse(cls, data: Mapping[str, Any], source: str | None, own: bool) -> AlignmentDocument:
        """:meth:`from_dict`'s checks; ``own``: ``data`` is a fresh dict nobody else holds (:meth:`from_fit`),
        kept as ``raw`` without the deep copy that protects a caller's dict."""
        src = source or cls.KIND
        if not isinstance(data, Mapping):
            raise InputError(src, None, "a JSON object", type(data).__name__)
        d = dict(data)
        inst = _instrument(d, src)
        series_raw = d.get("series")
        series = None
        if series_raw is not None:
            if not isinstance(series_raw, list) or not series_raw:
                raise InputError(src, _key("series"), "a non-empty list of events", repr(series_raw)[:60])
            series = _series_fast(series_raw)
            if series is None:   # something to refuse (or an unusual value): the checks one by one name it
                evs = []
                for i, ev in enumerate(series_raw):
                    w = f"series[{i}]"
                    if not isinstance(ev, dict):
                        raise InputError(src, _key(w), "an object", repr(ev)[:60])
                    t = _optional_time(ev, "time", src, w)
                    dev, sig = _euler(ev, src, w)
                    lab = ev.get("event")
                    evs.append(AlignmentEvent(None if lab is None else str(lab), t, dev, sig,
                                              _optional_time(ev, "valid_from", src, w),
                                              _optional_time(ev, "valid_to", src, w)))
                series = tuple(evs)
        free = d.get("free")
        held: tuple[str, ...] = ()
        if isinstance(free, list) and all(isinstance(f, str) for f in free):
            held = tuple(k for k in EULER_KEYS if k not in free)  # angles held at the nominal attitude
        if series is not None and not all(k in d for k in EULER_KEYS):
            dev, sig = _ro(np.zeros(3)), _ro(np.zeros(3))
        else:
            dev, sig = _euler(d, src, "", held)
        pos = {k: float(_num(d, k, src, "") or 0.0) for k in POSITION_KEYS if k in d}
        chi = _num(d, "chi2_reduced", src, "", required=False) if d.get("chi2_reduced") is not None else None
        return cls(dev, sig, pos, chi, series, inst, d if own else _copy_json(d), src)

    @classmethod
    def from_fit(cls, fit: Any, instrument: str, version: str = "", bandwidth_s: float | None = None,
                 source: str = "ALIGNMENT.json") -> AlignmentDocument:
        """The document of an in-flight alignment fit in memory (:func:`fluxcal.inflight.alignment_document`),
        checked as :meth:`from_dict` checks a file (the fresh dict is kept without a copy)."""
        from fluxcal.inflight import alignment_document

        return cls._parse(alignment_document(fit, instrument, version, bandwidth_s=bandwidth_s), source, own=True)

    def to_json(self, path: str | os.PathLike[str] | None = None) -> str:
        """JSON text of the document, the bytes of :meth:`_Document.to_json` (indented; NaN and inf become
        ``null``) by :func:`fluxcal.io.jsontext.dumps_indented`; written atomically to ``path`` when given."""
        from fluxcal.io.jsontext import dumps_indented
        from fluxcal.io.atomic import write_text

        text = dumps_indented(self.raw)
        if path is not None:
            write_text(path, text)
        return text

    @classmethod
    def check_raw_bounds(cls, data: Mapping[str, Any], source: str, profile: Any) -> None:
        """The joint deviations (α, β, γ) and those of each ``events`` entry within ±10 degrees."""
        for key in EULER_KEYS:
            if _is_num(data.get(key)):
                bounds.check_angles([bounds.finite_or_inf(data[key])], source, f"key '{key}'")
        events = data.get("events")
        for i, ev in enumerate(events if isinstance(events, list) else []):
            if isinstance(ev, dict):
                for key in EULER_KEYS:
                    if _is_num(ev.get(key)):
                        bounds.check_angles([bounds.finite_or_inf(ev[key])], source, f"key 'events.{i}.{key}'")

    @property
    def deviation_rad(self) -> NDArray[np.float64]:
        """:attr:`deviation_deg` in rad, shape (3,)."""
        return _ro(np.radians(self.deviation_deg))

    @property
    def sigma_rad(self) -> NDArray[np.float64]:
        """:attr:`sigma_deg` in rad, shape (3,)."""
        return _ro(np.radians(self.sigma_deg))

    @property
    def is_series(self) -> bool:
        """Whether the document carries a series the chain interpolates in time (events with times)."""
        return self.series is not None and any(e.time_ns is not None for e in self.series)

    def select(self, source: str = "events") -> AlignmentDocument:
        """The alignment the telemetry chain interpolates.

        Parameters
        ----------
        source : {"events", "trend", "joint"}
            ``events``: the per-event ``series`` (unchanged); ``trend``: the series entries with their angles
            and sigmas replaced by the smoothed ``trend`` points at the same events (validity kept);
            ``joint``: the joint estimate only (``series`` and ``trend`` dropped).  A series without absolute
            times (EVENTS.csv without ``utc``) cannot be placed in time, so the joint estimate is used.

        Raises
        ------
        InputError
            An unknown ``source``; ``trend`` without one smoothed point per event; a series where some
            events have a time and others not.
        """
        if source not in ("events", "trend", "joint"):
            raise InputError("--alignment-source", None, "one of events, trend, joint", repr(source))
        joint = {k: v for k, v in self.raw.items() if k not in ("series", "trend")}
        if source == "joint" or self.series is None or not self.is_series:
            return AlignmentDocument.from_dict(joint, self.source) if self.series is not None else self
        for i, e in enumerate(self.series):
            if e.time_ns is None:
                raise InputError(self.source, _key(f"series[{i}].time"), "an ISO 8601 UTC time string", "None")
        if source == "events":
            return self
        trend = self.raw.get("trend")
        points = trend.get("points") if isinstance(trend, dict) else None
        series = self.raw["series"]
        if not isinstance(points, list) or len(points) != len(series):
            raise InputError(self.source, _key("trend.points"),
                             "one smoothed point per series entry (--alignment-source trend)", "no matching trend")
        merged = []
        for ev, pt in zip(series, points):
            if not isinstance(pt, dict):
                raise InputError(self.source, _key("trend.points"), "objects", repr(pt)[:60])
            one = dict(ev)
            for k in (*EULER_KEYS, "sigma"):
                if k in pt:
                    one[k] = pt[k]
            merged.append(one)
        return AlignmentDocument.from_dict({**joint, "series": merged}, self.source)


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
        """Validate and parse a SCALAR.json object (the nine ``parameters`` required, scales positive)."""
        src = source or cls.KIND
        if not isinstance(data, Mapping):
            raise InputError(src, None, "a JSON object", type(data).__name__)
        d = dict(data)
        inst = _instrument(d, src)
        tab = _obj(d, "parameters", src, "", "an object with the nine scalar-calibration parameters")
        vals = [_num(tab, k, src, "parameters") for k in SCALAR_KEYS]
        if not all(v is not None and v > 0 for v in vals[:3]):
            raise InputError(src, _key("parameters.scale_*"), "positive scales", vals[:3])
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


def iso_ms(t: np.datetime64) -> str:
    """ISO 8601 UTC text of a time, to the millisecond, with ``Z`` (the documents' time format)."""
    return str(np.datetime_as_string(np.asarray(t).astype("datetime64[ms]"), unit="ms")) + "Z"


def span_end(time: np.ndarray) -> np.datetime64:
    """End of a data span: the last sample plus the median sampling interval (exclusive ``valid_to``)."""
    if time.shape[0] < 2:
        return time[-1]
    step = np.median(np.diff(time.astype("datetime64[ns]").astype(np.int64)))
    return time[-1] + np.timedelta64(int(step), "ns")


#: The document class of each kind (the calibration store's ``kind`` column and file names).
DOCUMENTS: dict[str, type[_Document]] = {"ground": GroundDocument, "offsets": OffsetsDocument,
                                          "alignment": AlignmentDocument, "scalar": ScalarDocument}
