"""Simulators of section 2.2 of the seed paper: the shield flips (Fig. 4-5, Table 7) and the
cooled-box sensitivity sweep (Fig. 6), with known truth.

Both are seeded (``numpy.random.default_rng(seed)``), return the data and the truth, and can
write the contract's input files (``offset fit`` CAMPAIGN.toml + offset.csv; ``offset
temperature`` SWEEP.toml + sweep.csv).

Noise model: white noise per reading plus a *block* noise shared by all readings of one
orientation at one temperature step (the residual field's drift and thermal settling), so
repeated readings are correlated, as in a real shield; readings are quantized to digits.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluxcal.errors import InputError
from fluxcal.geometry import c_delta
from fluxcal.io import write_json, write_text
from fluxcal.offsets.model import flip_orientations
from fluxcal.profile import InstrumentProfile, load_profile, profile_reference

__all__ = [
    "DEFAULT_OFFSET_TEMPERATURES_C",
    "DEFAULT_SWEEP_TEMPERATURES_C",
    "ShieldData",
    "ShieldTruth",
    "SweepData",
    "SweepTruth",
    "oblique_setup",
    "simulate_sensitivity",
    "simulate_shield",
    "write_shield_campaign",
    "write_sweep_campaign",
]

#: Temperature steps of the offset experiment, -35 to 33 °C (section 2.2).
DEFAULT_OFFSET_TEMPERATURES_C = (-35.0, -25.0, -15.0, -5.0, 5.0, 15.0, 25.0, 33.0)
#: Temperature steps of the sensitivity sweep, 32 down to -45 °C, with the 14.7 °C reference.
DEFAULT_SWEEP_TEMPERATURES_C = (32.0, 25.0, 20.0, 14.7, 10.0, 0.0, -10.0, -20.0, -30.0, -40.0, -45.0)


def _profile(p: str | InstrumentProfile) -> InstrumentProfile:
    return p if isinstance(p, InstrumentProfile) else load_profile(p)


def _c_eps(profile: InstrumentProfile) -> NDArray[np.float64]:
    """Nominal Cε of the profile's ``[alignment]`` (:attr:`~fluxcal.profile.InstrumentProfile.c_epsilon`)."""
    return profile.c_epsilon


def _reference(value: float | None, profile_value: float | None, profile: InstrumentProfile, key: str) -> float:
    """``value``, else the profile's temperature (refused when neither is there: never another instrument's)."""
    if value is not None:
        return float(value)
    if profile_value is None:
        raise InputError(profile.source or profile.name, f"key {key!r}", "a reference temperature", "it is missing",
                         "pass reference_C")
    return float(profile_value)


def _per_range(value: Any, ranges: Sequence[int], default: Any) -> dict[int, NDArray[np.float64]]:
    if value is None:
        return {r: np.asarray(default(r), dtype=float) for r in ranges}
    if isinstance(value, Mapping):
        return {r: np.broadcast_to(np.asarray(value[r], dtype=float), (3,)).copy() for r in ranges}
    return {r: np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy() for r in ranges}


@dataclass(frozen=True)
class ShieldTruth:
    """The truth behind :func:`simulate_shield` (per range; sensor frame unless said)."""

    offset_nT: dict[int, NDArray[np.float64]]
    slope_nT_per_C: dict[int, NDArray[np.float64]]
    residual_field_nT: dict[int, NDArray[np.float64]]   # shield frame
    sensitivity: dict[int, NDArray[np.float64]]
    c_eps: NDArray[np.float64]
    reference_C: float
    noise_nT: float
    block_noise_nT: float
    residual_field_steps_nT: dict[int, NDArray[np.float64]] = field(default_factory=dict)  # (steps, 3)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (ranges as string keys)."""
        ax = ("x", "y", "z")
        return {"reference_C": self.reference_C, "noise_nT": self.noise_nT, "block_noise_nT": self.block_noise_nT,
                "ranges": {str(r): {
                    "offset_nT": dict(zip(ax, self.offset_nT[r].tolist())),
                    "temperature_slope_nT_per_C": dict(zip(ax, self.slope_nT_per_C[r].tolist())),
                    "residual_field_nT": dict(zip(ax, self.residual_field_nT[r].tolist())),
                    "sensitivity_nT_per_digit": dict(zip(ax, self.sensitivity[r].tolist()))}
                    for r in self.offset_nT}}


