"""Simulated L0 telemetry from a known true field (all four ranges, range switches, saturation).

The forward model inverts the correction chain of :mod:`fluxcal.pipeline.chain`::

    B_mirror = R(t) B_sc,   u = Cε B_mirror,   M = round((u + O(T)) / A(T))   (clipped to 16 bits)

(the contract's ``A M = Cε K Cδ B + B_offset``).  R and Cε are the simulator's own constructions
(:mod:`fluxcal.simulate._truth`: SciPy's Euler rotations and eq. (3) written out), not the
pipeline's, so a convention error in :mod:`fluxcal.geometry` does not cancel in a round trip.

with an automatic range selection that, like the instrument, reacts one sample late: a
field that grows quickly saturates the ADC for a sample before the range switches up.
The true calibration is returned and can be written as the contract's JSON files, so the
pipeline's output can be compared with the truth.
"""

from __future__ import annotations

import contextlib
import functools
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal import __version__
from fluxcal.calibration.documents import DOCUMENTS
from fluxcal.calibration.model import NEVER, Calibration
from fluxcal.calibration.selene import _sensor_name, alignment_stage, from_parameters
from fluxcal.errors import InputError
from fluxcal.geometry import (
    c_delta,
    c_epsilon,
    coil_interaxis_angles,
    rotation_angles_batch,
    rotation_matrices,
    sensor_interaxis_angles,
)
from fluxcal.io import atomic_write
from fluxcal.io.guard import check_output, publish, register_temporary, temp_stem
from fluxcal.io.tt2000 import datetime64_to_tt2000
from fluxcal.pipeline.writers import append_block, link_blocks
from fluxcal.profile import AXES, COIL_ANGLE_KEYS, SENSOR_ANGLE_KEYS, OutputMetadata, load_profile
from fluxcal.simulate._truth import c_epsilon_truth, rotation_truth

__all__ = ["NEVER", "Alignment", "TelemetrySim", "TelemetryTruth", "calibration_dicts", "digits_from_field",
           "iter_telemetry", "simulate_telemetry", "true_calibration", "write_calibration_files", "write_l0_cdf",
           "write_l0_csv", "write_l0_stream"]


