"""Simulated spinning spacecraft with two sensors on one boom and known spin-calibration truth.

Forward model (CONTRACT §8, frames of :mod:`fluxcal.spin.model`), per sensor ``q`` (outboard ``o``,
inboard ``i``)::

    m_q = K_q (Rz(−φ) B + D_q(t)) + O_q + n_q

* spin phase ``φ(t) = φ₀ + 360° ∫ dt / P(t)`` with ``P(t) = P₀ (1 + drift (t/T − ½))`` (a drifting
  period; ``drift`` the relative change over the run);
* ``B`` the despun solar wind: direction ``b̂ = (b₀ + a w)/|b₀ + a w|`` (Alfvénic rotations, ``w``
  three correlated processes of :func:`fluxcal.simulate.solarwind.correlated_noise`), magnitude
  ``F₀ (1 + C ξ)`` with ``C`` the compressive fraction (relative rms of ``|B|``);
* ``D_q`` the spacecraft's dipole at the sensor, fixed in the spinning frame: a static moment plus a
  moment switched on and off (a heater: a square wave, period ``heater_period_s``), at boom
  distances ``r_o > r_i`` on the +x axis of the spinning frame;
* ``K_q``, ``O_q`` random per sensor from the seed; ``n_q`` white noise;
* sampling at ``rate_Hz`` with a random jitter of ±``jitter`` of a sample (non-uniform), and
  ``gaps`` random gaps of up to 2 % of the run removed.

The truth states what the spin fit should recover: ``effective_offset_nT = O_q + K_q ⟨D_q⟩``
(a static spacecraft field is an offset to one sensor), and ``kappa = 1/((r_o/r_i)³ − 1)``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fluxcal.simulate.solarwind import correlated_noise

__all__ = ["MU0_4PI", "Spinner", "simulate_spinner", "write_spinner"]

#: μ0/4π in nT m³ per A m².
MU0_4PI = 100.0


@dataclass(frozen=True)
class Spinner:
    """A simulated run and its truth.

    Attributes
    ----------
    time : ndarray, shape (N,), datetime64[ns]
    seconds : ndarray, shape (N,), s
    phase_deg : ndarray, shape (N,)
        Spin phase modulo 360°.
    m : dict of str to ndarray, shape (N, 3), nT
        Readings of ``"outboard"`` and ``"inboard"``.
    b_despun : ndarray, shape (N, 3), nT
        The true ambient field in the despun frame.
    truth : dict
        JSON-ready truth and settings.
    """

    time: np.ndarray
    seconds: np.ndarray
    phase_deg: np.ndarray
    m: dict[str, np.ndarray]
    b_despun: np.ndarray
    truth: dict = field(default_factory=dict)


def _dipole(moment: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Dipole field (nT) of ``moment`` (A m², shape (..., 3)) at ``r`` (m, shape (3,))."""
    rn = float(np.linalg.norm(r))
    u = r / rn
    mu = np.asarray(moment, dtype=float)
    return MU0_4PI * (3.0 * (mu @ u)[..., None] * u - mu) / rn ** 3