@dataclass(frozen=True)
class ShieldData:
    """Readings of the shield experiment (the columns of offset.csv), in recording order."""

    orientation: NDArray[np.object_]       # (N,) names
    range: NDArray[np.int64]               # (N,)
    temperature_C: NDArray[np.float64]     # (N,)
    digits: NDArray[np.float64]            # (N, 3) integer-valued
    block: NDArray[np.int64]               # (N,) true block number
    orientations: dict[str, NDArray[np.float64]] = field(repr=False)
    instrument: str = "selene-lmag"


def simulate_shield(profile: str | InstrumentProfile = "selene-lmag", *, ranges: Sequence[int] = (0, 1, 2),
                    orientations: Mapping[str, ArrayLike] | None = None,
                    temperatures_C: Sequence[float] = DEFAULT_OFFSET_TEMPERATURES_C,
                    samples_per_block: int = 32,
                    offsets_nT: Any = None, slopes_nT_per_C: Any = 0.0,
                    residual_field_nT: Any = (0.8, -0.4, 1.2),
                    noise_nT: float = 0.05, block_noise_nT: float = 0.05, temperature_jitter_C: float = 0.05,
                    reference_C: float | None = None, quantize: bool = True,
                    seed: int | np.random.Generator | None = 0,
                    residual_field_drift_nT: float = 0.0) -> tuple[ShieldData, ShieldTruth]:
    """Simulate the zero-offset experiment of section 2.2 (sensor flips in a shield).

    For each range, each temperature step and each orientation, ``samples_per_block``
    readings ``M = round((Cε O b_res + b_off + s (T − T_ref) + n_block + n) / A)``.

    Parameters
    ----------
    profile : str or InstrumentProfile
        Sensitivities ``A`` and Cε (average sensor angles) come from it.
    ranges : sequence of int
    orientations : mapping of str to (3, 3), optional
        Shield frame -> sensor-mirror frame; default :func:`~fluxcal.offsets.model.flip_orientations`
        (Fig. 4 for each axis).
    temperatures_C : sequence of float, °C
    samples_per_block : int
    offsets_nT : (3,) or {range: (3,)}, optional, nT
        True offsets at ``reference_C``; default the profile's (Table 7).
    slopes_nT_per_C : float, (3,) or {range: (3,)}, nT/°C
    residual_field_nT : (3,) or {range: (3,)}, nT, shield frame
    noise_nT, block_noise_nT : float, nT
        White noise per reading and the noise shared by one block, one standard deviation.
    temperature_jitter_C : float
        Scatter of the recorded temperature within a step.
    reference_C : float, optional, °C
        Reference temperature of the offsets (default the profile's ``[ground] temperature_C``).
    quantize : bool
        Round readings to digits.
    seed : int or Generator
    residual_field_drift_nT : float, nT
        The shield's residual field changes at every temperature step (the steps are hours
        apart): each step's field is ``residual_field_nT`` plus an independent Gaussian vector of
        this standard deviation per component.  ``ShieldTruth.residual_field_nT`` stays the
        nominal field; the steps' fields are in ``ShieldTruth.residual_field_steps_nT``.

    Returns
    -------
    (ShieldData, ShieldTruth)
    """
    prof = _profile(profile)
    reference_C = _reference(reference_C, prof.ground_temperature_C, prof, "ground.temperature_C")
    rng = np.random.default_rng(seed)
    ors = {k: np.asarray(v, dtype=float) for k, v in (orientations or flip_orientations()).items()}
    names = list(ors)
    ce = _c_eps(prof)
    offs = _per_range(offsets_nT, ranges, lambda r: prof.ranges[r].offset_nT)
    slopes = _per_range(slopes_nT_per_C, ranges, lambda r: np.zeros(3))
    resid = _per_range(residual_field_nT, ranges, lambda r: np.zeros(3))
    sens = {r: prof.ranges[r].sensitivity.copy() for r in ranges}
    temps = np.asarray(temperatures_C, dtype=float)
    n_o, n_t, n = len(names), temps.size, int(samples_per_block)
    cols_o, cols_r, cols_t, cols_m, cols_b = [], [], [], [], []
    block0 = 0
    steps_field: dict[int, NDArray[np.float64]] = {}
    omat = np.stack([ors[k] for k in names])             # (K, 3, 3)
    for r in ranges:
        # blocks ordered: temperature step, then orientation
        t_blk = np.repeat(temps, n_o)                     # (B,)
        o_blk = np.tile(np.arange(n_o), n_t)
        nb = t_blk.size
        step_field = resid[r] + residual_field_drift_nT * rng.standard_normal((n_t, 3)) if residual_field_drift_nT \
            else np.repeat(resid[r][None, :], n_t, axis=0)
        steps_field[r] = step_field
        field_blk = np.einsum("ij,bjk,bk->bi", ce, omat[o_blk], np.repeat(step_field, n_o, axis=0))
        t_s = np.repeat(t_blk, n) + temperature_jitter_C * rng.standard_normal(nb * n)
        y = (np.repeat(field_blk, n, axis=0) + offs[r] + slopes[r] * (t_s - reference_C)[:, None]
             + np.repeat(block_noise_nT * rng.standard_normal((nb, 3)), n, axis=0)
             + noise_nT * rng.standard_normal((nb * n, 3)))
        m = y / sens[r]
        if quantize:
            m = np.clip(np.rint(m), prof.digit_min, prof.digit_max)
        cols_o.append(np.repeat(o_blk, n))
        cols_r.append(np.full(nb * n, r, dtype=np.int64))
        cols_t.append(t_s)
        cols_m.append(m)
        cols_b.append(block0 + np.repeat(np.arange(nb), n))
        block0 += nb
    oi = np.concatenate(cols_o)
    data = ShieldData(orientation=np.asarray(names, dtype=object)[oi], range=np.concatenate(cols_r),
                      temperature_C=np.concatenate(cols_t), digits=np.concatenate(cols_m),
                      block=np.concatenate(cols_b), orientations=ors, instrument=prof.name)
    truth = ShieldTruth(offset_nT=offs, slope_nT_per_C=slopes, residual_field_nT=resid, sensitivity=sens,
                        c_eps=ce, reference_C=float(reference_C), noise_nT=float(noise_nT),
                        block_noise_nT=float(block_noise_nT), residual_field_steps_nT=steps_field)
    return data, truth