# --------------------------------------------------------------------------- the truth
@dataclass(frozen=True)
class Alignment:
    """The true attitude: the profile's nominal Euler angles plus deviations, maybe a time series.

    ``R(t) = R(α₀ + Δα(t), β₀ + Δβ(t), γ₀ + Δγ(t))`` of eq. (12) maps the spacecraft frame into the
    sensor-mirror frame (``b_mirror = R b_sc``); between keys the rotations are slerped (SciPy's
    :class:`~scipy.spatial.transform.Slerp`, independent of the pipeline's own slerp); before the first
    and after the last key the nearest key holds.

    Attributes
    ----------
    nominal_rad : ndarray, shape (3,), rad
        The profile's nominal (α₀, β₀, γ₀).
    times_ns : ndarray, shape (K,), int64 ns since 1970
        Key times (K = 1: one alignment, its time unused).
    deviation_rad, sigma_rad : ndarray, shape (K, 3), rad
    valid_from_ns, valid_to_ns : ndarray, shape (K,), int64
        Validity of each key (open bounds: :data:`NEVER`).
    restricted : bool
        Whether the keys' validity is enforced (samples outside every interval are flagged).
    """

    nominal_rad: np.ndarray
    times_ns: np.ndarray
    deviation_rad: np.ndarray
    sigma_rad: np.ndarray
    valid_from_ns: np.ndarray
    valid_to_ns: np.ndarray
    restricted: bool = False

    @classmethod
    def nominal(cls, nominal_rad: np.ndarray) -> Alignment:
        """The nominal attitude alone, with zero deviation and sigma."""
        return cls(np.asarray(nominal_rad, float), np.zeros(1, np.int64), np.zeros((1, 3)), np.zeros((1, 3)),
                   np.array([NEVER[0]]), np.array([NEVER[1]]), False)

    @property
    def is_constant(self) -> bool:
        return self.times_ns.size == 1

    def angles_at(self, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Total Euler angles (nominal + deviation, rad, shape (N, 3)) of the slerped rotation at ``t_ns``
        and the deviation sigmas (rad, (N, 3), linear in time between keys)."""
        t = np.asarray(t_ns, dtype=np.int64)
        total = self.nominal_rad[None, :] + self.deviation_rad
        if self.is_constant:
            return np.broadcast_to(total[0], (t.size, 3)).copy(), np.broadcast_to(self.sigma_rad[0], (t.size, 3)).copy()
        from scipy.spatial.transform import Rotation, Slerp

        rots = Rotation.from_matrix(rotation_matrices(total))
        t0 = self.times_ns[0]
        key = (self.times_ns - t0).astype(np.float64)
        tq = np.clip((t - t0).astype(np.float64), key[0], key[-1])
        mats = Slerp(key, rots)(tq).as_matrix()
        angles = rotation_angles_batch(mats)
        sig = np.stack([np.interp(tq, key, self.sigma_rad[:, k]) for k in range(3)], axis=-1)
        return angles, sig


@dataclass(frozen=True)
class TelemetryTruth:
    """The physical parameters a simulation was made with, and (:attr:`model`) their calibration.

    The simulators' forward model (:func:`digits_from_field`) uses the parameters with its own
    constructions of R and Cε (:mod:`fluxcal.simulate._truth`); the pipeline gets :attr:`model`, the
    :class:`~fluxcal.calibration.model.Calibration` the same numbers give
    (:func:`fluxcal.calibration.selene.from_parameters`), or the contract's files
    (:func:`write_calibration_files`).

    Attributes
    ----------
    instrument : str
    sensitivity : ndarray, shape (R, 3), nT/digit
        ``A`` per range (NaN: a range without a calibration).
    sensitivity_cov : ndarray, shape (R, 3, 3), (nT/digit)²
    offset, offset_sigma : ndarray, shape (R, 3), nT
        Zero offsets ``B_offset`` (sensor axes, subtracted: ``A M − B_offset``) at the reference temperature.
    temperature_reference_C : ndarray, shape (R,), °C
        NaN: no temperature model.
    offset_slope : ndarray, shape (R, 3), nT/°C
    sensitivity_rel_slope : ndarray, shape (R, 3), 1/°C
    sensor_angles_rad : ndarray, shape (6,), rad
        (φx, φy, φz, θx, θy, θz) of Cε (eq. 3).
    sensor_angles_cov : ndarray, shape (6, 6), rad²
    alignment : Alignment
    valid_from_ns, valid_to_ns : int
        Validity (int64 ns since 1970; open: :data:`NEVER`).
    provenance : dict
    adc_bits : int
    noise_level_nT : float
    has_rotation : bool
        False: no spacecraft frame (the model has no rotation stage).
    sensor : str
        Sensor name (empty: the profile's).
    """

    instrument: str
    sensitivity: np.ndarray
    sensitivity_cov: np.ndarray
    offset: np.ndarray
    offset_sigma: np.ndarray
    temperature_reference_C: np.ndarray
    offset_slope: np.ndarray
    sensitivity_rel_slope: np.ndarray
    sensor_angles_rad: np.ndarray
    sensor_angles_cov: np.ndarray
    alignment: Alignment
    valid_from_ns: int = NEVER[0]
    valid_to_ns: int = NEVER[1]
    provenance: dict[str, Any] = field(default_factory=dict)
    adc_bits: int = 16
    noise_level_nT: float = 0.0
    has_rotation: bool = True
    sensor: str = ""

    @property
    def n_ranges(self) -> int:
        return int(self.sensitivity.shape[0])

    @property
    def c_eps(self) -> np.ndarray:
        """Cε of eq. (3) by :func:`fluxcal.geometry.c_epsilon` (the pipeline's construction), shape (3, 3)."""
        a = self.sensor_angles_rad
        return c_epsilon(a[:3], a[3:])

    def covers(self, t_ns: np.ndarray) -> np.ndarray:
        """Whether each time lies in ``[valid_from, valid_to)``."""
        t = np.asarray(t_ns, np.int64)
        return (t >= self.valid_from_ns) & (t < self.valid_to_ns)

    @functools.cached_property
    def model(self) -> Calibration:
        """The truth as the calibration model (what the pipeline should apply to reproduce the true field)."""
        sensor = self.sensor
        if not sensor:
            try:
                sensor = _sensor_name(load_profile(self.instrument))
            except InputError:
                sensor = self.instrument
        al = self.alignment
        stage = None
        if self.has_rotation:
            stage = alignment_stage(al.nominal_rad, al.deviation_rad, al.sigma_rad, al.times_ns, al.valid_from_ns,
                                    al.valid_to_ns, al.restricted)
        return from_parameters(self.instrument, sensor, self.sensitivity, self.sensitivity_cov, self.offset,
                               self.offset_sigma, self.temperature_reference_C, self.offset_slope,
                               self.sensitivity_rel_slope, self.sensor_angles_rad, self.sensor_angles_cov, stage,
                               int(self.valid_from_ns), int(self.valid_to_ns), self.provenance, self.adc_bits,
                               self.noise_level_nT)


@dataclass(frozen=True)
class TelemetrySim:
    """Simulated L0 and its truth.

    Attributes
    ----------
    time_ns : (N,) int64 UTC ns; range : (N,) int64; digits : (N, 3) int64; temperature_C : (N,)
    b_sc : (N, 3) nT, true spacecraft-frame field; b_mirror : (N, 3) nT, true sensor-mirror field
    saturated : (N,) bool, samples with a component clipped at the ADC limits
    calibration : TelemetryTruth, the truth used
    """

    time_ns: np.ndarray
    range: np.ndarray
    digits: np.ndarray
    temperature_C: np.ndarray
    b_sc: np.ndarray
    b_mirror: np.ndarray
    saturated: np.ndarray
    calibration: TelemetryTruth


def true_calibration(instrument: str = "selene-lmag", alignment_deg: tuple[float, float, float] = (0.05, -0.08, 0.12),
                     temperature_model: bool = True, rng: np.random.Generator | None = None) -> TelemetryTruth:
    """A calibration truth from the profile (Tables 3, 6, 7), a small alignment deviation and
    a temperature model (offset slope 0.01 nT/°C, relative sensitivity slope 2e-5 /°C, about the
    profile's sensitivity reference temperature, else its ground-calibration temperature)."""
    prof = load_profile(instrument).require("alignment", "mounting", command="the simulated telemetry truth")
    nr = max(prof.ranges) + 1
    sens = np.array([prof.ranges[r].sensitivity for r in range(nr)])
    ssig = np.array([prof.ranges[r].sensitivity_sigma for r in range(nr)])
    off = np.array([prof.ranges[r].offset_nT for r in range(nr)])
    osig = np.array([prof.ranges[r].offset_sigma_nT for r in range(nr)])
    ang = prof.sensor_angles_rad
    ref = prof.sensitivity_reference_C if prof.sensitivity_reference_C is not None else prof.ground_temperature_C
    if temperature_model and ref is None:
        raise InputError(prof.source, "key 'temperature.sensitivity_reference_C'",
                         "a reference temperature for the simulated temperature model", "it is missing")
    tref = np.full(nr, ref if temperature_model else np.nan)
    oslope = np.full((nr, 3), 0.01 if temperature_model else 0.0)
    sslope = np.full((nr, 3), 2e-5 if temperature_model else 0.0)
    al = Alignment(np.radians(prof.attitude_deg), np.zeros(1, np.int64), np.radians([alignment_deg]),
                   np.radians([[0.069, 0.18, 0.10]]), np.array([NEVER[0]]), np.array([NEVER[1]]), False)
    acov = np.diag(np.radians(np.full(6, 0.01)) ** 2)
    scov = np.stack([np.diag(s ** 2) for s in ssig])
    return TelemetryTruth(prof.name, sens, scov, off, osig, tref, oslope, sslope, ang, acov, al,
                          provenance={"label": "simulated truth"})


def digits_from_field(b_sc: np.ndarray, range_index: np.ndarray, temp: np.ndarray, cal: TelemetryTruth,
                      t_ns: np.ndarray | None = None, digit_min: int | None = None,
                      digit_max: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Forward model: true spacecraft-frame field -> (digits (N, 3) int64, saturated (N,) bool).

    The exact inverse of the correction chain up to the rounding to integers and clipping at the
    ADC limits (default: those of the calibration's instrument profile, ``adc_bits``).
    """
    if digit_min is None or digit_max is None:
        prof = load_profile(cal.instrument)
        digit_min = prof.digit_min if digit_min is None else digit_min
        digit_max = prof.digit_max if digit_max is None else digit_max
    b_sc = np.asarray(b_sc, float)
    n = b_sc.shape[0]
    if cal.alignment.is_constant:
        rot = rotation_truth(cal.alignment.nominal_rad + cal.alignment.deviation_rad[0])
        bm = b_sc @ rot.T
    else:
        ang, _ = cal.alignment.angles_at(np.zeros(n, np.int64) if t_ns is None else t_ns)
        bm = np.einsum("nij,nj->ni", rotation_truth(ang), b_sc)
    u = bm @ c_epsilon_truth(cal.sensor_angles_rad).T   # eq. (3) written out, not the pipeline's Cε
    r = np.asarray(range_index, np.int64)
    has_t = np.isfinite(cal.temperature_reference_C[r])
    dt = np.where(has_t, temp - np.nan_to_num(cal.temperature_reference_C[r]), 0.0)[:, None]
    a = cal.sensitivity[r] * (1 + cal.sensitivity_rel_slope[r] * dt)
    o = cal.offset[r] + cal.offset_slope[r] * dt
    m = np.round((u + o) / a)
    sat = ((m <= digit_min) | (m >= digit_max)).any(axis=1)
    return np.clip(m, digit_min, digit_max).astype(np.int64), sat


def _autorange(u_abs_max_digits: np.ndarray, limit: float) -> np.ndarray:
    """Most sensitive range whose reading stays under ``limit`` digits; shape (N, R) -> (N,)."""
    ok = u_abs_max_digits < limit
    ok[:, -1] = True
    return np.argmax(ok, axis=1)


def simulate_telemetry(n: int = 4096, seed: int = 0, rate_Hz: float | None = None, start: str = "2008-01-01T00:00:00",
                       cal: TelemetryTruth | None = None, noise_nT: float = 0.0, saturation_spikes: int = 3,
                       instrument: str = "selene-lmag") -> TelemetrySim:
    """Simulate L0 telemetry whose field sweeps 5 nT -> 50000 nT -> 5 nT (log-scale) so that all
    four ranges are used, with range switches, a one-sample range-selection lag (saturation
    on fast rises) and ``saturation_spikes`` short spikes beyond the current range.

    Parameters
    ----------
    n : int
        Number of samples (at least 64).
    seed : int
        Seed of the numpy Generator (noise, directions, spikes).
    rate_Hz : float, optional
        Sampling rate (default: the profile's ``sampling_rate_Hz``).
    noise_nT : float
        Gaussian noise added to the true sensor-frame field (1 sigma, per axis).
    """
    prof = load_profile(instrument if cal is None else cal.instrument)
    rate_Hz = prof.sampling_rate_Hz if rate_Hz is None else rate_Hz
    if n < 64:
        from fluxcal.errors import InputError

        raise InputError("--samples", None, "at least 64 samples", str(n))
    g = np.random.default_rng(seed)
    cal = cal or true_calibration(instrument)
    dt_ns = round(1e9 / rate_Hz)
    t0 = int(np.datetime64(start, "ns").astype(np.int64))
    t = t0 + np.arange(n, dtype=np.int64) * dt_ns
    x = np.linspace(0.0, 1.0, n)
    amp = 10 ** (0.7 + 4.0 * (1 - np.abs(2 * x - 1)) ** 1.5)  # 5 nT .. 50 000 nT .. 5 nT
    phase = 2 * np.pi * (3 * x + g.uniform())
    tilt = 0.6 * np.sin(2 * np.pi * 2 * x + g.uniform(0, 6.3))
    direction = np.stack([np.cos(tilt) * np.cos(phase), np.cos(tilt) * np.sin(phase), np.sin(tilt)], axis=1)
    b_sc = amp[:, None] * direction
    temp = 0.0 + 30.0 * np.sin(2 * np.pi * x + g.uniform(0, 6.3))
    # the range each sample needs, selected one sample late
    rot = rotation_truth(cal.alignment.nominal_rad + cal.alignment.deviation_rad[0])
    u = np.abs((b_sc @ rot.T) @ c_epsilon_truth(cal.sensor_angles_rad).T)
    need = _autorange(u.max(axis=1)[:, None] / cal.sensitivity.min(axis=1)[None, :], 0.9 * prof.digit_max)
    range_index = np.concatenate([[need[0]], need[:-1]])
    spikes = g.choice(np.arange(8, n - 8), size=saturation_spikes, replace=False) if saturation_spikes else []
    for s in spikes:  # a short burst beyond the range in use (e.g. a thruster firing)
        scale = 1.5 * prof.digit_max * cal.sensitivity[range_index[s]].max() / max(np.abs(b_sc[s]).max(), 1e-9)
        b_sc[s:s + 2] *= scale
    if noise_nT:
        b_sc = b_sc + g.normal(0.0, noise_nT, b_sc.shape)
    digits, sat = digits_from_field(b_sc, range_index, temp, cal, t)
    bm = b_sc @ rot.T
    return TelemetrySim(t, range_index.astype(np.int64), digits, temp, b_sc, bm, sat, cal)


# --------------------------------------------------------------------------- files
def write_l0_csv(path: str | os.PathLike[str], sim: TelemetrySim, temperature: bool = True) -> Path:
    """Write the simulated L0 as the contract's CSV (``time, range, mx, my, mz[, temperature_C]``)."""
    t = np.char.add(np.datetime_as_string(sim.time_ns.astype("datetime64[ns]"), unit="ns"), "Z")
    cols = [t, sim.range.astype(str), *(sim.digits[:, j].astype(str) for j in range(3))]
    header = "time,range,mx,my,mz"
    if temperature:
        cols.append(np.char.mod("%.3f", sim.temperature_C))
        header += ",temperature_C"
    lines = cols[0].astype(object)
    for c in cols[1:]:
        lines = lines + "," + c.astype(object)
    with atomic_write(path) as fh:
        fh.write(header + "\n")
        fh.write("\n".join(lines.tolist()) + "\n")
    return Path(path)


def write_l0_cdf(path: str | os.PathLike[str], sim: TelemetrySim | None = None, *, time_ns=None, range_index=None,
                 digits=None, temperature_C=None, instrument: str | None = None) -> Path:
    """Write L0 as an ISTP CDF: ``Epoch`` (TT2000), ``digits`` (N, 3) INT4 with labels, ``range``
    (INT1), ``temperature_C`` (DOUBLE).  Either a :class:`TelemetrySim` or the arrays.

    Global attributes and digit limits come from the profile of ``instrument`` (default: the
    simulation's instrument; arrays without an instrument: generic metadata, 32-bit limits)."""
    import cdflib


    if sim is not None:
        time_ns, range_index, digits, temperature_C = sim.time_ns, sim.range, sim.digits, sim.temperature_C

    p = check_output(path)  # fluxcal.io.guard: never an input, a device node, or an unasked overwrite
    tmp = p.with_name(f".{temp_stem(p.name)}.{os.getpid()}.part.cdf")
    register_temporary(tmp)
    tt = datetime64_to_tt2000(np.asarray(time_ns, np.int64).astype("datetime64[ns]"))
    try:
        cdf = cdflib.cdfwrite.CDF(str(tmp), cdf_spec={"Majority": "Row_major", "Compressed": False}, delete=True)
        try:
            data = {"Epoch": tt, "digits": np.asarray(digits).astype(np.int32),
                    "range": np.asarray(range_index).astype(np.int8),
                    "temperature_C": None if temperature_C is None else np.asarray(temperature_C, np.float64)}
            _l0_cdf_header(cdf, p, int(tt.min()), int(tt.max()), data, temperature_C is not None,
                           instrument or (sim.calibration.instrument if sim is not None else None))
        finally:
            cdf.close()
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            from fluxcal.errors import InputError

            raise InputError(str(p), None, "room to write the output", f"{exc.strerror or exc}",
                             "free disk space or choose another --out") from None
        raise
    publish(tmp, p)  # now, or with the command's other outputs (fluxcal.io.guard)
    return p


def _l0_cdf_header(cdf: Any, p: Path, tmin: int, tmax: int, data: dict[str, Any] | None, temperature: bool,
                   instrument: str | None = None) -> None:
    """Global attributes and variables of the L0 CDF; with ``data`` (arrays by name) their records too.

    The attributes and the digit limits are those of the ``instrument``'s profile (``[output]``,
    ``adc_bits``); without an instrument, generic ones."""
    import cdflib


    prof = load_profile(instrument) if instrument is not None else None
    name = prof.name if prof is not None else "unknown"
    om = prof.metadata if prof is not None else OutputMetadata.default(name)
    dmin, dmax = (prof.digit_min, prof.digit_max) if prof is not None else (-(2 ** 31) + 1, 2 ** 31 - 1)
    C = cdflib.cdfwrite.CDF
    d = data or {}
    g = {"Project": "ISTP>International Solar-Terrestrial Physics", "Source_name": f"{om.mission_group}>simulated",
         "Discipline": om.discipline, "Data_type": "L0>raw telemetry",
         "Descriptor": f"{name.split('-', 1)[-1].upper()}>fluxgate magnetometer", "Data_version": "1",
         "Logical_file_id": p.stem, "Logical_source": f"{name.replace('-', '_')}_l0",
         "Logical_source_description": "raw fluxgate digits",
         "PI_name": om.pi_name, "PI_affiliation": om.pi_affiliation, "TEXT": "simulated by fluxcal",
         "Instrument_type": om.instrument_type, "Mission_group": om.mission_group,
         "Generated_by": f"fluxcal {__version__}"}
    cdf.write_globalattrs({k: {0: v} for k, v in g.items()})

    def spec(name, dtype, dims=None, ne=1, rv=True):
        return {"Variable": name, "Var_Type": "zVariable", "Data_Type": dtype, "Num_Elements": ne,
                "Rec_Vary": rv, "Dim_Sizes": dims or [], "Compress": 0}

    cdf.write_var(spec("Epoch", C.CDF_TIME_TT2000),
                  {"FIELDNAM": "Epoch", "CATDESC": "sample time", "VAR_TYPE": "support_data", "UNITS": "ns",
                   "FILLVAL": [np.int64(-9223372036854775808), "CDF_TIME_TT2000"],
                   "VALIDMIN": [np.int64(tmin), "CDF_TIME_TT2000"],
                   "VALIDMAX": [np.int64(tmax), "CDF_TIME_TT2000"], "MONOTON": "INCREASE"}, d.get("Epoch"))
    cdf.write_var(spec("digits", C.CDF_INT4, [3]),
                  {"FIELDNAM": "digits", "CATDESC": "raw ADC readings mx, my, mz", "VAR_TYPE": "data",
                   "DEPEND_0": "Epoch", "LABL_PTR_1": "digits_labl", "UNITS": "digit",
                   "FILLVAL": [np.int32(-2147483648), "CDF_INT4"], "VALIDMIN": [np.int32(dmin), "CDF_INT4"],
                   "VALIDMAX": [np.int32(dmax), "CDF_INT4"], "FORMAT": "I6", "DISPLAY_TYPE": "time_series",
                   "COORDINATE_SYSTEM": "SENSOR"}, d.get("digits"))
    cdf.write_var(spec("digits_labl", C.CDF_CHAR, [3], 2, False),
                  {"FIELDNAM": "digits labels", "VAR_TYPE": "metadata", "CATDESC": "labels"},
                  np.array(["mx", "my", "mz"]))
    cdf.write_var(spec("range", C.CDF_INT1),
                  {"FIELDNAM": "range", "CATDESC": "range in use", "VAR_TYPE": "support_data",
                   "DEPEND_0": "Epoch", "UNITS": " ", "FILLVAL": [np.int8(-128), "CDF_INT1"],
                   "VALIDMIN": [np.int8(0), "CDF_INT1"], "VALIDMAX": [np.int8(3), "CDF_INT1"]}, d.get("range"))
    if temperature:
        cdf.write_var(spec("temperature_C", C.CDF_DOUBLE),
                      {"FIELDNAM": "temperature", "CATDESC": "sensor temperature", "VAR_TYPE": "support_data",
                       "DEPEND_0": "Epoch", "UNITS": "degC", "FILLVAL": [-1e31, "CDF_DOUBLE"],
                       "VALIDMIN": [-150.0, "CDF_DOUBLE"], "VALIDMAX": [150.0, "CDF_DOUBLE"]},
                      d.get("temperature_C"))


def calibration_dicts(cal: TelemetryTruth, instrument: str | None = None) -> dict[str, dict[str, Any]]:
    """The contract's RESULT.json, OFFSETS.json and ALIGNMENT.json contents for a calibration."""
    inst = instrument or cal.instrument
    prof = load_profile(inst) if inst == cal.instrument else load_profile(cal.instrument)
    coil = {k: float(prof.coil_angles_deg[k]) for k in COIL_ANGLE_KEYS}
    coil_sig = dict.fromkeys(COIL_ANGLE_KEYS, 0.01)
    cd = np.radians([coil[k] for k in COIL_ANGLE_KEYS])
    inter = {"sensor": {k: float(np.degrees(v)) for k, v in sensor_interaxis_angles(cal.c_eps).items()},
             "coil": {k: float(np.degrees(v)) for k, v in coil_interaxis_angles(c_delta(cd[:3], cd[3:])).items()}}
    deg = np.degrees(cal.sensor_angles_rad)
    dsig = np.degrees(np.sqrt(np.diag(cal.sensor_angles_cov)))
    angles = dict(zip(SENSOR_ANGLE_KEYS, deg.tolist()))
    sig = dict(zip(SENSOR_ANGLE_KEYS, dsig.tolist()))
    ranges = {}
    oranges = {}
    for r in range(cal.n_ranges):
        if not np.all(np.isfinite(cal.sensitivity[r])):
            continue
        ranges[str(r)] = {"sensitivity_nT_per_digit": dict(zip(AXES, cal.sensitivity[r].tolist())),
                          "sensitivity_sigma": dict(zip(AXES, np.sqrt(np.diag(cal.sensitivity_cov[r])).tolist())),
                          "sensor_angles_deg": angles, "sensor_angles_sigma_deg": sig, "coil_angles_deg": coil,
                          "coil_angles_sigma_deg": coil_sig, "min_correlation": 0.9999, "used_in_average": r > 0}
        o = {"offset_nT": dict(zip(AXES, cal.offset[r].tolist())),
             "offset_sigma_nT": dict(zip(AXES, cal.offset_sigma[r].tolist())),
             "temperature_slope_nT_per_C": dict(zip(AXES, cal.offset_slope[r].tolist())),
             "temperature_slope_sigma": dict.fromkeys(AXES, 0.0),
             "temperature_dependence_significant": {a: bool(cal.offset_slope[r, i] != 0) for i, a in enumerate(AXES)}}
        if np.isfinite(cal.temperature_reference_C[r]):
            o["temperature_model"] = {
                "reference_C": float(cal.temperature_reference_C[r]),
                "offset_slope_nT_per_C": dict(zip(AXES, cal.offset_slope[r].tolist())),
                "sensitivity_rel_slope_per_C": dict(zip(AXES, cal.sensitivity_rel_slope[r].tolist()))}
        oranges[str(r)] = o
    ground = {"instrument": inst, "fluxcal_version": __version__, "ranges": ranges,
              "average": {"ranges_used": [1, 2, 3], "sensor_angles_deg": angles, "sensor_angles_sigma_deg": sig,
                          "coil_angles_deg": coil},
              "interaxis_deg": inter}
    offsets = {"instrument": inst, "fluxcal_version": __version__, "ranges": oranges}
    al = cal.alignment
    d = np.degrees(al.deviation_rad[0])
    s = np.degrees(al.sigma_rad[0])
    keys = ("alpha_deg", "beta_deg", "gamma_deg")
    alignment = {"instrument": inst, "fluxcal_version": __version__, **dict(zip(keys, d.tolist())),
                 "sigma": dict(zip(keys, s.tolist())), "chi2_reduced": 1.0, "events": []}
    return {"ground": ground, "offsets": offsets, "alignment": alignment}


def write_calibration_files(folder: str | os.PathLike[str], cal: TelemetryTruth,
                            instrument: str | None = None) -> dict[str, Path]:
    """Write RESULT.json, OFFSETS.json and ALIGNMENT.json of ``cal`` into ``folder`` (validated documents)."""
    f = Path(folder)
    out = {}
    dicts = calibration_dicts(cal, instrument)
    for key, name in (("ground", "RESULT.json"), ("offsets", "OFFSETS.json"), ("alignment", "ALIGNMENT.json")):
        out[key] = f / name
        DOCUMENTS[key].from_dict(dicts[key], str(out[key])).to_json(out[key])
    return out


# --------------------------------------------------------------------------- streaming (bounded memory)
def iter_telemetry(n: int = 4096, seed: int = 0, rate_Hz: float | None = None, start: str = "2008-01-01T00:00:00",
                   cal: TelemetryTruth | None = None, noise_nT: float = 0.0, saturation_spikes: int = 3,
                   instrument: str = "selene-lmag", block: int = 1 << 18) -> Iterator[TelemetrySim]:
    """:func:`simulate_telemetry` in consecutive blocks of at most ``block`` samples (bounded memory).

    The same random draws in the same order, so the concatenated blocks are the samples of
    ``simulate_telemetry(n, seed, ...)`` (tested); each block is a :class:`TelemetrySim` of
    its samples.
    """
    if n < 64:
        from fluxcal.errors import InputError

        raise InputError("--samples", None, "at least 64 samples", str(n))
    g = np.random.default_rng(seed)
    cal = cal or true_calibration(instrument)
    prof = load_profile(cal.instrument)
    rate_Hz = prof.sampling_rate_Hz if rate_Hz is None else rate_Hz
    dt_ns = round(1e9 / rate_Hz)
    t0 = int(np.datetime64(start, "ns").astype(np.int64))
    step = 1.0 / (n - 1)                       # np.linspace(0, 1, n): i * step, the last exactly 1
    u_phase, u_tilt, u_temp = g.uniform(), g.uniform(0, 6.3), g.uniform(0, 6.3)
    rot = rotation_truth(cal.alignment.nominal_rad + cal.alignment.deviation_rad[0])

    def field(i: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """True field (spikes not included), temperature and needed range at sample indices ``i``."""
        x = i.astype(np.float64) * step + 0.0
        x[i == n - 1] = 1.0
        amp = 10 ** (0.7 + 4.0 * (1 - np.abs(2 * x - 1)) ** 1.5)
        phase = 2 * np.pi * (3 * x + u_phase)
        tilt = 0.6 * np.sin(2 * np.pi * 2 * x + u_tilt)
        direction = np.stack([np.cos(tilt) * np.cos(phase), np.cos(tilt) * np.sin(phase), np.sin(tilt)], axis=1)
        b = amp[:, None] * direction
        temp = 0.0 + 30.0 * np.sin(2 * np.pi * x + u_temp)
        u = np.abs((b @ rot.T) @ c_epsilon_truth(cal.sensor_angles_rad).T)
        need = _autorange(u.max(axis=1)[:, None] / cal.sensitivity.min(axis=1)[None, :], 0.9 * prof.digit_max)
        return b, temp, need

    def range_at(i: np.ndarray) -> np.ndarray:
        return field(np.maximum(i - 1, 0))[2]     # selected one sample late

    spikes = (8 + g.choice(n - 16, size=saturation_spikes, replace=False)) if saturation_spikes else []
    spiked: dict[int, np.ndarray] = {}
    for s in spikes:  # the spike loop of simulate_telemetry, on the few samples it touches
        for j in (int(s), int(s) + 1):
            if j < n and j not in spiked:
                spiked[j] = field(np.array([j]))[0][0]
        r = int(range_at(np.array([s]))[0])
        scale = 1.5 * prof.digit_max * cal.sensitivity[r].max() / max(np.abs(spiked[int(s)]).max(), 1e-9)
        for j in (int(s), int(s) + 1):
            if j < n:
                spiked[j] = spiked[j] * scale
    prev_need = None
    for lo in range(0, n, block):
        hi = min(lo + block, n)
        i = np.arange(lo, hi, dtype=np.int64)
        b_sc, temp, need = field(i)
        range_index = np.concatenate([[need[0] if prev_need is None else prev_need], need[:-1]])
        prev_need = need[-1]
        for j, v in spiked.items():
            if lo <= j < hi:
                b_sc[j - lo] = v
        if noise_nT:
            b_sc = b_sc + g.normal(0.0, noise_nT, b_sc.shape)
        t = t0 + i * dt_ns
        digits, sat = digits_from_field(b_sc, range_index, temp, cal, t)
        yield TelemetrySim(t, range_index.astype(np.int64), digits, temp, b_sc, b_sc @ rot.T, sat, cal)


def _csv_lines(sim: TelemetrySim, temperature: bool) -> str:
    """The L0 CSV rows of a block, as :func:`write_l0_csv` writes them."""
    t = np.char.add(np.datetime_as_string(sim.time_ns.astype("datetime64[ns]"), unit="ns"), "Z")
    cols = [t.tolist(), sim.range.astype(str).tolist(), *(sim.digits[:, j].astype(str).tolist() for j in range(3))]
    if temperature:
        cols.append(np.char.mod("%.3f", sim.temperature_C).tolist())
    return "\n".join(map(",".join, zip(*cols))) + "\n"


def write_l0_stream(path: str | os.PathLike[str], blocks: Iterable[TelemetrySim], temperature: bool = True,
                    truth: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Write L0 (``.csv`` or ``.cdf``, by suffix) block by block, atomically; memory holds one block.

    The files are those of :func:`write_l0_csv` / :func:`write_l0_cdf` of the whole simulation
    (the CDF in one data block per variable and block).  ``truth``: also the true field as CSV
    (``time, bx_sc, by_sc, bz_sc, bx_sensor, by_sensor, bz_sensor``).

    Returns
    -------
    dict
        ``samples``, ``ranges`` (sorted, used), ``saturated`` (count).
    """
    p = Path(path)
    summary: dict[str, Any] = {"samples": 0, "ranges": set(), "saturated": 0}
    with contextlib.ExitStack() as stack:
        tfh = stack.enter_context(atomic_write(truth)) if truth is not None else None
        if tfh is not None:
            tfh.write("time,bx_sc,by_sc,bz_sc,bx_sensor,by_sensor,bz_sensor\n")
        if p.suffix.lower() == ".cdf":
            out = stack.enter_context(_L0CDFStream(p, temperature))
        else:
            fh = stack.enter_context(atomic_write(p))
            fh.write("time,range,mx,my,mz" + (",temperature_C" if temperature else "") + "\n")
            out = None
        for sim in blocks:
            if out is None:
                fh.write(_csv_lines(sim, temperature))
            else:
                out.write(sim)
            if tfh is not None:
                tt = np.char.add(np.datetime_as_string(sim.time_ns.astype("datetime64[ns]"), unit="ns"), "Z")
                cols = [tt.tolist(), *(np.char.mod("%.9g", a[:, j]).tolist() for a in (sim.b_sc, sim.b_mirror)
                                       for j in range(3))]
                tfh.write("\n".join(map(",".join, zip(*cols))) + "\n")
            summary["samples"] += int(sim.time_ns.size)
            summary["ranges"] |= set(np.unique(sim.range).tolist())
            summary["saturated"] += int(sim.saturated.sum())
    summary["ranges"] = sorted(summary["ranges"])
    return summary


class _L0CDFStream:
    """The L0 CDF of :func:`write_l0_cdf`, written block by block (see :class:`fluxcal.pipeline.writers.CDFWriter`)."""

    _VARS = (("Epoch", "<i8"), ("digits", "<i4"), ("range", "<i1"), ("temperature_C", "<f8"))

    def __init__(self, path: Path, temperature: bool) -> None:
        import cdflib


        self.path = check_output(path)  # fluxcal.io.guard: never an input, a device, an unasked overwrite
        self.tmp = path.with_name(f".{temp_stem(path.name)}.{os.getpid()}.part.cdf")
        register_temporary(self.tmp)
        self.temperature = temperature
        self.cdf = cdflib.cdfwrite.CDF(str(self.tmp), cdf_spec={"Majority": "Row_major", "Compressed": False},
                                       delete=True)
        self.fh = open(self.tmp, "r+b")
        self.fh.seek(0, 2)
        self.blocks: dict[str, list[tuple[int, int, int]]] = {k: [] for k, _ in self._VARS}
        self.n = 0
        self.tmin: int | None = None
        self.tmax: int | None = None
        self.instrument: str | None = None   # of the blocks written (their calibration's instrument)

    def write(self, sim: TelemetrySim) -> None:
        k = int(sim.time_ns.size)
        self.instrument = sim.calibration.instrument
        tt = datetime64_to_tt2000(np.asarray(sim.time_ns, np.int64).astype("datetime64[ns]"))
        self.tmin = int(tt.min()) if self.tmin is None else min(self.tmin, int(tt.min()))
        self.tmax = int(tt.max()) if self.tmax is None else max(self.tmax, int(tt.max()))
        data = {"Epoch": tt, "digits": sim.digits, "range": sim.range, "temperature_C": sim.temperature_C}
        for name, dt in self._VARS:
            if name == "temperature_C" and not self.temperature:
                continue
            a = np.ascontiguousarray(np.asarray(data[name]).astype(dt))
            self.blocks[name].append((self.n, self.n + k - 1, append_block(self.fh, memoryview(a).cast("B"))))
        self.n += k

    def __enter__(self) -> _L0CDFStream:
        return self

    def __exit__(self, et, ev, tb) -> None:
        import contextlib as _c

        with _c.suppress(OSError):
            self.fh.close()
        if et is not None:
            with _c.suppress(OSError):
                self.tmp.unlink()
            if issubclass(et, OSError):  # a full disk or a file-size limit: the usual one line
                from fluxcal.errors import InputError

                raise InputError(str(self.path), None, "room to write the output", f"{ev.strerror or ev}",
                                 "free disk space or choose another --out") from None
            return

        try:
            _l0_cdf_header(self.cdf, self.path, self.tmin or 0, self.tmax or 0, None, self.temperature,
                           self.instrument)
            with open(self.tmp, "r+b") as f:
                for name, _dt in self._VARS:
                    if name in self.cdf.zvars:
                        link_blocks(self.cdf, f, name, self.blocks[name])
        except BaseException:
            self.cdf.close()
            with _c.suppress(OSError):
                self.tmp.unlink()
            raise
        self.cdf.close()

        publish(self.tmp, self.path)  # now, or with the command's other outputs
