"""Physical bounds on calibration values: refuse the absurd where documents are read.

A calibration value far outside what any fluxgate can have is a corrupt or hostile file,
not a calibration: an offset of 1e300 nT, a sensitivity of 1e-320 nT/digit, an angle of
1e308 degrees. The bounds come from the instrument profile where it has the numbers, and
from instrument-independent limits otherwise:

- **zero offsets** (nT): within the range's dynamic range (``dynamic_range_nT`` of the profile;
  :data:`MAX_FIELD_NT` without one);
- **sensitivities / gains** (nT per digit): within a factor :data:`GAIN_FACTOR` of the profile's
  nominal ``sensitivity_nT_per_digit``; without one, positive and within
  [:data:`MIN_GAIN`, :data:`MAX_GAIN`];
- **small angles** (sensor non-orthogonality, coil and alignment deviations, degrees): within
  ±:data:`MAX_ANGLE_DEG`; attitude (Euler) angles within ±360;
- **temperature slopes** (nT/°C): within ±:data:`MAX_SLOPE_NT_PER_C`; relative gain slopes within
  ±:data:`MAX_GAIN_SLOPE_PER_C` per °C;
- **matrices** (e.g. a sensor matrix ``Mx``): finite, with every element within ±:data:`MAX_MATRIX_ELEMENT`
  times the nominal scale and a determinant away from zero.

Every check raises :class:`~fluxcal.errors.InputError` naming the file and the key.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from fluxcal.errors import InputError

__all__ = ["GAIN_FACTOR", "MAX_ANGLE_DEG", "MAX_FIELD_NT", "check_angles", "check_attitude", "check_document_files",
           "check_documents", "check_gains", "check_matrix", "check_offsets", "check_slopes", "range_limits"]

#: Largest field magnitude a corrupt-free sample can have, nT (docs/errors.md: ±10⁶ nT).
MAX_FIELD_NT = 1.0e6
#: A sensitivity may differ from the profile's nominal by at most this factor (either way).
GAIN_FACTOR = 10.0
MIN_GAIN = 1.0e-9
MAX_GAIN = 1.0e6
#: Largest small angle (non-orthogonality, misalignment), degrees.
MAX_ANGLE_DEG = 10.0
MAX_SLOPE_NT_PER_C = 100.0
MAX_GAIN_SLOPE_PER_C = 0.01
MAX_MATRIX_ELEMENT = 1.0e3


def _values(values: Any) -> np.ndarray:
    return np.atleast_1d(np.asarray(values, dtype=np.float64))


def _first_bad(source: str, where: str, vals: np.ndarray, ok: np.ndarray, expected: str) -> None:
    if not np.all(ok):
        i = int(np.flatnonzero(~ok.ravel())[0])
        raise InputError(source, where, expected, repr(float(vals.ravel()[i])),
                         "the file is corrupt or of another instrument")


def range_limits(profile: Any, range_index: int) -> dict[str, Any]:
    """The profile's numbers for one range: ``dynamic_range_nT`` and ``sensitivity_nT_per_digit`` (or None)."""
    spec = None
    ranges = getattr(profile, "ranges", None)
    if isinstance(ranges, dict):
        spec = ranges.get(range_index, ranges.get(str(range_index)))
    dyn = getattr(spec, "dynamic_range_nT", None) if spec is not None else None
    sens = getattr(spec, "sensitivity_nT_per_digit", None) if spec is not None else None
    if isinstance(spec, dict):
        dyn, sens = spec.get("dynamic_range_nT"), spec.get("sensitivity_nT_per_digit")
    return {"dynamic_range_nT": None if dyn is None else float(dyn),
            "sensitivity_nT_per_digit": None if sens is None else np.asarray(sens, np.float64)}


def check_offsets(values: Any, source: str, where: str, dynamic_range_nT: float | None = None) -> np.ndarray:
    """Zero offsets (nT): finite and within ±dynamic range (or ±:data:`MAX_FIELD_NT`)."""
    v = _values(values)
    lim = float(dynamic_range_nT) if dynamic_range_nT else MAX_FIELD_NT
    _first_bad(source, where, v, np.isfinite(v) & (np.abs(v) <= lim),
               f"an offset within ±{lim:g} nT (the range's dynamic range)")
    return v