def _matrix_toml(m: ArrayLike) -> str:
    a = np.asarray(m, dtype=float)
    rows = ", ".join("[" + ", ".join(f"{v:.12g}" for v in row) + "]" for row in a)
    return f"[{rows}]"


def write_shield_campaign(folder: str | os.PathLike[str], data: ShieldData, truth: ShieldTruth | None = None,
                          instrument: str | None = None) -> Path:
    """Write ``campaign.toml``, ``offset.csv`` (and ``truth.json``) into ``folder``; returns the TOML path."""
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    inst = json.dumps(profile_reference(instrument or data.instrument, d))  # a profile file: relative to d
    lines = [f"instrument = {inst}", 'data = "offset.csv"', "", "[orientations]",
             "# shield frame -> sensor-mirror frame (Fig. 4 flips)"]
    lines += [f'"{k}" = {_matrix_toml(v)}' for k, v in data.orientations.items()]
    write_text(d / "campaign.toml", "\n".join(lines) + "\n")
    out = ["orientation,range,temperature_C,mx,my,mz"]
    dig = data.digits
    fmt_d = (lambda v: f"{int(v)}") if np.all(dig == np.rint(dig)) else (lambda v: f"{v:.6f}")
    for o, r, t, m in zip(data.orientation, data.range, data.temperature_C, dig):
        out.append(f"{o},{int(r)},{t:.3f},{fmt_d(m[0])},{fmt_d(m[1])},{fmt_d(m[2])}")
    write_text(d / "offset.csv", "\n".join(out) + "\n")
    if truth is not None:
        write_json(d / "truth.json", truth.to_dict())
    return d / "campaign.toml"


