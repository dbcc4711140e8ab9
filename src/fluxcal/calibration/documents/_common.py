"""What the document modules share: the contract's key names, strict JSON reading, the parsing
helpers that name the file and key of a bad value, the base class of the documents (JSON I/O and
physical bounds), and the documents' time format.

Units and frames as in :mod:`fluxcal.calibration.documents`.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from fluxcal.errors import InputError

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
    """ISO 8601 time string -> int64 UTC ns since 1970 (:func:`fluxcal.io.tt2000.parse_iso`: ``Z`` or no
    offset is UTC, an offset such as ``-05:00`` is converted, a leap second ``23:59:60Z`` is its day's
    last nanosecond; a UTC year outside 1678-2261 refused, never wrapped)."""
    from fluxcal.io.tt2000 import TimeError, parse_iso

    if not isinstance(value, str):
        raise InputError(src, where, "an ISO 8601 UTC time string", repr(value))
    try:
        ns, _ = parse_iso(value)
    except TimeError as exc:
        raise InputError(src, where, exc.expected, repr(value)) from None
    return ns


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


def iso_ms(t: np.datetime64) -> str:
    """ISO 8601 UTC text of a time, to the millisecond, with ``Z`` (the documents' time format)."""
    return str(np.datetime_as_string(np.asarray(t).astype("datetime64[ms]"), unit="ms")) + "Z"


def span_end(time: np.ndarray) -> np.datetime64:
    """End of a data span: the last sample plus the median sampling interval (exclusive ``valid_to``)."""
    if time.shape[0] < 2:
        return time[-1]
    step = np.median(np.diff(time.astype("datetime64[ns]").astype(np.int64)))
    return time[-1] + np.timedelta64(int(step), "ns")