def simulate_spinner(hours: float = 2.0, rate_Hz: float = 1.0, spin_period_s: float = 15.0, drift: float = 0.01,
                     compressive_fraction: float = 0.02, field_nT: float = 5.0, rotation: float = 0.6,
                     correlation_time_s: float = 1800.0, noise_nT: float = 0.02, jitter: float = 0.2, gaps: int = 2,
                     r_outboard_m: float = 2.0, r_inboard_m: float = 1.4, static_moment: float = 0.05,
                     heater_moment: float = 0.03, heater_period_s: float = 1800.0, offset_scale_nT: float = 2.0,
                     gain_scale: float = 0.01, start: str = "2026-01-01T00:00:00", seed: int = 0) -> Spinner:
    """Simulate a spinning spacecraft with two sensors (see the module docstring).

    Parameters
    ----------
    hours : float
        Length of the run, h.
    rate_Hz : float
        Mean sampling rate, Hz.
    spin_period_s : float
        Mean spin period ``P₀``, s.
    drift : float
        Relative change of the period over the run.
    compressive_fraction : float
        Relative rms of ``|B|``.
    field_nT, rotation, correlation_time_s : float
        Mean magnitude (nT), angular amplitude of the rotations, correlation time (s) of the solar wind.
    noise_nT : float
        White noise per component, nT.
    jitter : float
        Sampling-time jitter, in samples (uniform ±).
    gaps : int
        Number of random gaps.
    r_outboard_m, r_inboard_m : float
        Boom distances of the sensors from the dipole, m.
    static_moment, heater_moment : float
        Magnitudes of the static and the switched dipole moments, A m² (random directions).
    heater_period_s : float
        Period of the switched moment, s.
    offset_scale_nT, gain_scale : float
        Scales of the random offsets (nT) and of the matrix errors (dimensionless).
    start : str
        ISO 8601 UTC time of the first sample.
    seed : int

    Returns
    -------
    Spinner
    """
    rng = np.random.default_rng(seed)
    dur = 3600.0 * hours
    n = round(dur * rate_Hz)
    t = (np.arange(n) + jitter * rng.uniform(-1.0, 1.0, n)) / rate_Hz
    t = np.clip(t, 0.0, None)
    keep = np.ones(n, dtype=bool)
    for _ in range(gaps):
        g0 = int(rng.integers(0, n))
        keep[g0:g0 + int(rng.integers(1, max(2, n // 50)))] = False
    keep[0] = keep[-1] = True
    period = spin_period_s * (1.0 + drift * (t / dur - 0.5))
    # φ = φ₀ + ∫ 360/P dt, by the trapezoid on the (fine) sampling grid
    rate = 360.0 / period
    phase = rng.uniform(0, 360) + np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])
    v = rng.standard_normal(3)
    b0 = v / np.linalg.norm(v)
    w = correlated_noise(rng, n, 1.0 / rate_Hz, correlation_time_s, k=4)
    d = b0 + rotation * w[:, :3]
    b = d / np.linalg.norm(d, axis=1, keepdims=True) * (field_nT * (1.0 + compressive_fraction * w[:, 3]))[:, None]
    ph = np.deg2rad(phase)
    c, s = np.cos(ph), np.sin(ph)
    s_amb = np.column_stack([c * b[:, 0] + s * b[:, 1], -s * b[:, 0] + c * b[:, 1], b[:, 2]])
    def unit(x: np.ndarray) -> np.ndarray:
        return x / np.linalg.norm(x)
    m_static = static_moment * unit(rng.standard_normal(3))
    m_heat = heater_moment * unit(rng.standard_normal(3))
    on = (np.floor(t / (0.5 * heater_period_s)) % 2 == 1).astype(float)
    moment = m_static + on[:, None] * m_heat
    out: dict[str, np.ndarray] = {}
    sensors: dict[str, dict] = {}
    for name, r in (("outboard", r_outboard_m), ("inboard", r_inboard_m)):
        pos = np.array([r, 0.0, 0.0])
        dq = _dipole(moment, pos)
        off = offset_scale_nT * rng.standard_normal(3)
        kk = np.array([gain_scale * rng.standard_normal(), 1.0 + gain_scale * rng.standard_normal(),
                       gain_scale * rng.standard_normal(), gain_scale * rng.standard_normal()])
        km = np.array([[1.0, 0.0, 0.0], [kk[0], kk[1], 0.0], [kk[2], kk[3], 1.0]])
        mq = (s_amb + dq) @ km.T + off + noise_nT * rng.standard_normal((n, 3))
        out[name] = mq[keep]
        eff = off + km @ dq[keep].mean(axis=0)
        sensors[name] = {"boom_distance_m": r, "offset_nT": dict(zip("xyz", off.tolist(), strict=True)),
                         "matrix": dict(zip(("k_yx", "k_yy", "k_zx", "k_zy"), kk.tolist(), strict=True)),
                         "spacecraft_field_mean_nT": dict(zip("xyz", dq[keep].mean(axis=0).tolist(), strict=True)),
                         "effective_offset_nT": dict(zip("xyz", eff.tolist(), strict=True))}
    kappa = 1.0 / ((r_outboard_m / r_inboard_m) ** 3 - 1.0)
    tk = t[keep]
    time = np.datetime64(start, "ns") + np.round(tk * 1e9).astype("timedelta64[ns]")
    truth = {"model": "m = K (Rz(-phi) B + D) + O + noise (CONTRACT section 8); effective_offset = O + K <D>",
             "sensors": sensors, "kappa": kappa,
             "kappa_convention": "B = B_o - kappa (B_i - B_o)",
             "mean_direction_despun": b0.tolist(), "static_moment_Am2": m_static.tolist(),
             "heater_moment_Am2": m_heat.tolist(),
             "params": dict(hours=hours, rate_Hz=rate_Hz, spin_period_s=spin_period_s, drift=drift,
                            compressive_fraction=compressive_fraction, field_nT=field_nT, rotation=rotation,
                            correlation_time_s=correlation_time_s, noise_nT=noise_nT, jitter=jitter, gaps=gaps,
                            heater_period_s=heater_period_s, seed=seed, start=start)}
    return Spinner(time, tk, np.mod(phase[keep], 360.0), out, b[keep], truth)


def write_spinner(sim: Spinner, folder: str | os.PathLike[str], fmt: str = "csv") -> list[Path]:
    """Write ``outboard.<fmt>``, ``inboard.<fmt>`` (``time, bx, by, bz, spin_phase_deg``) and ``truth.json``.

    Each file is written atomically through :mod:`fluxcal.io.atomic` (an existing file is refused unless
    the running command allows ``--overwrite``).

    Parameters
    ----------
    sim : Spinner
    folder : path-like
    fmt : {"csv", "cdf"}

    Returns
    -------
    list of Path
    """
    from fluxcal.io.atomic import write_json

    p = Path(folder)
    paths = []
    for name, m in sim.m.items():
        target = p / f"{name}.{fmt}"
        if fmt == "csv":
            write_spin_csv(target, sim.time, m, sim.phase_deg)
        else:
            write_spin_cdf(target, sim.time, m, sim.phase_deg, name)
        paths.append(target)
    write_json(p / "truth.json", sim.truth)
    paths.append(p / "truth.json")
    return paths


def write_spin_csv(path: str | os.PathLike[str], time: np.ndarray, m: np.ndarray, phase_deg: np.ndarray,
                   tt2000: np.ndarray | None = None) -> None:
    """Write the spin-fit input CSV ``time, bx, by, bz, spin_phase_deg`` atomically.

    ``time`` (N,) datetime64 UTC is written to the microsecond; ``tt2000`` (N,) int64, when given, are the
    same instants exactly (TT2000 ns) and are written instead, a sample inside a leap second as
    ``23:59:60.…Z``.
    """
    from fluxcal.io.atomic import atomic_write

    if tt2000 is not None:
        from fluxcal.io.tt2000 import tt2000_to_iso

        ts = tt2000_to_iso(np.asarray(tt2000, np.int64), unit="us")
    else:
        ts = np.datetime_as_string(time.astype("datetime64[us]"), unit="us")
    with atomic_write(path) as fh:
        fh.write("time,bx,by,bz,spin_phase_deg\n")
        fh.write("".join(f"{t}Z,{a:.6f},{b:.6f},{c:.6f},{p:.6f}\n"
                         for t, (a, b, c), p in zip(ts, m, phase_deg, strict=True)))


def write_spin_cdf(path: str | os.PathLike[str], time: np.ndarray, m: np.ndarray, phase_deg: np.ndarray,
                   sensor: str, tt2000: np.ndarray | None = None) -> None:
    """Write the spin-fit input as a CDF: ``epoch`` (TT2000), ``b`` (N, 3) nT, ``spin_phase_deg``.

    ``epoch`` is ``time`` (UTC datetime64) converted, or ``tt2000`` (N,) int64 as given (exact inside a
    leap second)."""
    import tempfile

    import cdflib.cdfwrite as cw

    from fluxcal.io.atomic import atomic_write
    from fluxcal.io.tt2000 import datetime64_to_tt2000

    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d) / "spin.cdf"
        cdf = cw.CDF(str(tmp))
        cdf.write_globalattrs({"Logical_source": {0: f"fluxcal_spin_{sensor}"}, "Sensor": {0: sensor}})
        epoch = datetime64_to_tt2000(time) if tt2000 is None else np.asarray(tt2000, np.int64)
        for name, data, ctype, dims in (("epoch", epoch, 33, []),
                                        ("b", np.asarray(m, float), 45, [3]),
                                        ("spin_phase_deg", np.asarray(phase_deg, float), 45, [])):
            spec = {"Variable": name, "Data_Type": ctype, "Num_Elements": 1, "Rec_Vary": True,
                    "Dim_Sizes": dims}
            cdf.write_var(spec, var_attrs={"UNITS": {"epoch": "ns", "b": "nT", "spin_phase_deg": "deg"}[name]},
                          var_data=data)
        cdf.close()
        with atomic_write(path, "wb") as fh:
            fh.write(tmp.read_bytes())
