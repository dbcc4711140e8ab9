"""Pure numerics of the spin calibration (CONTRACT §8): the model, the spin phase, the harmonic fits.

Frames and signs
----------------
``B`` is the field in the despun frame (X, Y in the spin plane, Z along the spin axis, which is
also the sensor's nominal z axis); ``φ`` is the spin phase, the angle about +Z from X to the
sensor's x axis, growing for a spin about +Z.  The field in the frame that turns with the
spacecraft is ``s = Rz(−φ) B``::

    s_x =  cos φ B_X + sin φ B_Y,   s_y = −sin φ B_X + cos φ B_Y,   s_z = B_Z

and the sensor reads ``m = K s + O + noise`` with ``O`` (nT) added and::

    K = [[1,    0,    0],
         [k_yx, k_yy, 0],
         [k_zx, k_zy, 1]]

(x is the reference of gain and phase).  The corrected field is ``s = K⁻¹ (m − O)``, despun
``B = Rz(φ) s``.

What the spin makes observable
------------------------------
Write the despun spin-plane field as ``W = B_X + i B_Y``.  Then ``s_x + i s_y = e^{−iφ} W``, and
over a stretch of spin phase in which ``B`` is (nearly) constant::

    m_x = O_x + Re(X̃ e^{iφ}),   m_y = O_y + Re(Ỹ e^{iφ}),   m_z = O_z + B_Z + Re(Z̃ e^{iφ})

with the complex spin-tone amplitudes (``m = a + b cos φ + c sin φ`` gives ``X̃ = b − i c``)::

    X̃ = W̄,   Ỹ = g_y X̃,  g_y = k_yx + i k_yy,   Z̃ = g_z X̃,  g_z = k_zx + i k_zy.

So the DC of ``m_x`` and ``m_y`` in the spinning frame is ``O_x``, ``O_y``; the ratios of the spin
tones are the complex gains ``g_y``, ``g_z``; and ``O_z`` is mixed with the unknown ``B_Z``: the
spin does not see it.  The sensor's x axis is the phase and gain reference: an error of the x
channel's own gain or of the spin phase is not observable from one sensor and is not fitted.

The nuisance field is removed per *bin* (a whole number of spins holding at least
:data:`MIN_BIN_SAMPLES` samples) by least squares of each component on
``[1, cos φ, sin φ, τ, τ cos φ, τ sin φ]`` with ``τ`` the time from the bin's centre over its
length: the field may change linearly within a bin (a field that changes within a spin), the
sampling may be non-uniform and the bin may contain gaps (a bin whose phases do not cover the spin
is dropped by its conditioning).
"""

from __future__ import annotations

import numpy as np

from fluxcal.errors import InputError

__all__ = ["MIN_BIN_SAMPLES", "MIN_SPINS", "HarmonicBins", "apply_spin", "correct_spin", "despin",
           "harmonic_bins", "k_matrix", "spin_frame", "unwrap_phase"]

#: Fewest whole spins a file (and an interval) must hold.
MIN_SPINS = 5
#: Fewest samples in one bin of the harmonic fit (6 coefficients per component).
MIN_BIN_SAMPLES = 12
#: Largest phase step (degrees) taken as unambiguous between consecutive samples; a longer step is a gap,
#: bridged with the spin rate.
MAX_STEP_DEG = 150.0
#: Largest condition number of a bin's normal matrix (a bin whose phases miss part of the spin is dropped).
MAX_BIN_CONDITION = 1.0e4


def k_matrix(k_yx: float, k_yy: float, k_zx: float, k_zy: float) -> np.ndarray:
    """The matrix ``K`` of CONTRACT §8.

    Parameters
    ----------
    k_yx, k_yy, k_zx, k_zy : float
        Dimensionless.

    Returns
    -------
    ndarray, shape (3, 3)
        ``[[1, 0, 0], [k_yx, k_yy, 0], [k_zx, k_zy, 1]]``.

    Examples
    --------
    >>> k_matrix(0.01, 1.02, -0.003, 0.004).tolist()
    [[1.0, 0.0, 0.0], [0.01, 1.02, 0.0], [-0.003, 0.004, 1.0]]
    """
    return np.array([[1.0, 0.0, 0.0], [k_yx, k_yy, 0.0], [k_zx, k_zy, 1.0]])


