"""Simulated solar-wind magnetic field with known zero offsets.

The true field is ``B_true(t) = F(t) b̂(t)``:

* ``b̂(t) = (b₀ + a w(t)) / |b₀ + a w(t)|`` — the direction turns about a mean direction
  ``b₀`` (Parker-spiral-like, random or given); ``w`` is three independent unit-variance
  Gaussian processes with a turbulence-like spectrum ``P(f) ∝ 1/(1 + (f τ)^{5/3})`` (flat
  below the break ``1/τ``, Kolmogorov above); ``a = rotation`` sets the angular amplitude;
* ``F(t) = F₀ (1 + c ξ(t))`` — ``c = compressibility`` is the relative rms of the magnitude,
  ``ξ`` another unit-variance process of the same spectrum (``c = 0``: purely Alfvénic);

and the reading is ``B_meas = B_true + O(t) + n`` with white Gaussian noise ``n`` (rms
``noise_nT`` per component).  The offset is added, so ``B_true = B_meas − O``: the convention of
:mod:`fluxcal.natural.davis_smith`.

Two departures from that model, both off by default:

* ``compression="aligned"``: the compressive part is a vector along the mean field,
  ``B_true = F₀ b̂ + F₀ c ξ b₀`` (slow-mode-like), instead of a change of the magnitude along the
  instantaneous direction; the direction of ``B_true`` then tilts with ``ξ`` towards ``b₀``, which is
  what biases the variance-of-magnitude methods along ``b₀``;
* a time-dependent offset ``O(t) = O + drift·(t − t_mid) + step·[t ≥ t_step]``: a linear drift in nT/s
  (zero at the middle of the record, so ``O`` stays the record's mean offset for a drift alone) and a
  step of ``step_nT`` at ``step_at_s``; ``SolarWind.offset_series`` holds ``O(t)``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from fluxcal.io.atomic import atomic_write

__all__ = ["SolarWind", "correlated_noise", "simulate_solar_wind"]


@dataclass(frozen=True)
class SolarWind:
    """Simulated data and truth.

    Attributes
    ----------
    seconds : ndarray, shape (N,), s
    time : ndarray, shape (N,), datetime64[ns]
    b_meas : ndarray, shape (N, 3), nT
    b_true : ndarray, shape (N, 3), nT
    offset_nT : ndarray, shape (3,)
        The true offset (``B_meas = B_true + O``); with a drift or a step, ``O`` of the formula above.
    params : dict
        The simulation settings.
    offset_series : ndarray, shape (N, 3), nT, optional
        ``O(t)`` per sample (None: constant ``offset_nT``).
    """

    seconds: np.ndarray
    time: np.ndarray
    b_meas: np.ndarray
    b_true: np.ndarray
    offset_nT: np.ndarray
    params: dict
    offset_series: np.ndarray | None = None

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write ``time, bx, by, bz`` (the contract's §6 input), atomically."""
        write_vector_csv(path, self.time, self.b_meas)


def write_vector_csv(path: str | os.PathLike[str], time: np.ndarray, b: np.ndarray,
                     f: np.ndarray | None = None) -> None:
    """Write ``time, bx, by, bz[, f]`` with ISO 8601 UTC times, atomically."""
    ts = np.datetime_as_string(time.astype("datetime64[ms]"), unit="ms")
    with atomic_write(path) as fh:
        fh.write("time,bx,by,bz" + (",f" if f is not None else "") + "\n")
        if f is None:
            for t, row in zip(ts, b, strict=True):
                fh.write(f"{t}Z,{row[0]:.6f},{row[1]:.6f},{row[2]:.6f}\n")
        else:
            for t, row, fv in zip(ts, b, f, strict=True):
                fh.write(f"{t}Z,{row[0]:.6f},{row[1]:.6f},{row[2]:.6f},{fv:.6f}\n")


def correlated_noise(rng: np.random.Generator, n: int, dt_s: float, tau_s: float, k: int = 1,
                     normalise: str = "record") -> np.ndarray:
    """``k`` independent unit-variance Gaussian processes with spectrum ``1/(1 + (f τ)^{5/3})``.

    Parameters
    ----------
    rng : numpy Generator
    n : int
        Samples.
    dt_s : float
        Sampling interval, s.
    tau_s : float
        Correlation time (inverse spectral break), s.
    k : int
        Number of processes.
    normalise : {"record", "expected"}
        ``record`` (default): each process is shifted and scaled to exactly zero mean and unit
        variance over the ``n`` samples drawn, so every record has the same sample variance;
        ``expected``: scaled by the process's expected standard deviation only (a stationary
        Gaussian process of unit variance, whose sample mean and variance over the record vary from
        record to record, as a real record's do).

    Returns
    -------
    ndarray, shape (n, k)
    """
    if normalise not in ("record", "expected"):
        raise ValueError(f"normalise must be 'record' or 'expected', not {normalise!r}")
    m = 1 << int(np.ceil(np.log2(max(2 * n, 8))))
    f = np.fft.rfftfreq(m, dt_s)
    amp = 1.0 / np.sqrt(1.0 + (f * tau_s) ** (5.0 / 3.0))
    # "record": no zero-frequency term (the mean is removed below anyway); "expected": the zero-frequency
    # term at the spectrum's value there, with the variance of one bin (irfft keeps only Re X_0, hence √2),
    # else the record's mean would lack the variance of the slowest fluctuations (a period of m ≈ 2-3 n
    # samples without its constant term: about a third of the record mean's variance at m = 3n)
    amp[0] = np.sqrt(2.0) if normalise == "expected" else 0.0
    spec = (rng.standard_normal((k, f.size)) + 1j * rng.standard_normal((k, f.size))) * amp
    x = np.fft.irfft(spec, n=m, axis=-1)[:, :n]
    if normalise == "expected":
        # irfft: x_j = (1/m) [Re X_0 + Σ_{0<i<m/2} 2 Re(X_i e^{2πi ij/m}) + Re X_{m/2} (−1)^j] with
        # X_i = (a + ib) amp_i, a, b standard normal: the terms' variances are amp_0²/m², 4 amp_i²/m² and
        # amp_{m/2}²/m², the same at every j
        x /= np.sqrt((amp[0] ** 2 + 4.0 * np.sum(amp[1:-1] ** 2) + amp[-1] ** 2) / m ** 2)
    else:
        x = x - x.mean(axis=1, keepdims=True)
        x /= x.std(axis=1, keepdims=True)
    return x.T