def check_gains(values: Any, source: str, where: str, nominal: Sequence[float] | np.ndarray | None = None,
                factor: float = GAIN_FACTOR) -> np.ndarray:
    """Sensitivities (nT/digit): positive, finite, within ``factor`` of ``nominal`` (or absolute limits)."""
    v = _values(values)
    if nominal is not None:
        nom = np.broadcast_to(np.abs(_values(nominal)), v.shape)
        ok = np.isfinite(v) & (v > nom / factor) & (v < nom * factor)
        lo, hi = float(nom.min() / factor), float(nom.max() * factor)
        _first_bad(source, where, v, ok, f"a positive sensitivity within a factor {factor:g} of the nominal "
                                         f"({lo:.3g}..{hi:.3g} nT/digit)")
    else:
        _first_bad(source, where, v, np.isfinite(v) & (v >= MIN_GAIN) & (v <= MAX_GAIN),
                   f"a positive sensitivity in [{MIN_GAIN:g}, {MAX_GAIN:g}]")
    return v


def check_angles(values: Any, source: str, where: str, limit_deg: float = MAX_ANGLE_DEG) -> np.ndarray:
    """Small angles (degrees): finite and within ±``limit_deg``."""
    v = _values(values)
    _first_bad(source, where, v, np.isfinite(v) & (np.abs(v) <= limit_deg),
               f"an angle within ±{limit_deg:g} degrees")
    return v


def check_attitude(values: Any, source: str, where: str) -> np.ndarray:
    """Euler attitude angles (degrees): finite and within ±360."""
    return check_angles(values, source, where, 360.0)


def check_slopes(values: Any, source: str, where: str, relative: bool = False) -> np.ndarray:
    """Temperature slopes: nT/°C within ±:data:`MAX_SLOPE_NT_PER_C`, or relative per °C within ±0.01."""
    v = _values(values)
    lim = MAX_GAIN_SLOPE_PER_C if relative else MAX_SLOPE_NT_PER_C
    unit = "per degree C" if relative else "nT per degree C"
    _first_bad(source, where, v, np.isfinite(v) & (np.abs(v) <= lim), f"a temperature slope within ±{lim:g} {unit}")
    return v


def check_matrix(values: Any, source: str, where: str, scale: float = 1.0) -> np.ndarray:
    """A 3×3 calibration matrix: finite, elements within ±1000·scale, not singular."""
    m = np.asarray(values, dtype=np.float64)
    if m.shape != (3, 3):
        raise InputError(source, where, "a 3x3 matrix", f"shape {m.shape}")
    lim = MAX_MATRIX_ELEMENT * abs(scale)
    _first_bad(source, where, m, np.isfinite(m) & (np.abs(m) <= lim), f"matrix elements within ±{lim:g}")
    det = float(np.linalg.det(m / max(abs(scale), 1e-300)))
    if not math.isfinite(det) or abs(det) < 1e-6:
        raise InputError(source, where, "a non-singular matrix", f"determinant {det:.3g}")
    return m


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _xyz_values(tab: Any) -> tuple[list[str], list[float]] | None:
    if isinstance(tab, dict):
        keys = [k for k, v in tab.items() if _num(v)]
        return keys, [float(tab[k]) if abs(tab[k]) < 1e308 or isinstance(tab[k], float) else math.inf for k in keys]
    if isinstance(tab, list):
        keys = [str(i) for i, v in enumerate(tab) if _num(v)]
        return keys, [float(v) if not isinstance(v, int) or abs(v) < 10 ** 308 else math.inf for v in tab if _num(v)]
    return None


def _each(tab: Any, source: str, where: str, check: Callable[..., Any], *args: Any) -> None:
    got = _xyz_values(tab)
    if not got:
        return
    for k, v in zip(*got, strict=True):
        check([v], source, f"key '{where}.{k}'", *args)


def _profile_for(doc: dict[str, Any], profile: Any) -> Any:
    """The profile whose limits apply to ``doc``: ``profile`` itself, or what the loader ``profile`` gives for
    the instrument ``doc`` names (None: absolute limits only). The profile layer sits above io, so the
    loader is the caller's (e.g. :func:`fluxcal.profile.load_profile`)."""
    if not callable(profile):
        return profile
    try:
        return profile(doc.get("instrument") if isinstance(doc.get("instrument"), str) else "selene-lmag")
    except Exception:  # another instrument's name, or a profile that does not load: absolute limits only
        return None