def spin_frame(b_despun: np.ndarray, phase_rad: np.ndarray) -> np.ndarray:
    """``s = Rz(−φ) B``: a despun vector in the frame that turns with the spacecraft.

    Parameters
    ----------
    b_despun : ndarray, shape (N, 3), nT
    phase_rad : ndarray, shape (N,), rad

    Returns
    -------
    ndarray, shape (N, 3), nT
    """
    b = np.asarray(b_despun, dtype=float)
    c, s = np.cos(phase_rad), np.sin(phase_rad)
    return np.column_stack([c * b[:, 0] + s * b[:, 1], -s * b[:, 0] + c * b[:, 1], b[:, 2]])


def despin(s: np.ndarray, phase_rad: np.ndarray) -> np.ndarray:
    """``B = Rz(φ) s``: a spinning-frame vector in the despun frame (inverse of :func:`spin_frame`).

    Parameters
    ----------
    s : ndarray, shape (N, 3), nT
    phase_rad : ndarray, shape (N,), rad

    Returns
    -------
    ndarray, shape (N, 3), nT
    """
    s = np.asarray(s, dtype=float)
    c, sn = np.cos(phase_rad), np.sin(phase_rad)
    return np.column_stack([c * s[:, 0] - sn * s[:, 1], sn * s[:, 0] + c * s[:, 1], s[:, 2]])


def apply_spin(s: np.ndarray, k: np.ndarray, offset_nT: np.ndarray) -> np.ndarray:
    """The forward model ``m = K s + O`` (no noise).

    Parameters
    ----------
    s : ndarray, shape (N, 3), nT
        True field in the spinning frame.
    k : ndarray, shape (3, 3)
    offset_nT : ndarray, shape (3,), nT

    Returns
    -------
    ndarray, shape (N, 3), nT
    """
    return np.asarray(s, dtype=float) @ np.asarray(k, dtype=float).T + np.asarray(offset_nT, dtype=float)


def correct_spin(m: np.ndarray, k: np.ndarray, offset_nT: np.ndarray) -> np.ndarray:
    """The correction ``s = K⁻¹ (m − O)`` (inverse of :func:`apply_spin`).

    Parameters
    ----------
    m : ndarray, shape (N, 3), nT
    k : ndarray, shape (3, 3)
    offset_nT : ndarray, shape (3,), nT

    Returns
    -------
    ndarray, shape (N, 3), nT
    """
    d = np.asarray(m, dtype=float) - np.asarray(offset_nT, dtype=float)
    return np.linalg.solve(np.asarray(k, dtype=float), d.T).T


def unwrap_phase(seconds: np.ndarray, phase_deg: np.ndarray, source: str = "DATA",
                 row_offset: int = 2, row_label: str = "line") -> tuple[np.ndarray, float]:
    """Unwrap a spin phase given modulo 360° (or already unwrapped), across gaps.

    Consecutive samples closer than :data:`MAX_STEP_DEG` of spin are unwrapped by the principal
    value of their difference, which must be positive (the phase grows); a longer step (a gap) is
    bridged with the median spin rate.

    Parameters
    ----------
    seconds : ndarray, shape (N,), s
        Strictly increasing times.
    phase_deg : ndarray, shape (N,), degrees
    source : str
        The file, for error messages.
    row_offset : int
        Number of sample 0 in the file's own counting (2: the line of a CSV with a header; 0: a CDF record).
    row_label : str
        ``"line"`` (CSV) or ``"record"`` (CDF), for error messages.

    Returns
    -------
    phase_rad : ndarray, shape (N,)
        Unwrapped, strictly increasing, rad.
    rate_deg_s : float
        Median spin rate, degrees per second.

    Raises
    ------
    InputError
        A phase that does not grow, goes backwards, or is sampled fewer than about 2.4 times per spin.
    """
    t = np.asarray(seconds, dtype=float)
    p = np.asarray(phase_deg, dtype=float)
    dt = np.diff(t)
    d = np.mod(np.diff(p) + 180.0, 360.0) - 180.0
    rate = float(np.median(d / dt)) if d.size else 0.0
    if not rate > 0:
        raise InputError(source, "column 'spin_phase_deg'", "a spin phase that grows with time (a spin about +z)",
                         f"a median rate of {rate:.4g} deg/s", "give the spin phase in degrees, growing with time")
    short = dt * rate < MAX_STEP_DEG
    if not short.any():
        raise InputError(source, "column 'spin_phase_deg'", f"steps of less than {MAX_STEP_DEG:g} deg of spin "
                         "between consecutive samples (at least ~2.4 samples per spin)",
                         f"a median step of {float(np.median(dt)) * rate:.4g} deg")
    bad = np.flatnonzero(short & (d <= 0))
    if bad.size:
        i = int(bad[0])
        raise InputError(source, f"{row_label} {i + 1 + row_offset}, column 'spin_phase_deg'",
                         "a spin phase that grows from one sample to the next (a spin about +z, sampled at "
                         "least ~2.4 times per spin)",
                         f"{p[i + 1]:.6g} deg after {p[i]:.6g} deg {dt[i]:.6g} s earlier (it goes backwards)")
    step = d.copy()
    long = ~short
    if long.any():
        pred = rate * dt[long]
        turns = np.round((pred - d[long]) / 360.0)
        step[long] = d[long] + 360.0 * turns
        step[long] = np.where(step[long] > 0, step[long], step[long] + 360.0 * np.ceil(-step[long] / 360.0 + 1e-9))
    ph = np.deg2rad(np.concatenate([[p[0]], p[0] + np.cumsum(step)]))
    return ph, rate


