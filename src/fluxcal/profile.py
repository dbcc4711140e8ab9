"""Instrument profiles: the per-instrument constants, shipped as TOML data.

A profile is found by built-in name (``selene-lmag``, ``imap-mag``: files in
``fluxcal/profiles/``) or by a path to a TOML file with the same layout.  Adding an
instrument means adding such a file; no code changes.  An unknown name is refused with the
contract's one-line error; nothing falls back to another instrument.

Required: ``name``, ``adc_bits``, ``sampling_rate_Hz`` and a ``[ranges.N]`` table per range.
Optional, each enabling the capabilities that need it (:attr:`InstrumentProfile.capabilities`;
a command that needs a missing one refuses through :meth:`InstrumentProfile.require`):

* ``[alignment]`` — nominal ground angles of Cε / Cδ (sensor-flip offsets without ``--ground``,
  simulators);
* ``[mounting]`` — nominal position and attitude on the spacecraft (in-flight alignment, the
  spacecraft frame of L1);
* ``[coils.X]`` — in-flight calibration coils (SAM-C style alignment);
* ``[ground]``, ``[samc_waveform]``, ``[map_experiment]``, ``[temperature]`` — experiment designs;
* ``[output]`` — metadata of the L1 files (:class:`OutputMetadata`).
"""

from __future__ import annotations

import copy
import functools
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.errors import InputError
from fluxcal.geometry import c_epsilon_from_angles
from fluxcal.io.tomlio import get_key, load_toml

__all__ = [
    "AXES",
    "CAPABILITIES",
    "COIL_ANGLE_KEYS",
    "SENSOR_ANGLE_KEYS",
    "CoilSpec",
    "InstrumentProfile",
    "OutputMetadata",
    "RangeSpec",
    "builtin_profiles",
    "load_profile",
    "peek_profile",
    "profile_reference",
]

AXES = ("x", "y", "z")
SENSOR_ANGLE_KEYS = ("phi_x", "phi_y", "phi_z", "theta_x", "theta_y", "theta_z")
COIL_ANGLE_KEYS = ("varphi_x", "varphi_y", "varphi_z", "lambda_x", "lambda_y", "lambda_z")

#: Optional profile tables and what needs them (the table name is the capability name).
CAPABILITIES: dict[str, str] = {
    "alignment": "the nominal sensor and coil angles (Cε, Cδ)",
    "mounting": "the nominal position and attitude on the spacecraft",
    "coils": "in-flight calibration coils",
    "ground": "the ground campaign design",
    "samc_waveform": "the calibration-coil waveform",
    "map_experiment": "the coil-map experiment design",
    "temperature": "the thermal environment",
}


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

    @property
    def sensitivity_nT_per_digit(self) -> np.ndarray:
        """:attr:`sensitivity` under the profile file's (and RESULT.json's) key name."""
        return self.sensitivity


@dataclass(frozen=True)
class CoilSpec:
    """An in-flight calibration coil: its field model (built-in name or path) and current limit (A)."""

    name: str
    model: str
    max_current_A: float


_OUTPUT_KEYS = ("source_name", "mission_group", "descriptor", "pi_name", "pi_affiliation", "logical_source",
                "logical_source_description", "text", "instrument_type", "discipline", "data_type", "sensor_frame",
                "acknowledgement")


