"""Fitting the spin calibration of CONTRACT §8 per interval, with honest uncertainties.

Equations (frames, signs and the harmonic bins: :mod:`fluxcal.spin.model`).  Each bin ``j`` of
whole spins gives the DC terms ``a_j = (a_x, a_y)`` and the complex spin tones ``X̃_j, Ỹ_j, Z̃_j``.
Per interval:

* spin-plane offsets: ``O_x = mean_j a_x,j``, ``O_y = mean_j a_y,j`` — the DC of the x and y
  channels in the spinning frame (the despun field reaches them only through its fluctuations at
  the spin frequency, which are the noise of this mean);
* complex gains by least squares over the bins, ``g = Σ X̃̄_j Ỹ_j / Σ |X̃_j|²`` (and the same for
  ``Z̃``), i.e. the real problem ``[Re Ỹ; Im Ỹ] = [[Re X̃, −Im X̃], [Im X̃, Re X̃]] [k_yx; k_yy]``;
* ``O_z`` from the natural field: ``m`` corrected with the fitted ``K`` and ``(O_x, O_y, 0)``,
  despun, and given to :func:`fluxcal.natural.davis_smith.estimate_offsets` (Belcher's
  variance-of-magnitude, automatic interval selection); its z component is ``O_z``.

Uncertainties.  Solar-wind fluctuations at the spin frequency (and twice it) are the noise of the
bins and are correlated from bin to bin; the sigmas are sandwich covariances whose long-run score
covariance comes from :func:`fluxcal.natural._longrun.long_run_covariance` (white when the
residuals pass a Ljung–Box test, else the exact AR(1) sandwich, or the batch spread when the
residuals have long memory), the machinery of the scalar calibration.  ``O_z``'s sigma is that of
``estimate_offsets`` (the scatter of its intervals).  The seeded Monte Carlo coverage of every
parameter is in ``benchmarks/spin_coverage.py`` and ``tests/unit/test_spin_coverage.py``.

What the data do not determine is named and given no number: the four ``k`` when the spin-plane
field is too weak for a gain sigma below :data:`MAX_SIGMA_K`; ``O_z`` when no interval of the
corrected field rotates at nearly constant magnitude (or fewer than 4 do); everything when an
interval holds fewer than :data:`MIN_BINS` bins.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fluxcal.errors import InputError
from fluxcal.natural import long_run_covariance
from fluxcal.spin.model import MIN_SPINS, correct_spin, despin, harmonic_bins, k_matrix, unwrap_phase

__all__ = ["K_NAMES", "MAX_SIGMA_K", "MIN_BINS", "NAMES", "SpinFit", "SpinInterval", "fit_spin",
           "fit_spin_interval"]

#: Names of the offsets and the matrix elements (CONTRACT §8).
NAMES = ("x", "y", "z", "k_yx", "k_yy", "k_zx", "k_zy")
K_NAMES = ("k_yx", "k_yy", "k_zx", "k_zy")
#: Fewest bins of whole spins an interval needs for any estimate (below 32 the long-run covariance cannot test
#: the residuals for correlation, and a white sigma would be a confident number without evidence).
MIN_BINS = 32
#: Largest one-sigma of a complex gain (dimensionless) reported as determined.
MAX_SIGMA_K = 0.05


@dataclass(frozen=True)
class SpinInterval:
    """The spin calibration of one interval.

    Attributes
    ----------
    start, end : numpy.datetime64
        First and last sample (UTC).
    n_samples, n_spins : int
    spin_period_s : float
        Mean spin period over the interval, s.
    values : dict of str to float
        ``x, y, z`` (nT) and ``k_yx, k_yy, k_zx, k_zy``; NaN where undetermined.
    sigmas : dict of str to float
        One standard deviation of each; NaN where undetermined.
    determined, undetermined : tuple of str
    sigma_method : str
        How the sigmas were obtained (per group of parameters).
    notes : tuple of str
        Why a parameter is undetermined, and other remarks.
    """

    start: np.datetime64
    end: np.datetime64
    n_samples: int
    n_spins: int
    spin_period_s: float
    values: dict[str, float]
    sigmas: dict[str, float]
    determined: tuple[str, ...]
    undetermined: tuple[str, ...]
    sigma_method: str
    notes: tuple[str, ...] = ()

    @property
    def k(self) -> np.ndarray:
        """``K`` with undetermined elements at their nominal values (1 for k_yy, else 0), shape (3, 3)."""
        v = {n: (self.values[n] if np.isfinite(self.values[n]) else (1.0 if n == "k_yy" else 0.0)) for n in K_NAMES}
        return k_matrix(v["k_yx"], v["k_yy"], v["k_zx"], v["k_zy"])

    @property
    def offset_nT(self) -> np.ndarray:
        """``(O_x, O_y, O_z)`` with undetermined elements at 0, shape (3,), nT."""
        return np.array([self.values[n] if np.isfinite(self.values[n]) else 0.0 for n in ("x", "y", "z")])

    def to_dict(self) -> dict:
        """The interval as SPIN.json writes it (CONTRACT §8); undetermined values are null."""
        def num(v: float) -> float | None:
            return float(v) if np.isfinite(v) else None

        def iso(t: np.datetime64) -> str:
            return str(np.datetime_as_string(t.astype("datetime64[ns]"), unit="ns")) + "Z"

        return {
            "start": iso(self.start), "end": iso(self.end), "n_samples": int(self.n_samples),
            "n_spins": int(self.n_spins), "spin_period_s": float(self.spin_period_s),
            "offset_nT": {n: num(self.values[n]) for n in ("x", "y", "z")},
            "offset_sigma_nT": {n: num(self.sigmas[n]) for n in ("x", "y", "z")},
            "matrix": {n: num(self.values[n]) for n in K_NAMES},
            "matrix_sigma": {n: num(self.sigmas[n]) for n in K_NAMES},
            "determined": list(self.determined), "undetermined": list(self.undetermined),
            "sigma_method": self.sigma_method,
            "notes": list(self.notes),
        }


@dataclass(frozen=True)
class SpinFit:
    """The spin calibration of a file: its intervals and the settings.

    Attributes
    ----------
    intervals : tuple of SpinInterval
    interval_hours : float or None
    oz_interval_s : float
        Interval length of the natural-field fit of ``O_z``, s.
    source : str
    """

    intervals: tuple[SpinInterval, ...]
    interval_hours: float | None
    oz_interval_s: float
    source: str = "DATA"

    def to_dict(self, instrument: str, version: str) -> dict:
        """SPIN.json (CONTRACT §8)."""
        return {"instrument": instrument, "fluxcal_version": version,
                "method": ("spin-tone harmonic fit per bin of whole spins (DC and complex spin-tone ratios, "
                           "m = K s + O), O_z by the Belcher natural-field fit of the corrected, despun field"),
                "model": "m = K s + O, s = Rz(-phi) B; K = [[1,0,0],[k_yx,k_yy,0],[k_zx,k_zy,1]]; offsets added, nT",
                "interval_hours": self.interval_hours, "oz_interval_s": self.oz_interval_s,
                "intervals": [iv.to_dict() for iv in self.intervals]}


def _mean_sigma(e: np.ndarray) -> tuple[float, float, str]:
    """Mean of a bin series and its sigma from the long-run variance of its scores."""
    mu = float(e.mean())
    lr = long_run_covariance(np.ones((e.size, 1)), e - mu)
    return mu, float(np.sqrt(lr.s[0, 0]) / e.size), lr.method


def _ratio_sigma(h: np.ndarray, denom: float) -> tuple[float, str]:
    """Sigma of an estimate whose error is ``Σ_j h_j / denom`` (``h`` the per-bin scores, mean zero)."""
    lr = long_run_covariance(np.ones((h.size, 1)), h, dof=max(h.size - 2, 1))
    return float(np.sqrt(lr.s[0, 0]) / abs(denom)), lr.method


def _gains(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[dict[str, float], dict[str, float], str]:
    """The four ``k`` with their sigmas by the moments of the spin tones (module docstring of ``fit``).

    Per bin ``X̃ = W̄ + V``, ``Ỹ = g_y W̄ + ḡ_y V``, ``Z̃ = g_z W̄ + ḡ_z V + (B_Z's spin-frequency part)``,
    with ``V`` the despun field's content at twice the spin frequency, uncorrelated with ``W̄``.  Least
    squares of ``Ỹ`` on ``X̃`` would be biased by ``(ḡ − g) E|V|² / E|X̃|²``; the moments are not::

        E X̃̄ Ỹ = k_yx (σ_W² + σ_V²) + i k_yy (σ_W² − σ_V²),   E|Ỹ|² = |g_y|² E|X̃|²
        E X̃̄ Z̃ = k_zx (σ_W² + σ_V²) + i k_zy (σ_W² − σ_V²)

    so ``k_yx = Re ΣX̃̄Ỹ / Σ|X̃|²``, ``k_yy = sqrt(Σ|Ỹ|²/Σ|X̃|² − k_yx²)``, ``k_zx = Re ΣX̃̄Z̃ / Σ|X̃|²``,
    ``k_zy = k_yy Im ΣX̃̄Z̃ / Im ΣX̃̄Ỹ``.  (Instrument noise adds ``σ_n²`` to ``E|X̃|²`` and ``E|Ỹ|²``:
    a relative bias of ``σ_n² / E|X̃|²`` on ``k_yy``, second order and far below the sigmas.)  Each
    sigma is the delta method on the per-bin scores, their long-run variance from
    :func:`fluxcal.natural.long_run_covariance`.
    """
    xx = np.abs(x) ** 2
    sx = float(np.sum(xx))
    xy = np.conj(x) * y
    xz = np.conj(x) * z
    kyx = float(np.sum(xy.real)) / sx
    q = float(np.sum(np.abs(y) ** 2)) / sx
    kyy = float(np.sqrt(max(q - kyx ** 2, 0.0)))
    kzx = float(np.sum(xz.real)) / sx
    cy = float(np.sum(xy.imag))
    r = float(np.sum(xz.imag)) / cy
    kzy = kyy * r
    h_a = (xy.real - kyx * xx) / sx
    h_b = ((np.abs(y) ** 2 - q * xx) / sx - 2.0 * kyx * h_a) / (2.0 * kyy)
    h_zx = (xz.real - kzx * xx) / sx
    h_zy = r * h_b + kyy * (xz.imag - r * xy.imag) / cy
    vals = {"k_yx": kyx, "k_yy": kyy, "k_zx": kzx, "k_zy": kzy}
    sig: dict[str, float] = {}
    how = []
    for name, h in (("k_yx", h_a), ("k_yy", h_b), ("k_zx", h_zx), ("k_zy", h_zy)):
        sig[name], m = _ratio_sigma(h, 1.0)
        how.append(f"{name}: {m}")
    return vals, sig, ", ".join(how)


def fit_spin_interval(time: np.ndarray, seconds: np.ndarray, phase_rad: np.ndarray, m: np.ndarray,
                      oz_interval_s: float = 600.0, spins_per_bin: int | None = None) -> SpinInterval:
    """Fit one interval (the equations of the module docstring).

    Parameters
    ----------
    time : ndarray, shape (N,), datetime64[ns]
    seconds : ndarray, shape (N,), s
    phase_rad : ndarray, shape (N,), rad
        Unwrapped spin phase (:func:`fluxcal.spin.model.unwrap_phase`).
    m : ndarray, shape (N, 3), nT
        Sensor readings, spinning frame.
    oz_interval_s : float
        Interval length of the natural-field fit of ``O_z``, s.
    spins_per_bin : int, optional
        See :func:`fluxcal.spin.model.harmonic_bins`.

    Returns
    -------
    SpinInterval
    """
    nan = float("nan")
    values = dict.fromkeys(NAMES, nan)
    sigmas = dict.fromkeys(NAMES, nan)
    notes: list[str] = []
    methods: list[str] = []
    n_spins = int((phase_rad[-1] - phase_rad[0]) // (2 * np.pi))
    period = float(2 * np.pi * (seconds[-1] - seconds[0]) / (phase_rad[-1] - phase_rad[0]))
    bins = harmonic_bins(seconds, phase_rad, m, spins_per_bin)
    nb = bins.t_s.size
    if nb < MIN_BINS or n_spins < MIN_SPINS:
        notes.append(f"{n_spins} spins in {nb} usable bins of {bins.spins_per_bin} spin(s): at least {MIN_SPINS} "
                     f"spins and {MIN_BINS} bins are needed")
    else:
        for i, name in enumerate(("x", "y")):
            mu, sd, how = _mean_sigma(bins.dc[:, i])
            values[name], sigmas[name] = mu, sd
            methods.append(f"O_{name}: {how}")
        xt = bins.tone[:, 0]
        rms = float(np.sqrt(np.mean(np.abs(xt) ** 2)))
        kv, ks, how = _gains(xt, bins.tone[:, 1], bins.tone[:, 2])
        for names in (("k_yx", "k_yy"), ("k_zx", "k_zy")):
            sd = np.array([ks[n] for n in names])
            if np.all(np.isfinite(sd)) and float(sd.max()) <= MAX_SIGMA_K and kv["k_yy"] > 0:
                for n in names:
                    values[n], sigmas[n] = kv[n], ks[n]
            else:
                notes.append(f"{', '.join(names)}: the spin-plane field (rms {rms:.3g} nT) gives a sigma of "
                             f"{float(np.nanmax(sd)):.3g} (more than {MAX_SIGMA_K:g})")
        methods.append(how)
        values["z"], sigmas["z"], note = _offset_z(seconds, phase_rad, m, values, sigmas, oz_interval_s)
        if note:
            notes.append(note)
        else:
            methods.append("O_z: scatter of the natural-field intervals (estimate_offsets, belcher)")
    if bins.dropped:
        notes.append(f"{bins.dropped} bin(s) dropped (fewer than the samples needed, or phases not covering the spin)")
    det = tuple(n for n in NAMES if np.isfinite(values[n]))
    und = tuple(n for n in NAMES if not np.isfinite(values[n]))
    how = "; ".join(methods) if methods else "none (nothing determined)"
    return SpinInterval(time[0], time[-1], int(m.shape[0]), n_spins, period, values, sigmas, det, und,
                        "sandwich with the long-run score covariance of the bin residuals (fluxcal.natural "
                        f"long_run_covariance): {how}", tuple(notes))


def _offset_z(seconds: np.ndarray, phase_rad: np.ndarray, m: np.ndarray, values: dict[str, float],
              sigmas: dict[str, float], interval_s: float) -> tuple[float, float, str]:
    """``O_z`` by the natural field on the corrected, despun data, or NaN with the reason."""
    from fluxcal.natural.davis_smith import estimate_offsets

    kv = {n: (values[n] if np.isfinite(values[n]) else (1.0 if n == "k_yy" else 0.0)) for n in K_NAMES}
    k = k_matrix(kv["k_yx"], kv["k_yy"], kv["k_zx"], kv["k_zy"])
    b = despin(correct_spin(m, k, np.array([values["x"], values["y"], 0.0])), phase_rad)
    if seconds[-1] - seconds[0] < 4 * interval_s:
        return float("nan"), float("nan"), (f"z: the interval spans {seconds[-1] - seconds[0]:.0f} s, fewer than 4 "
                                             f"natural-field intervals of {interval_s:g} s")
    try:
        res = estimate_offsets(seconds, b, interval_s=interval_s, method="belcher")
    except InputError as exc:
        return float("nan"), float("nan"), f"z: the natural field does not fix it ({exc.found})"
    if res.status != "ok":
        return float("nan"), float("nan"), f"z: the natural field does not fix it ({res.message})"
    # the natural-field intervals are consecutive windows of a wind whose correlation time may exceed them:
    # their scatter then underestimates the error of their mean; inflate by the AR(1) factor (1 + ρ)/(1 − ρ)
    # of the sequence of interval estimates (ρ its lag-1 autocorrelation, clipped to [0, 0.9])
    z = np.array([res.intervals[i].offset_nT[2] for i in res.used])
    rho = 0.0
    if z.size >= 4:
        dz = z - z.mean()
        rho = float(np.clip(np.sum(dz[1:] * dz[:-1]) / max(float(np.sum(dz * dz)), 1e-300), 0.0, 0.9))
    var = float(res.sigma_nT[2]) ** 2 * (1 + rho) / (1 - rho)
    var += _propagated_oz_variance(seconds, phase_rad, m, k, values, sigmas, b, res)
    return float(res.offset_nT[2]), float(np.sqrt(var)), ""


def _propagated_oz_variance(seconds: np.ndarray, phase_rad: np.ndarray, m: np.ndarray, k: np.ndarray,
                            values: dict[str, float], sigmas: dict[str, float], b: np.ndarray, res: Any) -> float:
    """Variance of ``O_z`` from the uncertainties of ``O_x, O_y`` and the ``k`` it was corrected with.

    A gain or pick-up error makes ``|B|`` depend on the field's direction, which the natural-field fit
    reads as an offset.  Linearised: per interval the Belcher condition moves by
    ``δO = lstsq(û − ⟨û⟩, û·δB − ⟨û·δB⟩)`` for a change ``δB`` of the corrected, despun field, and the
    combined ``O_z`` (the unweighted mean of the intervals used) by the mean of these; ``δB`` per
    parameter from ``s = K⁻¹ (m − O)``: ``∂s/∂k = −K⁻¹ (∂K/∂k) s``, ``∂s/∂O_j = −K⁻¹ e_j``.
    """
    from fluxcal.natural import split_intervals

    kinv = np.linalg.inv(k)
    s = kinv @ (m - np.array([values["x"], values["y"], 0.0])).T                   # (3, N)
    pos = {"k_yx": (1, 0), "k_yy": (1, 1), "k_zx": (2, 0), "k_zy": (2, 1)}
    derivs = {}
    for n, (r, c) in pos.items():
        if np.isfinite(sigmas[n]):
            dk = np.zeros((3, 3))
            dk[r, c] = 1.0
            derivs[n] = despin((-kinv @ dk @ s).T, phase_rad)
    for j, n in enumerate(("x", "y")):
        if np.isfinite(sigmas[n]):
            derivs[n] = despin(np.tile(-kinv[:, j], (m.shape[0], 1)), phase_rad)
    if not derivs:
        return 0.0
    parts = split_intervals(seconds, res.interval_s)
    g = dict.fromkeys(derivs, 0.0)
    for i in res.used:
        idx = parts[i]
        d = b[idx] - res.intervals[i].offset_nT
        u = d / np.linalg.norm(d, axis=1, keepdims=True)
        du = u - u.mean(axis=0)
        for n, db in derivs.items():
            dm = np.sum(u * db[idx], axis=1)
            g[n] += float(np.linalg.lstsq(du, dm - dm.mean(), rcond=None)[0][2]) / len(res.used)
    return float(sum((g[n] * sigmas[n]) ** 2 for n in g))


def fit_spin(time: np.ndarray, phase_deg: np.ndarray, m: np.ndarray, interval_hours: float | None = None,
             oz_interval_s: float = 600.0, source: str = "DATA", row_offset: int = 2,
             row_label: str = "line", elapsed_s: np.ndarray | None = None) -> SpinFit:
    """Fit the spin calibration of one sensor, per interval.

    Parameters
    ----------
    time : ndarray, shape (N,), datetime64[ns]
        Strictly increasing sample times (UTC).
    phase_deg : ndarray, shape (N,), degrees
        Spin phase: the angle about +z from the despun X axis to the sensor's x axis, growing with time.
    m : ndarray, shape (N, 3), nT
        The sensor's calibrated output in its (spinning) frame.
    interval_hours : float, optional
        Interval length; default the whole file.
    oz_interval_s : float
        Interval length of the natural-field fit of ``O_z``, s.
    source : str
        The file, for error messages.
    row_offset, row_label : int, str
        How the file counts its samples, for error messages (:func:`fluxcal.spin.model.unwrap_phase`).
    elapsed_s : ndarray, shape (N,), s, optional
        SI seconds since the first sample (:meth:`fluxcal.spin.SpinData.elapsed_s`: a leap second inside
        the data counted); default ``time`` minus its first element (UTC ns, exact where the data hold no
        leap second).

    Returns
    -------
    SpinFit

    Raises
    ------
    InputError
        A spin phase that does not grow or goes backwards, fewer than :data:`MIN_SPINS` spins.
    """
    t = np.asarray(time).astype("datetime64[ns]")
    sec = (t - t[0]).astype(np.int64).astype(float) * 1e-9 if elapsed_s is None else np.asarray(elapsed_s, float)
    if sec.shape != t.shape:
        raise ValueError(f"elapsed_s has shape {sec.shape}, time {t.shape}")
    ph, _ = unwrap_phase(sec, phase_deg, source, row_offset, row_label)
    spins = (ph[-1] - ph[0]) / (2 * np.pi)
    if spins < MIN_SPINS:
        raise InputError(source, "column 'spin_phase_deg'", f"at least {MIN_SPINS} whole spins",
                         f"{spins:.3g} spins", "give a longer stretch of data")
    if interval_hours is None:
        parts = [np.arange(sec.size)]
    else:
        if not (np.isfinite(interval_hours) and interval_hours > 0):
            raise InputError("--interval-hours", None, "a positive number of hours", repr(interval_hours))
        k = np.floor(sec / (3600.0 * interval_hours)).astype(np.int64)
        parts = np.split(np.arange(sec.size), np.flatnonzero(np.diff(k)) + 1)
    m = np.asarray(m, dtype=float)
    out = [fit_spin_interval(t[i], sec[i], ph[i], m[i], oz_interval_s) for i in parts if i.size >= 2]
    return SpinFit(tuple(out), interval_hours, float(oz_interval_s), source)
