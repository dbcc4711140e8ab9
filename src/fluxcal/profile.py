"""Instrument profiles: the per-instrument constants, shipped as TOML data.

A profile is found by built-in name (``selene-lmag``, a file in
``fluxcal/profiles/``) or by a path to a TOML file with the same layout.  Adding an
instrument means adding such a file; no code changes.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.errors import InputError
from fluxcal.io.tomlio import get_key, load_toml

__all__ = [
    "AXES",
    "COIL_ANGLE_KEYS",
    "SENSOR_ANGLE_KEYS",
    "CoilSpec",
    "InstrumentProfile",
    "RangeSpec",
    "builtin_profiles",
    "load_profile",
]

AXES = ("x", "y", "z")
SENSOR_ANGLE_KEYS = ("phi_x", "phi_y", "phi_z", "theta_x", "theta_y", "theta_z")
COIL_ANGLE_KEYS = ("varphi_x", "varphi_y", "varphi_z", "lambda_x", "lambda_y", "lambda_z")


@dataclass(frozen=True)
class RangeSpec:
    """One measurement range.

    Attributes
    ----------
    index : int
        Range number (0 is the most sensitive).
    dynamic_range_nT : float
        The ± span of the range, nT.
    resolution_nT : float
        The printed resolution, nT.
    sensitivity : ndarray, shape (3,), nT/digit
        Nominal sensitivities A (x, y, z).
    sensitivity_sigma : ndarray, shape (3,), nT/digit
    offset_nT : ndarray, shape (3,), nT
        Nominal zero offsets (sensor frame; subtracted: ``A M − B_offset``).
    offset_sigma_nT : ndarray, shape (3,), nT
    """

    index: int
    dynamic_range_nT: float
    resolution_nT: float
    sensitivity: np.ndarray
    sensitivity_sigma: np.ndarray
    offset_nT: np.ndarray
    offset_sigma_nT: np.ndarray


@dataclass(frozen=True)
class CoilSpec:
    """An in-flight calibration coil: its field model (built-in name or path) and current limit (A)."""

    name: str
    model: str
    max_current_A: float


@dataclass(frozen=True)
class InstrumentProfile:
    """All constants of one instrument; see ``fluxcal/profiles/selene-lmag.toml``.

    Attributes
    ----------
    name : str
    adc_bits : int
    sampling_rate_Hz : float
    ranges : dict of int to RangeSpec
    sensor_angles_deg, coil_angles_deg : dict of str to float
        Average ground alignment angles (Tables 3-4 layout), degrees.
    position_m : ndarray, shape (3,), m
        Nominal sensor position in the spacecraft frame.
    attitude_deg : ndarray, shape (3,), deg
        Nominal (α, β, γ) of eq. (12).
    coils : dict of str to CoilSpec
    raw : dict
        The whole parsed file, for sections that a capability reads itself
        (``ground``, ``samc_waveform``, ``map_experiment``, ``temperature``).
    source : str
        Where the profile came from.
    """

    name: str
    adc_bits: int
    sampling_rate_Hz: float
    ranges: dict[int, RangeSpec]
    sensor_angles_deg: dict[str, float]
    coil_angles_deg: dict[str, float]
    position_m: np.ndarray
    attitude_deg: np.ndarray
    coils: dict[str, CoilSpec]
    raw: dict[str, Any] = field(repr=False)
    source: str = ""

    @property
    def digit_min(self) -> int:
        """Smallest ADC value (two's complement), e.g. −32768 for 16 bits."""
        return -(1 << (self.adc_bits - 1))

    @property
    def digit_max(self) -> int:
        """Largest ADC value, e.g. 32767 for 16 bits."""
        return (1 << (self.adc_bits - 1)) - 1

    def section(self, name: str) -> dict[str, Any]:
        """A raw section of the profile file (empty dict if absent)."""
        sec = self.raw.get(name, {})
        return sec if isinstance(sec, dict) else {}

    def coil_model_path(self, coil: str) -> Path | str:
        """The coil model of ``coil``: a built-in name, or a path resolved against the profile file."""
        spec = self.coils[coil]
        p = Path(spec.model)
        if spec.model.endswith(".toml") and not p.is_absolute() and self.source and Path(self.source).is_file():
            return Path(self.source).parent / p
        return spec.model


def builtin_profiles() -> list[str]:
    """Names of the profiles shipped with fluxcal."""
    files = resources.files("fluxcal.profiles")
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def _vec3(tab: dict[str, Any], key: str, src: str, where: str) -> np.ndarray:
    v = get_key(tab, key, src, list, where=f"{where}.{key}")
    if len(v) != 3 or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise InputError(src, f"key {where}.{key!r}", "a list of 3 numbers", repr(v))
    return np.asarray(v, dtype=float)


def load_profile(name_or_path: str | os.PathLike[str] = "selene-lmag") -> InstrumentProfile:
    """Load an instrument profile by built-in name or from a TOML path.

    Raises
    ------
    InputError
        Unknown name, unreadable file, or a missing or malformed key.
    """
    s = str(name_or_path)
    if s in builtin_profiles():
        res = resources.files("fluxcal.profiles").joinpath(f"{s}.toml")
        with resources.as_file(res) as p:
            data = load_toml(p)
        src = s
    else:
        p = Path(s)
        if not p.suffix == ".toml" and not p.exists():
            raise InputError("instrument", None, f"a built-in profile ({', '.join(builtin_profiles())}) "
                             "or a path to a profile TOML file", repr(s))
        data = load_toml(p)
        src = str(p)
    name = get_key(data, "name", src, str)
    bits = get_key(data, "adc_bits", src, int)
    rate = float(get_key(data, "sampling_rate_Hz", src, float))
    ranges_tab = get_key(data, "ranges", src, dict)
    ranges: dict[int, RangeSpec] = {}
    for k, tab in ranges_tab.items():
        try:
            idx = int(k)
        except ValueError:
            raise InputError(src, f"table 'ranges.{k}'", "an integer range number", repr(k)) from None
        w = f"ranges.{k}"
        ranges[idx] = RangeSpec(
            index=idx,
            dynamic_range_nT=float(get_key(tab, "dynamic_range_nT", src, float, where=f"{w}.dynamic_range_nT")),
            resolution_nT=float(get_key(tab, "resolution_nT", src, float, where=f"{w}.resolution_nT")),
            sensitivity=_vec3(tab, "sensitivity_nT_per_digit", src, w),
            sensitivity_sigma=_vec3(tab, "sensitivity_sigma", src, w),
            offset_nT=_vec3(tab, "offset_nT", src, w),
            offset_sigma_nT=_vec3(tab, "offset_sigma_nT", src, w),
        )
    align = get_key(data, "alignment", src, dict)
    sens = get_key(align, "sensor_angles_deg", src, dict, where="alignment.sensor_angles_deg")
    coil = get_key(align, "coil_angles_deg", src, dict, where="alignment.coil_angles_deg")
    for keys, tab, w in ((SENSOR_ANGLE_KEYS, sens, "alignment.sensor_angles_deg"),
                         (COIL_ANGLE_KEYS, coil, "alignment.coil_angles_deg")):
        for key in keys:
            get_key(tab, key, src, float, where=f"{w}.{key}")
    mount = get_key(data, "mounting", src, dict)
    coils: dict[str, CoilSpec] = {}
    for cname, ctab in data.get("coils", {}).items():
        coils[cname] = CoilSpec(cname, str(get_key(ctab, "model", src, str, where=f"coils.{cname}.model")),
                                float(get_key(ctab, "max_current_A", src, float,
                                              where=f"coils.{cname}.max_current_A")))
    return InstrumentProfile(
        name=name, adc_bits=bits, sampling_rate_Hz=rate, ranges=dict(sorted(ranges.items())),
        sensor_angles_deg={k: float(sens[k]) for k in SENSOR_ANGLE_KEYS},
        coil_angles_deg={k: float(coil[k]) for k in COIL_ANGLE_KEYS},
        position_m=_vec3(mount, "position_m", src, "mounting"),
        attitude_deg=_vec3(mount, "attitude_deg", src, "mounting"),
        coils=coils, raw=data, source=src,
    )