def check_documents(ground: dict[str, Any] | None = None, offsets: dict[str, Any] | None = None,
                    alignment: dict[str, Any] | None = None, sources: dict[str, str] | None = None,
                    profile: Any = None) -> None:
    """Apply the physical bounds to the contract's RESULT, OFFSETS and ALIGNMENT documents (parsed JSON).

    Only numeric values are checked here (a value of the wrong type is left to the readers' own
    messages). ``sources`` names the files (keys ``ground``, ``offsets``, ``alignment``). ``profile``: the
    instrument profile whose limits apply, or a loader ``name -> profile`` (``fluxcal.profile.load_profile``:
    the profile each document names, ``selene-lmag`` when it names none), or None (absolute limits only).

    Raises
    ------
    InputError
        The first value outside its bounds, naming the file and the key.
    """
    src = {"ground": "RESULT.json", "offsets": "OFFSETS.json", "alignment": "ALIGNMENT.json", **(sources or {})}
    if isinstance(ground, dict):
        prof = _profile_for(ground, profile)
        for r, tab in (ground.get("ranges") or {}).items() if isinstance(ground.get("ranges"), dict) else ():
            if not isinstance(tab, dict):
                continue
            try:
                nominal = range_limits(prof, int(r))["sensitivity_nT_per_digit"] if prof is not None else None
            except (TypeError, ValueError):
                nominal = None
            for key in ("sensitivity_nT_per_digit", "sensitivity_at_average_angles_nT_per_digit"):
                got = _xyz_values(tab.get(key))
                if got:
                    for i, (k, v) in enumerate(zip(*got, strict=True)):
                        nom = None if nominal is None or nominal.size != 3 else [nominal[min(i, 2)]]
                        check_gains([v], src["ground"], f"key 'ranges.{r}.{key}.{k}'", nom)
            for key in ("sensor_angles_deg", "coil_angles_deg"):
                _each(tab.get(key), src["ground"], f"ranges.{r}.{key}", check_angles)
        avg = ground.get("average")
        if isinstance(avg, dict):
            for key in ("sensor_angles_deg", "coil_angles_deg"):
                _each(avg.get(key), src["ground"], f"average.{key}", check_angles)
    if isinstance(offsets, dict):
        prof = _profile_for(offsets, profile)
        for r, tab in (offsets.get("ranges") or {}).items() if isinstance(offsets.get("ranges"), dict) else ():
            if not isinstance(tab, dict):
                continue
            try:
                dyn = range_limits(prof, int(r))["dynamic_range_nT"] if prof is not None else None
            except (TypeError, ValueError):
                dyn = None
            _each(tab.get("offset_nT"), src["offsets"], f"ranges.{r}.offset_nT", check_offsets, dyn)
            _each(tab.get("temperature_slope_nT_per_C"), src["offsets"], f"ranges.{r}.temperature_slope_nT_per_C",
                  check_slopes)
    if isinstance(alignment, dict):
        for key in ("alpha_deg", "beta_deg", "gamma_deg"):
            if _num(alignment.get(key)):
                check_angles([_finite_or_inf(alignment[key])], src["alignment"], f"key '{key}'")
        events = alignment.get("events")
        for i, ev in enumerate(events if isinstance(events, list) else []):
            if isinstance(ev, dict):
                for key in ("alpha_deg", "beta_deg", "gamma_deg"):
                    if _num(ev.get(key)):
                        check_angles([_finite_or_inf(ev[key])], src["alignment"], f"key 'events.{i}.{key}'")


def _finite_or_inf(v: int | float) -> float:
    try:
        return float(v)
    except OverflowError:
        return math.inf


def check_document_files(ground: str | None = None, offsets: str | None = None, alignment: str | None = None,
                         profile: Any = None) -> None:
    """:func:`check_documents` on files (each read with :func:`fluxcal.io.limits.load_json`); None skips."""
    from fluxcal.io.limits import load_json

    docs: dict[str, Any] = {}
    sources: dict[str, str] = {}
    for name, path in (("ground", ground), ("offsets", offsets), ("alignment", alignment)):
        if path is None:
            continue
        from pathlib import Path

        if not Path(path).is_file():
            continue  # the reader says what is wrong with it
        d = load_json(path)
        if isinstance(d, dict):
            docs[name] = d
            sources[name] = str(path)
    check_documents(**docs, sources=sources, profile=profile)