# --------------------------------------------------------------------------- sensitivity sweep


def oblique_setup() -> NDArray[np.float64]:
    """A proper rotation (coil-mirror -> sensor-mirror frame) that puts coil x along (1, 1, 1)/√3."""
    d = np.ones(3) / np.sqrt(3.0)
    return _rotation_from_to(np.array([1.0, 0.0, 0.0]), d)


def _rotation_from_to(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    v = np.cross(a, b)
    c = float(a @ b)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def _axis_angle(axis: ArrayLike, angle: float) -> NDArray[np.float64]:
    n = np.asarray(axis, dtype=float)
    n = n / np.linalg.norm(n)
    k = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


@dataclass(frozen=True)
class SweepTruth:
    """The truth behind :func:`simulate_sensitivity`."""

    kind: str                                  # "no_change", "rotation", "gain" or "gain+rotation"
    rotation_deg: float
    rotation_axis: NDArray[np.float64]
    change_below_C: float
    gain_change: NDArray[np.float64]           # relative step of A below change_below_C
    gain_slope_per_C: NDArray[np.float64]      # A(T) = A (1 + s (T − reference_C))
    reference_C: float
    sensitivity: NDArray[np.float64]
    offset_nT: NDArray[np.float64]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"kind": self.kind, "rotation_deg": self.rotation_deg, "rotation_axis": self.rotation_axis.tolist(),
                "change_below_C": self.change_below_C, "gain_change": self.gain_change.tolist(),
                "gain_slope_per_C": self.gain_slope_per_C.tolist(), "reference_C": self.reference_C,
                "sensitivity_nT_per_digit": self.sensitivity.tolist(), "offset_nT": self.offset_nT.tolist()}


@dataclass(frozen=True)
class SweepData:
    """Readings of the cooled-box sweep (the columns of sweep.csv), in recording order."""

    temperature_C: NDArray[np.float64]
    applied_nT: NDArray[np.float64]
    digits: NDArray[np.float64]
    range: int
    setup: NDArray[np.float64]
    coil_axis: str = "x"
    reference_C: float = 14.7
    instrument: str = "selene-lmag"


