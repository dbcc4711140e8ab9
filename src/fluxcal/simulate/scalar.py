"""Simulated scalar-calibration data: a vector magnetometer and a scalar reference.

The true field turns through large angles (a spinning, orbiting spacecraft in a planetary
field): its direction follows a smooth random path that covers the sphere and its magnitude
varies between ``f_min_nT`` and ``f_max_nT``.  Readings follow the inverse of the model of
:mod:`fluxcal.natural.scalar`::

    r = S⁻¹ E(ε) B + O + n_vec,        F = |B| + n_scalar
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from fluxcal.natural.scalar import PARAMETER_NAMES, invert_scalar_calibration
from fluxcal.simulate.solarwind import correlated_noise, write_vector_csv

__all__ = ["DEFAULT_TRUTH", "ScalarData", "ar1_noise", "simulate_scalar"]

#: Default true parameters (order of PARAMETER_NAMES; angles in degrees).
DEFAULT_TRUTH = (1.002, 0.9985, 1.0011, 3.5, -2.0, 5.0, 0.12, -0.08, 0.05)


@dataclass(frozen=True)
class ScalarData:
    """Simulated readings, reference and truth.

    Attributes
    ----------
    seconds : ndarray, shape (N,), s
    time : ndarray, shape (N,), datetime64[ns]
    r : ndarray, shape (N, 3), nT
        Vector readings.
    f : ndarray, shape (N,), nT
        Scalar reference.
    b_true : ndarray, shape (N, 3), nT
    truth : dict of str to float
        True parameters by name.
    params : dict
        Simulation settings.
    """

    seconds: np.ndarray
    time: np.ndarray
    r: np.ndarray
    f: np.ndarray
    b_true: np.ndarray
    truth: dict[str, float]
    params: dict

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write ``time, bx, by, bz, f`` (the contract's §6 input), atomically."""
        write_vector_csv(path, self.time, self.r, self.f)


def ar1_noise(rng: np.random.Generator, shape: tuple[int, ...], rho: float) -> np.ndarray:
    """Unit-variance stationary AR(1) noise along the first axis: ``n_t = ρ n_{t−1} + sqrt(1 − ρ²) w_t``.

    Parameters
    ----------
    rng : numpy Generator
    shape : tuple of int
        ``(N, ...)``; the process runs along axis 0, independent along the others.
    rho : float
        Lag-1 correlation, ``−1 < ρ < 1`` (0: white).

    Returns
    -------
    ndarray of the given shape
    """
    w = rng.standard_normal(shape)
    if rho == 0.0:
        return w
    if not -1.0 < rho < 1.0:
        raise ValueError(f"noise_rho must be in (-1, 1), got {rho}")
    from scipy.signal import lfilter

    w[1:] *= np.sqrt(1.0 - rho ** 2)
    return lfilter([1.0], [1.0, -rho], w, axis=0)


def simulate_scalar(n: int = 2000, truth: tuple[float, ...] | np.ndarray = DEFAULT_TRUTH, f_min_nT: float = 20000.0,
                    f_max_nT: float = 50000.0, noise_nT: float = 0.1, scalar_noise_nT: float = 0.05,
                    rate_Hz: float = 0.1, turns: float = 20.0, start: str = "2003-01-01T00:00:00",
                    seed: int = 0, noise_rho: float = 0.0) -> ScalarData:
    """Simulate scalar-calibration data with large rotations of the field.

    Parameters
    ----------
    n : int
        Samples.
    truth : array_like, shape (9,)
        True parameters in the order of PARAMETER_NAMES (angles in degrees).
    f_min_nT, f_max_nT : float
        Range of the field magnitude, nT.
    noise_nT : float
        White noise per vector component, nT.
    scalar_noise_nT : float
        White noise of the scalar reference, nT.
    rate_Hz : float
        Sampling rate.
    turns : float
        Correlation scale of the direction path: about this many independent directions.
    start : str
        ISO 8601 time of the first sample.
    seed : int
    noise_rho : float
        Lag-1 correlation of both noises: AR(1) processes ``n_t = ρ n_{t−1} + sqrt(1 − ρ²) w_t``
        (stationary, the given standard deviations); 0 is white noise.

    Returns
    -------
    ScalarData
    """
    rng = np.random.default_rng(seed)
    dt = 1.0 / rate_Hz
    tau = n * dt / max(turns, 1.0)
    w = correlated_noise(rng, n, dt, tau, k=4)
    u = w[:, :3] / np.linalg.norm(w[:, :3], axis=1, keepdims=True)
    mag = f_min_nT + (f_max_nT - f_min_nT) * 0.5 * (1.0 + np.tanh(w[:, 3]))
    b = u * mag[:, None]
    p = np.asarray(truth, dtype=float)
    r = invert_scalar_calibration(p, b) + noise_nT * ar1_noise(rng, (n, 3), noise_rho)
    f = np.linalg.norm(b, axis=1) + scalar_noise_nT * ar1_noise(rng, (n,), noise_rho)
    sec = np.arange(n) * dt
    time = np.datetime64(start, "ns") + (sec * 1e9).astype("timedelta64[ns]")
    params = dict(n=n, f_min_nT=f_min_nT, f_max_nT=f_max_nT, noise_nT=noise_nT, scalar_noise_nT=scalar_noise_nT,
                  rate_Hz=rate_Hz, turns=turns, seed=seed, noise_rho=noise_rho)
    return ScalarData(sec, time, r, f, b, dict(zip(PARAMETER_NAMES, p.tolist(), strict=True)), params)