@dataclass(frozen=True)
class OutputMetadata:
    """The ``[output]`` table: ISTP global attributes of fluxcal's L1 files for this instrument.

    Every attribute has a generic default derived from the profile name, so a profile without an
    ``[output]`` table still writes valid files that name *its* instrument (never another one).

    Attributes
    ----------
    source_name, mission_group, descriptor, pi_name, pi_affiliation : str
        ISTP ``Source_name``, ``Mission_group``, ``Descriptor``, ``PI_name``, ``PI_affiliation``.
    logical_source : str
        ``Logical_source`` of the L1 file (default ``<name with _>_l1``).
    logical_source_description, text, instrument_type, discipline, data_type : str
    sensor_frame : str
        What the ``*_sensor`` columns are (e.g. "orthogonal sensor-mirror frame").
    acknowledgement : str
    """

    source_name: str
    mission_group: str
    descriptor: str
    pi_name: str = "unknown"
    pi_affiliation: str = "unknown"
    logical_source: str = ""
    logical_source_description: str = "calibrated fluxgate magnetometer field"
    text: str = "Calibrated with fluxcal."
    instrument_type: str = "Magnetic Fields (space)"
    discipline: str = "Space Physics>Magnetospheric Science"
    data_type: str = "L1>Level 1 calibrated magnetic field"
    sensor_frame: str = "orthogonal sensor frame"
    acknowledgement: str = ""

    @classmethod
    def default(cls, name: str) -> OutputMetadata:
        """Generic metadata of instrument ``name`` (what a profile without ``[output]`` writes)."""
        mission = name.split("-")[0].upper() or name
        return cls(source_name=mission, mission_group=mission, descriptor=f"{name.upper()}>fluxgate magnetometer",
                   logical_source=f"{name.replace('-', '_')}_l1")

    def to_dict(self) -> dict[str, str]:
        """The attributes by key (the ``meta`` keys of :func:`fluxcal.pipeline.writers.open_writer`)."""
        return {k: getattr(self, k) for k in _OUTPUT_KEYS}