def simulate_sensitivity(profile: str | InstrumentProfile = "selene-lmag", *, range_: int = 0,
                         temperatures_C: Sequence[float] = DEFAULT_SWEEP_TEMPERATURES_C,
                         applied_nT: Sequence[float] = (-60.0, 0.0, 60.0), reference_C: float | None = None,
                         setup: ArrayLike | None = None, samples_per_block: int = 64,
                         noise_nT: float = 0.1, block_noise_nT: float = 0.005,
                         rotation_deg: float = 0.0, rotation_axis: ArrayLike | None = None,
                         change_below_C: float = 0.0, gain_change: Any = 0.0, gain_slope_per_C: Any = 0.0,
                         seed: int | np.random.Generator | None = 0) -> tuple[SweepData, SweepTruth]:
    """Simulate the relative-sensitivity experiment of section 2.2 (Fig. 6).

    One oblique setup in a cooled box; ``applied_nT`` along the coil x axis at each
    temperature step.  Optionally the sensor turns by ``rotation_deg`` (a small mechanical
    movement) and/or its sensitivities ``A`` change by ``gain_change`` (relative) once the
    sweep passes below ``change_below_C``; ``gain_slope_per_C`` adds a linear temperature
    dependence ``A(T) = A (1 + s (T − reference_C))``.

    Readings: ``A(T) ⊙ M = Cε R_move K Cδ e_x h + b_off + n_block + n``.

    Returns
    -------
    (SweepData, SweepTruth)
    """
    prof = _profile(profile)
    reference_C = _reference(reference_C, prof.sensitivity_reference_C, prof, "temperature.sensitivity_reference_C")
    rng = np.random.default_rng(seed)
    k = oblique_setup() if setup is None else np.asarray(setup, dtype=float)
    ca = prof.coil_angles_rad
    cd = c_delta(ca[:3], ca[3:])
    d = k @ cd @ np.array([1.0, 0.0, 0.0])                        # applied direction, sensor-mirror frame
    ax = np.cross(d, [0.0, 0.0, 1.0]) if rotation_axis is None else np.asarray(rotation_axis, dtype=float)
    rmove = _axis_angle(ax, np.radians(rotation_deg))
    ce = _c_eps(prof)
    a0 = prof.ranges[range_].sensitivity.copy()
    off = prof.ranges[range_].offset_nT.copy()
    g_step = np.broadcast_to(np.asarray(gain_change, dtype=float), (3,)).copy()
    g_slope = np.broadcast_to(np.asarray(gain_slope_per_C, dtype=float), (3,)).copy()
    temps = np.asarray(temperatures_C, dtype=float)
    levels = np.asarray(applied_nT, dtype=float)
    n = int(samples_per_block)
    t_rows, h_rows, m_rows = [], [], []
    for t in temps:
        moved = t < change_below_C
        r = rmove if moved else np.eye(3)
        a_t = a0 * (1.0 + g_slope * (t - reference_C)) * (1.0 + (g_step if moved else 0.0))
        for h in levels:
            y = ((ce @ r @ d) * h + off + block_noise_nT * rng.standard_normal(3)
                 + noise_nT * rng.standard_normal((n, 3)))
            m = np.clip(np.rint(y / a_t), prof.digit_min, prof.digit_max)
            t_rows.append(np.full(n, t))
            h_rows.append(np.full(n, h))
            m_rows.append(m)
    kind = ("gain+rotation" if rotation_deg and (np.any(g_step) or np.any(g_slope)) else
            "rotation" if rotation_deg else "gain" if (np.any(g_step) or np.any(g_slope)) else "no_change")
    data = SweepData(temperature_C=np.concatenate(t_rows), applied_nT=np.concatenate(h_rows),
                     digits=np.concatenate(m_rows), range=int(range_), setup=k, reference_C=float(reference_C),
                     instrument=prof.name)
    truth = SweepTruth(kind=kind, rotation_deg=float(rotation_deg), rotation_axis=ax / np.linalg.norm(ax),
                       change_below_C=float(change_below_C), gain_change=g_step, gain_slope_per_C=g_slope,
                       reference_C=float(reference_C), sensitivity=a0, offset_nT=off)
    return data, truth


def write_sweep_campaign(folder: str | os.PathLike[str], data: SweepData, truth: SweepTruth | None = None,
                         instrument: str | None = None) -> Path:
    """Write ``sweep.toml``, ``sweep.csv`` (and ``truth.json``) into ``folder``; returns the TOML path."""
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    inst = json.dumps(profile_reference(instrument or data.instrument, d))  # a profile file: relative to d
    lines = [f"instrument = {inst}", 'data = "sweep.csv"', f"range = {data.range}",
             f'coil_axis = "{data.coil_axis}"', f"reference_C = {data.reference_C}",
             "# coil-mirror frame -> sensor-mirror frame (one oblique setup)",
             f"setup = {_matrix_toml(data.setup)}"]
    write_text(d / "sweep.toml", "\n".join(lines) + "\n")
    out = ["temperature_C,applied_nT,mx,my,mz"]
    for t, h, m in zip(data.temperature_C, data.applied_nT, data.digits):
        out.append(f"{t:.3f},{h:g},{int(m[0])},{int(m[1])},{int(m[2])}")
    write_text(d / "sweep.csv", "\n".join(out) + "\n")
    if truth is not None:
        write_json(d / "truth.json", truth.to_dict())
    return d / "sweep.toml"