class HarmonicBins:
    """Per-bin harmonic coefficients of the three components (see the module docstring).

    Attributes
    ----------
    t_s : ndarray, shape (J,), s
        Centre time of each bin kept.
    n : ndarray, shape (J,)
        Samples in each bin.
    dc : ndarray, shape (J, 3), nT
        The constant term of ``m_x, m_y, m_z`` at the bin centre.
    tone : ndarray, shape (J, 3), complex, nT
        ``X̃, Ỹ, Z̃ = b − i c`` of ``b cos φ + c sin φ`` at the bin centre.
    spins_per_bin : int
    dropped : int
        Bins dropped (too few samples, or phases not covering the spin).
    """

    def __init__(self, t_s: np.ndarray, n: np.ndarray, dc: np.ndarray, tone: np.ndarray, spins_per_bin: int,
                 dropped: int) -> None:
        self.t_s, self.n, self.dc, self.tone = t_s, n, dc, tone
        self.spins_per_bin, self.dropped = spins_per_bin, dropped


def harmonic_bins(seconds: np.ndarray, phase_rad: np.ndarray, m: np.ndarray,
                  spins_per_bin: int | None = None) -> HarmonicBins:
    """Fit ``[1, cos φ, sin φ, τ, τ cos φ, τ sin φ]`` to each component in each bin of whole spins.

    Parameters
    ----------
    seconds : ndarray, shape (N,), s
    phase_rad : ndarray, shape (N,), rad
        Unwrapped spin phase (:func:`unwrap_phase`).
    m : ndarray, shape (N, 3), nT
        Sensor readings.
    spins_per_bin : int, optional
        Default: the fewest whole spins that hold :data:`MIN_BIN_SAMPLES` samples at the median rate.

    Returns
    -------
    HarmonicBins
    """
    t = np.asarray(seconds, dtype=float)
    ph = np.asarray(phase_rad, dtype=float)
    m = np.asarray(m, dtype=float)
    turns = (ph - ph[0]) / (2 * np.pi)
    if spins_per_bin is None:
        per_spin = t.size / max(turns[-1], 1e-300)
        spins_per_bin = int(max(1, np.ceil(MIN_BIN_SAMPLES / max(per_spin, 1e-300))))
    idx = np.floor(turns / spins_per_bin).astype(np.int64)
    starts = np.concatenate([[0], np.flatnonzero(np.diff(idx)) + 1])
    counts = np.diff(np.concatenate([starts, [t.size]]))
    t0 = np.add.reduceat(t, starts) / counts
    t_lo = np.minimum.reduceat(t, starts)
    t_hi = np.maximum.reduceat(t, starts)
    length = np.repeat(np.maximum(t_hi - t_lo, 1e-9), counts)
    tau = (t - np.repeat(t0, counts)) / length
    c, s = np.cos(ph), np.sin(ph)
    a = np.column_stack([np.ones_like(t), c, s, tau, tau * c, tau * s])
    g = np.add.reduceat(a[:, :, None] * a[:, None, :], starts, axis=0)      # (J, 6, 6)
    r = np.add.reduceat(a[:, :, None] * m[:, None, :], starts, axis=0)      # (J, 6, 3)
    ok = counts >= MIN_BIN_SAMPLES
    # conditioning of the normal matrix (scale-free: the columns are O(1)); a bin missing part of the spin
    ev = np.linalg.eigvalsh(np.where(ok[:, None, None], g, np.eye(6)))
    ok &= ev[:, 0] > ev[:, -1] / MAX_BIN_CONDITION
    coef = np.linalg.solve(g[ok], r[ok])                                    # (J', 6, 3)
    dc = coef[:, 0, :]
    tone = coef[:, 1, :] - 1j * coef[:, 2, :]
    return HarmonicBins(t0[ok], counts[ok], dc, tone, int(spins_per_bin), int((~ok).sum()))