def simulate_solar_wind(duration_s: float = 6 * 3600.0, rate_Hz: float = 1.0, field_nT: float = 5.0,
                        offset_nT: tuple[float, float, float] | np.ndarray = (0.8, -0.5, 1.2),
                        rotation: float = 0.6, compressibility: float = 0.02, noise_nT: float = 0.05,
                        correlation_time_s: float = 300.0, mean_direction: np.ndarray | None = None,
                        start: str = "2008-01-01T00:00:00", seed: int = 0, compression: str = "magnitude",
                        drift_nT_per_s: tuple[float, float, float] | np.ndarray | None = None,
                        step_nT: tuple[float, float, float] | np.ndarray | None = None,
                        step_at_s: float | None = None, normalise: str = "record") -> SolarWind:
    """Simulate solar-wind field data with a known zero offset.

    Parameters
    ----------
    duration_s : float
        Length, s.
    rate_Hz : float
        Sampling rate (SELENE LMAG: 32 Hz; 1 Hz averages are typical for offset work).
    field_nT : float
        Mean magnitude F₀, nT (about 5 nT at 1 AU).
    offset_nT : array_like, shape (3,)
        True offset, nT.
    rotation : float
        Angular amplitude ``a`` of the direction fluctuations (dimensionless; 0.6 ≈ Alfvénic).
    compressibility : float
        Relative rms of the magnitude, ``std F / F₀``.
    noise_nT : float
        White noise per component, nT.
    correlation_time_s : float
        Correlation time of the fluctuations, s.
    mean_direction : array_like, shape (3,), optional
        ``b₀``; default a random unit vector.
    start : str
        ISO 8601 time of the first sample.
    seed : int
        Random seed.
    compression : {"magnitude", "aligned"}
        ``magnitude``: ``F = F₀(1 + c ξ)`` along the instantaneous direction; ``aligned``: the
        compressive part ``F₀ c ξ b₀`` along the mean field.
    drift_nT_per_s : array_like, shape (3,), optional
        Linear offset drift, nT/s, zero at the middle of the record.
    step_nT : array_like, shape (3,), optional
        Offset step, nT, from ``step_at_s`` (default the middle of the record) on.
    step_at_s : float, optional
        Time of the step, s since the first sample.
    normalise : {"record", "expected"}
        How the fluctuation processes ``w`` and ``ξ`` are scaled (:func:`correlated_noise`):
        ``record`` (default) to exactly zero mean and unit variance over this record, ``expected``
        by their expected variance only (their sample variance over the record then varies from
        record to record, as in real data).

    Returns
    -------
    SolarWind
    """
    if compression not in ("magnitude", "aligned"):
        raise ValueError(f"compression must be 'magnitude' or 'aligned', not {compression!r}")
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate_Hz
    n = round(duration_s * rate_Hz)
    if mean_direction is None:
        v = rng.standard_normal(3)
    else:
        v = np.asarray(mean_direction, dtype=float)
    b0 = v / np.linalg.norm(v)
    w = correlated_noise(rng, n, dt, correlation_time_s, k=4, normalise=normalise)
    d = b0 + rotation * w[:, :3]
    bhat = d / np.linalg.norm(d, axis=1, keepdims=True)
    if compression == "aligned":
        b_true = field_nT * (bhat + compressibility * w[:, 3:4] * b0)
    else:
        b_true = bhat * (field_nT * (1.0 + compressibility * w[:, 3]))[:, None]
    off = np.asarray(offset_nT, dtype=float)
    sec = np.arange(n) * dt
    series = None
    if drift_nT_per_s is not None or step_nT is not None:
        series = np.broadcast_to(off, (n, 3)).copy()
        if drift_nT_per_s is not None:
            series += np.outer(sec - 0.5 * (n - 1) * dt, np.asarray(drift_nT_per_s, dtype=float))
        if step_nT is not None:
            t_step = 0.5 * n * dt if step_at_s is None else float(step_at_s)
            series[sec >= t_step] += np.asarray(step_nT, dtype=float)
    b_meas = b_true + (off if series is None else series) + noise_nT * rng.standard_normal((n, 3))
    time = np.datetime64(start, "ns") + (sec * 1e9).astype("timedelta64[ns]")
    params = dict(duration_s=duration_s, rate_Hz=rate_Hz, field_nT=field_nT, offset_nT=off.tolist(),
                  rotation=rotation, compressibility=compressibility, noise_nT=noise_nT,
                  correlation_time_s=correlation_time_s, mean_direction=b0.tolist(), seed=seed,
                  compression=compression)
    if normalise != "record":
        params["normalise"] = normalise
    if drift_nT_per_s is not None:
        params["drift_nT_per_s"] = np.asarray(drift_nT_per_s, dtype=float).tolist()
    if step_nT is not None:
        params["step_nT"] = np.asarray(step_nT, dtype=float).tolist()
        params["step_at_s"] = 0.5 * n * dt if step_at_s is None else float(step_at_s)
    return SolarWind(sec, time, b_meas, b_true, off, params, series)