@dataclass(frozen=True)
class InstrumentProfile:
    """All constants of one instrument; see ``fluxcal/profiles/selene-lmag.toml``.

    Attributes
    ----------
    name : str
    adc_bits : int
        ADC width: the digit limits :attr:`digit_min` / :attr:`digit_max` follow from it.
    sampling_rate_Hz : float
    ranges : dict of int to RangeSpec
    sensor_angles_deg, coil_angles_deg : dict of str to float, or None
        Average ground alignment angles (Tables 3-4 layout), degrees; None without ``[alignment]``.
    position_m : ndarray, shape (3,), m, or None
        Nominal sensor position in the spacecraft frame; None without ``[mounting]``.
    attitude_deg : ndarray, shape (3,), deg, or None
        Nominal (α, β, γ) of eq. (12); None without ``[mounting]``.
    coils : dict of str to CoilSpec
        Empty without ``[coils]``.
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
    sensor_angles_deg: dict[str, float] | None
    coil_angles_deg: dict[str, float] | None
    position_m: np.ndarray | None
    attitude_deg: np.ndarray | None
    coils: dict[str, CoilSpec]
    raw: dict[str, Any] = field(repr=False)
    source: str = ""
    output: OutputMetadata | None = None

    @property
    def capabilities(self) -> frozenset[str]:
        """The optional tables this profile has (keys of :data:`CAPABILITIES`)."""
        have = {k for k in CAPABILITIES if isinstance(self.raw.get(k), dict) and self.raw.get(k)}
        if self.coils:
            have.add("coils")
        return frozenset(have)

    def require(self, *capabilities: str, command: str = "this command") -> InstrumentProfile:
        """Refuse, with the contract's one-line error, a command that needs a table the profile lacks.

        Returns the profile itself, so that ``prof = load_profile(x).require("coils", "mounting", ...)`` reads.

        Raises
        ------
        InputError
            Names the profile, the missing table, what it provides and the command.
        """
        for cap in capabilities:
            if cap not in CAPABILITIES:
                raise ValueError(f"unknown capability {cap!r}")
            if cap not in self.capabilities:
                raise InputError(self.source or self.name, f"table [{cap}]",
                                 f"{CAPABILITIES[cap]} ({command} needs them)", "the profile has none",
                                 f"add a [{cap}] table to the profile, or use an instrument that has it")
        return self

    @property
    def sensor_angles_rad(self) -> np.ndarray:
        """The nominal (φx, φy, φz, θx, θy, θz) of ``[alignment]`` in rad, shape (6,) (requires the table)."""
        self.require("alignment", command="the nominal Cε")
        assert self.sensor_angles_deg is not None
        return np.radians([self.sensor_angles_deg[k] for k in SENSOR_ANGLE_KEYS])

    @property
    def coil_angles_rad(self) -> np.ndarray:
        """The nominal (ϕx, ϕy, ϕz, λx, λy, λz) of ``[alignment]`` in rad, shape (6,) (requires the table)."""
        self.require("alignment", command="the nominal Cδ")
        assert self.coil_angles_deg is not None
        return np.radians([self.coil_angles_deg[k] for k in COIL_ANGLE_KEYS])

    @property
    def c_epsilon(self) -> np.ndarray:
        """Nominal Cε of eq. (3) from ``[alignment]``, shape (3, 3) (rows: sensor axes in the mirror frame)."""
        return c_epsilon_from_angles(self.sensor_angles_rad)

    @property
    def sensors(self) -> tuple[str, ...]:
        """Sensor names (``sensors = [...]`` of the file; default: the profile name)."""
        s = self.raw.get("sensors")
        return tuple(str(x) for x in s) if isinstance(s, list) and s else (self.name,)

    @property
    def default_range(self) -> int:
        """``default_range`` of the file, else the lowest range number."""
        r = self.raw.get("default_range")
        return int(r) if isinstance(r, int) and not isinstance(r, bool) else min(self.ranges)

    @property
    def noise_level_nT(self) -> float | None:
        """``noise_level_nT`` (one sigma per component), or None."""
        v = self.raw.get("noise_level_nT")
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None

    @property
    def ground_temperature_C(self) -> float | None:
        """``[ground] temperature_C``: the temperature of the ground calibration (A refers to it), or None."""
        v = self.section("ground").get("temperature_C")
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None

    @property
    def sensitivity_reference_C(self) -> float | None:
        """``[temperature] sensitivity_reference_C``: the reference of the sensitivity sweeps, or None."""
        v = self.section("temperature").get("sensitivity_reference_C")
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None

    @property
    def metadata(self) -> OutputMetadata:
        """The L1 metadata: the ``[output]`` table, or :meth:`OutputMetadata.default` of the name."""
        return self.output if self.output is not None else OutputMetadata.default(self.name)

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


def profile_reference(instrument: str | os.PathLike[str], folder: str | os.PathLike[str]) -> str:
    """How a file written into ``folder`` names the profile ``instrument``, as TOML string content.

    A built-in name as it is; a profile file (a path, relative to the working folder or absolute) by
    its path relative to ``folder``, which the campaign readers resolve against the campaign file.
    """
    s = str(instrument)
    p = Path(s)
    if s in builtin_profiles() or not s.endswith(".toml") or not p.is_file():
        return s
    return Path(os.path.relpath(p.resolve(), Path(folder).resolve())).as_posix()


def builtin_profiles() -> list[str]:
    """Names of the profiles shipped with fluxcal."""
    return list(_builtin_names())


@functools.lru_cache(maxsize=1)
def _builtin_names() -> tuple[str, ...]:
    """The package's profile files, listed once per process (they are package data, fixed while it runs)."""
    files = _PROFILES if _PROFILES.is_dir() else _package_profiles()
    return tuple(sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml")))


#: The folder of the built-in profiles (a plain folder in every install but a zipped one).
_PROFILES = Path(__file__).with_name("profiles")


def _package_profiles() -> Any:
    """The built-in profiles through :mod:`importlib.resources` (a package inside an archive)."""
    from importlib import resources

    return resources.files("fluxcal.profiles")


def _vec3(tab: dict[str, Any], key: str, src: str, where: str, sign: str = "finite") -> np.ndarray:
    """A 3-vector key; ``sign``: ``finite`` (any finite), ``nonnegative`` (sigmas) or ``positive`` (gains)."""
    v = get_key(tab, key, src, list, where=f"{where}.{key}")
    if len(v) != 3 or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise InputError(src, f"key '{where}.{key}'", "a list of 3 numbers", repr(v))
    a = np.asarray(v, dtype=float)
    ok = {"finite": np.isfinite(a), "nonnegative": np.isfinite(a) & (a >= 0), "positive": np.isfinite(a) & (a > 0)}
    if not ok[sign].all():
        raise InputError(src, f"key '{where}.{key}'", f"3 {sign} numbers" if sign != "finite" else "3 finite numbers",
                         repr(v))
    return a


def _number(tab: dict[str, Any], key: str, src: str, where: str, positive: bool = True) -> float:
    """A finite number key (``positive``: > 0), refused in one line otherwise (NaN, inf, a string, a sign)."""
    v = float(get_key(tab, key, src, float, where=where))
    if not np.isfinite(v) or (positive and not v > 0):
        raise InputError(src, f"key {where!r}", "a positive finite number" if positive else "a finite number", repr(v))
    return v


def load_profile(name_or_path: str | os.PathLike[str]) -> InstrumentProfile:
    """Load an instrument profile by built-in name or from a TOML path.

    Raises
    ------
    InputError
        Unknown name (never replaced by another instrument), unreadable file, or a missing or
        malformed key.
    """
    s = str(name_or_path)
    if s in _builtin_names():
        # parsed and checked once per process (a run asks for its instrument's profile several times); each
        # caller gets its own copy, so that no caller's change reaches another
        return copy.deepcopy(_builtin_profile(s))
    p = Path(s)
    if not p.suffix == ".toml" and not p.exists():
        raise InputError("instrument", None, f"a built-in profile ({', '.join(builtin_profiles())}) "
                         "or a path to a profile TOML file", repr(s))
    return _profile_from(load_toml(p), str(p))


def peek_profile(name_or_path: str | os.PathLike[str]) -> InstrumentProfile:
    """The profile of :func:`load_profile`, for a caller that only reads it (its name, ranges, metadata).

    A built-in profile is the process's one parsed copy, not a private copy: the caller must not change
    it (a run asks for its instrument's profile several times; :func:`load_profile`'s deep copy costs
    more than the question).  A profile file is loaded as :func:`load_profile` loads it.
    """
    s = str(name_or_path)
    if s in _builtin_names():
        return _builtin_profile(s)
    return load_profile(s)


@functools.cache
def _builtin_profile(name: str) -> InstrumentProfile:
    """The built-in profile ``name``, parsed and checked (shared: :func:`load_profile` hands out copies)."""
    if _PROFILES.is_dir():
        return _profile_from(load_toml(_PROFILES / f"{name}.toml"), name)
    from importlib import resources

    with resources.as_file(_package_profiles().joinpath(f"{name}.toml")) as p:
        return _profile_from(load_toml(p), name)


def _profile_from(data: dict[str, Any], src: str) -> InstrumentProfile:
    """The profile of the parsed TOML ``data`` (from ``src``: a built-in name or a path), checked key by key."""
    name = get_key(data, "name", src, str)
    if not name.strip() or name != name.strip() or any(c in name for c in "/\\\n\t"):
        raise InputError(src, "key 'name'", "an instrument name (no blanks around it, no slashes)", repr(name))
    bits = get_key(data, "adc_bits", src, int)
    rate = _number(data, "sampling_rate_Hz", src, "sampling_rate_Hz")
    ranges_tab = get_key(data, "ranges", src, dict)
    ranges: dict[int, RangeSpec] = {}
    for k, tab in ranges_tab.items():
        try:
            idx = int(k)
        except ValueError:
            raise InputError(src, f"table 'ranges.{k}'", "an integer range number", repr(k)) from None
        w = f"ranges.{k}"
        if not isinstance(tab, dict):
            raise InputError(src, f"key 'ranges.{k}'", "a table [ranges.N]", type(tab).__name__)
        if idx < 0:
            raise InputError(src, f"table 'ranges.{k}'", "a range number >= 0", repr(k))
        ranges[idx] = RangeSpec(
            index=idx,
            dynamic_range_nT=_number(tab, "dynamic_range_nT", src, f"{w}.dynamic_range_nT"),
            resolution_nT=_number(tab, "resolution_nT", src, f"{w}.resolution_nT"),
            sensitivity=_vec3(tab, "sensitivity_nT_per_digit", src, w, "positive"),
            sensitivity_sigma=_vec3(tab, "sensitivity_sigma", src, w, "nonnegative"),
            offset_nT=_vec3(tab, "offset_nT", src, w),
            offset_sigma_nT=_vec3(tab, "offset_sigma_nT", src, w, "nonnegative"),
        )
    sens = coil = None
    if "alignment" in data:
        align = get_key(data, "alignment", src, dict)
        sens = get_key(align, "sensor_angles_deg", src, dict, where="alignment.sensor_angles_deg")
        coil = get_key(align, "coil_angles_deg", src, dict, where="alignment.coil_angles_deg")
        for keys, tab, w in ((SENSOR_ANGLE_KEYS, sens, "alignment.sensor_angles_deg"),
                             (COIL_ANGLE_KEYS, coil, "alignment.coil_angles_deg")):
            for key in keys:
                ang = float(get_key(tab, key, src, float, where=f"{w}.{key}"))
                if not (np.isfinite(ang) and abs(ang) < 90.0):
                    raise InputError(src, f"key '{w}.{key}'", "a finite angle in degrees between -90 and 90",
                                     repr(ang))
    position = attitude = None
    if "mounting" in data:
        mount = get_key(data, "mounting", src, dict)
        position = _vec3(mount, "position_m", src, "mounting")
        attitude = _vec3(mount, "attitude_deg", src, "mounting")
    output = None
    if "output" in data:
        otab = get_key(data, "output", src, dict)
        unknown = sorted(set(otab) - set(_OUTPUT_KEYS))
        if unknown:
            raise InputError(src, f"table [output] key {unknown[0]!r}", f"one of {', '.join(_OUTPUT_KEYS)}",
                             repr(unknown[0]))
        vals = {k: str(get_key(otab, k, src, str, where=f"output.{k}")) for k in otab}
        output = OutputMetadata(**{**OutputMetadata.default(name).to_dict(), **vals})
    if not 2 <= bits <= 64:
        raise InputError(src, "key 'adc_bits'", "an ADC width in bits between 2 and 64", repr(bits))
    if not ranges:
        raise InputError(src, "table 'ranges'", "at least one [ranges.N] table", "none")
    if "noise_level_nT" in data:
        _number(data, "noise_level_nT", src, "noise_level_nT")
    if "default_range" in data:
        dr = get_key(data, "default_range", src, int)
        if dr not in ranges:
            raise InputError(src, "key 'default_range'", f"one of the profile's ranges {sorted(ranges)}", repr(dr))
    coils: dict[str, CoilSpec] = {}
    for cname, ctab in get_key(data, "coils", src, dict).items() if "coils" in data else ():
        coils[cname] = CoilSpec(cname, str(get_key(ctab, "model", src, str, where=f"coils.{cname}.model")),
                                _number(ctab, "max_current_A", src, f"coils.{cname}.max_current_A"))
    return InstrumentProfile(
        name=name, adc_bits=bits, sampling_rate_Hz=rate, ranges=dict(sorted(ranges.items())),
        sensor_angles_deg=None if sens is None else {k: float(sens[k]) for k in SENSOR_ANGLE_KEYS},
        coil_angles_deg=None if coil is None else {k: float(coil[k]) for k in COIL_ANGLE_KEYS},
        position_m=position, attitude_deg=attitude,
        coils=coils, raw=data, source=src, output=output,
    )
