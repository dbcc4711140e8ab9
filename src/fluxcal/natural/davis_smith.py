"""Zero offsets in flight from the natural field (Davis–Smith family of methods).

Measurement model (all vectors in the frame of the input data, nT)::

    B_meas(t) = B_true(t) + O + noise,        B_true = B_meas − O  (the offset is subtracted)

In the solar wind the field rotates (Alfvénic fluctuations) while its magnitude stays nearly
constant, so within a suitable interval ``|B_meas − O|`` is almost constant and ``O`` is the
vector that makes it so:

* ``davis-smith`` (Davis & Smith 1968, as used by Belcher & Davis 1971 and compared by
  Leinweber et al. 2008): minimise the variance of ``|B − O|²``.  Because
  ``|B − O|² = |B|² − 2 B·O + |O|²`` this is linear in ``O``::

      O = ½ C⁻¹ cov(B, |B|²),        C = cov(B, B)  (3 x 3)

* ``belcher`` (variance of the magnitude, Belcher 1973 style): minimise the variance of
  ``|B − O|`` itself by Gauss–Newton, started from the Davis–Smith solution; each step solves
  ``δO = cov(b̂)⁻¹ cov(b̂, |B − O|)`` with ``b̂ = (B − O)/|B − O|``.

Intervals are selected automatically: windows of ``interval_s`` seconds whose field direction
changes in all three directions (``sqrt(λ_min(C)) / ⟨|B|⟩ ≥ min_rotation``) and whose
magnitude, after the interval's own fit, stays nearly constant
(``std|B − O_i| / ⟨|B − O_i|⟩ ≤ max_compressibility``).  Each interval gives an estimate with
a covariance from a batch-means sandwich (the residuals are correlated in time); intervals
further than 5 MAD from the median are rejected; the rest are combined by their unweighted mean,
whose covariance is the sample covariance of the interval estimates over ``n`` (times the
Student-t factor ``(n−1)/(n−3)``) — honest whatever the per-interval sigmas, as long as the
intervals are longer than the correlation time (checked by seeded Monte Carlo in the tests).
With fewer than 4 intervals an inverse-covariance weighted mean with Birge-ratio inflation is
used and the status says so.

Bias: Davis–Smith is biased when magnitude fluctuations are present, because ``B = F b̂`` makes
``cov(B, F²) ≈ 2 F₀ var(F) ⟨b̂⟩ ≠ 0``; the estimate is pulled along the mean field by about
``F₀ c² / λ``.  The ``belcher`` condition ``cov(b̂, |B − O|) = 0`` holds for the true offset when
the magnitude is independent of the direction, so it is the default (see
docs/paper-reproduction.md, Natural-field calibration, for the Monte Carlo evidence).
Aligned compression: when the compressive part is a vector ``δ(t)`` along a fixed direction (the
mean field, slow-mode-like) rather than a change of the magnitude along the instantaneous
direction, the measured direction ``b̂`` tilts with ``δ``, so ``cov(b̂, |B − O|) ≠ 0`` at the true
offset, and Belcher's fit takes that for an offset along the direction.  With ``Q`` the anisotropic
part of ``E[δδᵀ]`` (``Q ∝ I`` gives no bias), ``E[(|B − O| − F₀)² | b̂] = b̂ᵀQb̂ + const``: the variance
of the magnitude depends on the direction.  So each Belcher interval regresses its squared
magnitude residuals on the five traceless quadratics of ``b̂``, builds ``Q`` from them and subtracts
the predicted bias ``cov(b̂)⁻¹ [⟨Q b̂ − (b̂ᵀQb̂) b̂⟩ − ½ cov(b̂, b̂ᵀQb̂)] / F₀`` (first term: the tilt of
``b̂`` against ``δ·b̂``; second: ``|B − O|`` grows by ``|δ_⊥|²/2F₀``), see
:func:`aligned_compression_bias`; the correction is reported per interval (``compression_bias_nT``).

Drifts and steps: the offsets of the intervals kept are tested for a linear trend and for a
single step (:func:`stationarity_test`); a significant one sets the status to ``"drift"`` or
``"step"`` and the result carries the evidence and a time-resolved product.

The seed paper (Shimizu et al. 2008, Earth Planets Space 60, 353–363) has no equations for this;
the SELENE team used a Davis–Smith method in flight (Takahashi et al. 2009).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from fluxcal._results import covariance_by_name
from fluxcal.errors import InputError

__all__ = [
    "METHODS",
    "IntervalEstimate",
    "OffsetResult",
    "Stationarity",
    "aligned_compression_bias",
    "belcher_offset",
    "davis_smith_offset",
    "estimate_offsets",
    "interval_offset",
    "split_intervals",
    "stationarity_test",
]

METHODS = ("davis-smith", "belcher")


def davis_smith_offset(b: np.ndarray) -> np.ndarray:
    """Davis–Smith offset of one interval: minimise ``var(|B − O|²)``.

    Parameters
    ----------
    b : ndarray, shape (..., N, 3), nT
        Measured field of one interval (or a stack of intervals of equal length).

    Returns
    -------
    ndarray, shape (..., 3), nT
        The offset ``O`` (subtracted: ``B_true = B − O``).
    """
    b = np.asarray(b, dtype=float)
    db = b - b.mean(axis=-2, keepdims=True)
    u = np.sum(b * b, axis=-1)
    du = u - u.mean(axis=-1, keepdims=True)
    c = np.einsum("...ni,...nj->...ij", db, db)
    g = np.einsum("...ni,...n->...i", db, du)
    return 0.5 * np.linalg.solve(c, g[..., None])[..., 0]


#: A Belcher iteration whose last step is below this (nT, far below any fluxgate's resolution) has
#: converged even when the nominal tolerance was not reached (floating-point floor).
CONVERGED_STEP_NT = 1e-6


def belcher_offset(b: np.ndarray, start: np.ndarray | None = None, iterations: int = 20,
                   tol_nT: float = 1e-9, info: dict | None = None) -> np.ndarray:
    """Offset that minimises the variance of the magnitude ``|B − O|`` (Belcher 1973 style).

    Parameters
    ----------
    b : ndarray, shape (N, 3), nT
    start : ndarray, shape (3,), optional
        Starting offset; default the Davis–Smith solution.
    iterations : int
        Most Gauss–Newton steps.
    tol_nT : float
        Stop when a step is smaller than this.
    info : dict, optional
        Filled with ``converged`` (bool) and ``last_step_nT``: non-convergence is reported, never
        silent (:func:`estimate_offsets` rejects such an interval and says why).

    Returns
    -------
    ndarray, shape (3,), nT
    """
    b = np.asarray(b, dtype=float)
    o = davis_smith_offset(b) if start is None else np.asarray(start, dtype=float).copy()
    last = 0.0
    for _ in range(iterations):
        d = b - o
        m = np.linalg.norm(d, axis=-1)
        u = d / m[:, None]
        du = u - u.mean(axis=0)
        dm = m - m.mean()
        step = np.linalg.lstsq(du, dm, rcond=None)[0]
        # |B − (O + δ)| ≈ m − u·δ, so var(dm − du·δ) is least at δ = lstsq(du, dm)
        o = o + step
        last = float(np.max(np.abs(step)))
        if last < tol_nT:
            break
    if info is not None:
        info["last_step_nT"] = last
        info["converged"] = last <= max(tol_nT, CONVERGED_STEP_NT)
    return o


@dataclass(frozen=True)
class IntervalEstimate:
    """The offset estimate of one interval.

    Attributes
    ----------
    start_s, stop_s : float
        Interval limits, seconds since the first sample.
    n : int
        Samples.
    offset_nT : ndarray, shape (3,)
    covariance : ndarray, shape (3, 3), nT²
        Batch-means sandwich covariance of this interval's estimate.
    rotation : float
        ``sqrt(λ_min(C)) / ⟨|B|⟩``, the smallest relative directional spread.
    compressibility : float
        ``std|B − O_i| / ⟨|B − O_i|⟩`` after the interval's fit.
    accepted : bool
        Met the selection criteria.
    reason : str
        Why not, when rejected ("" when accepted).
    compression_bias_nT : ndarray, shape (3,), optional
        The aligned-compression bias subtracted from the Belcher estimate (already removed from
        ``offset_nT``; None for Davis–Smith or a rejected interval).
    """

    start_s: float
    stop_s: float
    n: int
    offset_nT: np.ndarray
    covariance: np.ndarray
    rotation: float
    compressibility: float
    accepted: bool
    reason: str = ""
    compression_bias_nT: np.ndarray | None = None


@dataclass(frozen=True)
class OffsetResult:
    """In-flight zero offsets from the natural field.

    Attributes
    ----------
    offset_nT : ndarray, shape (3,)
        Combined offset (subtracted: ``B_true = B_meas − O``), frame of the input vectors.
    covariance : ndarray, shape (3, 3), nT²
    sigma_nT : ndarray, shape (3,)
    method : str
    intervals : tuple of IntervalEstimate
        Every candidate interval, accepted or not.
    used : tuple of int
        Indices into ``intervals`` of those combined (accepted and not rejected as outliers).
    birge_ratio : float
        ``sqrt(χ²/(3(n−1)))`` of the accepted estimates about the mean (1 when n = 1).
    interval_s : float
    status : str
        ``"ok"``, ``"few-intervals"`` (fewer than 4 intervals: the scatter is poorly known), ``"drift"`` or
        ``"step"`` (the interval offsets are not constant: see ``stationarity``).
    message : str
    parameter_names : tuple of str
    stationarity : Stationarity, optional
        The drift and step tests of the intervals kept (None when fewer than 6).
    """

    offset_nT: np.ndarray
    covariance: np.ndarray
    sigma_nT: np.ndarray
    method: str
    intervals: tuple[IntervalEstimate, ...]
    used: tuple[int, ...]
    birge_ratio: float
    interval_s: float
    status: str = "ok"
    message: str = ""
    parameter_names: tuple[str, ...] = field(default=("offset_x_nT", "offset_y_nT", "offset_z_nT"))
    stationarity: Stationarity | None = None

    def time_resolved(self) -> list[tuple[float, float, np.ndarray, np.ndarray]]:
        """The product when the offsets are not constant: per interval (drift) or per segment (step).

        Returns
        -------
        list of (start_s, stop_s, offset_nT, covariance_nT2)
            ``[start_s, stop_s)`` in seconds since the first sample (an interval's whole window:
            ``k·interval_s`` to ``(k+1)·interval_s``); offsets, shape (3,), nT, in the frame of the input
            vectors (subtracted); covariance, shape (3, 3), nT².  ``drift``: each interval kept, with
            the diagonal covariance ``σ_i² · variance_factor`` (the scatter about the trend); ``step``: the
            intervals before and after the step, each combined like the whole (unweighted mean, sample
            covariance over ``n`` times ``(n−1)/(n−3)``).  Empty for any other status.
        """
        st, t = self.stationarity, self.interval_s
        if st is None or st.decision == "none":
            return []
        used = [self.intervals[i] for i in self.used]
        if st.decision == "drift":
            return [(np.floor(e.start_s / t) * t, (np.floor(e.start_s / t) + 1) * t, e.offset_nT,
                     np.diag(st.interval_sigma_nT[j] ** 2)) for j, e in enumerate(used)]
        out = []
        for part in (used[:st.step_after], used[st.step_after:]):
            o = np.array([e.offset_nT for e in part])
            k = o.shape[0]
            dev = o - o.mean(axis=0)
            cov = dev.T @ dev / (k * (k - 1)) * (k - 1) / (k - 3)
            out.append((np.floor(part[0].start_s / t) * t, (np.floor(part[-1].start_s / t) + 1) * t,
                        o.mean(axis=0), cov))
        return out

    def evidence(self, t0: np.datetime64, c_eps: np.ndarray | None = None,
                 previous_nT: np.ndarray | None = None) -> dict:
        """The drift/step tests, the aligned-compression corrections and the time-resolved product, for JSON.

        Parameters
        ----------
        t0 : numpy.datetime64
            Time of the first sample (the origin of the interval times).
        c_eps, previous_nT : see :meth:`for_apply`
            The time-resolved offsets are given in the same frame and sum as ``offset_nT`` there;
            slopes and steps are carried by ``Cε`` (differences: ``previous`` cancels).

        Returns
        -------
        dict
            ``stationarity`` (the tests: decision, level, slope and sigma in nT/day, p-values, step
            size, sigma and time, variance factor, lag-1 correlation; None with fewer than 8 intervals),
            ``time_resolved`` (list of ``valid_from``, ``valid_to`` (ISO 8601, ``[from, to)``),
            ``offset_nT``, ``offset_sigma_nT`` (x, y, z), ``offset_covariance_nT2``; empty unless the
            status is ``drift`` or ``step``) and ``aligned_compression`` (the mean and the largest
            correction over the intervals kept, nT, in the frame of the input vectors).
        """
        def iso(sec: float) -> str:
            return np.datetime_as_string(np.datetime64(t0, "ns") + np.timedelta64(round(sec * 1e9), "ns"),
                                         unit="ms") + "Z"

        def xyz(v: np.ndarray) -> dict:
            return dict(zip("xyz", np.asarray(v, float).tolist(), strict=True))

        c = np.eye(3) if c_eps is None else np.asarray(c_eps, float)
        st = self.stationarity
        out: dict = {"stationarity": None, "time_resolved": []}
        if st is not None:
            day = 86400.0
            out["stationarity"] = {
                "decision": st.decision, "level": st.level,
                "test": "per component on the interval offsets, weighted as in the combination: linear trend "
                        "(Student-t, n-2 dof) and one step at the split of largest |t| (Bonferroni over splits "
                        "and components); the level is each test's over the three components",
                "drift_nT_per_day": xyz(c @ st.slope_nT_per_s * day),
                "drift_sigma_nT_per_day": xyz(np.sqrt(np.diag(c @ np.diag(st.slope_sigma_nT_per_s ** 2) @ c.T)) * day),
                "drift_p_value": st.drift_p_value,
                "step_nT": xyz(c @ st.step_nT),
                "step_sigma_nT": xyz(np.sqrt(np.diag(c @ np.diag(st.step_sigma_nT ** 2) @ c.T))),
                "step_at": iso(st.step_at_s), "step_p_value": st.step_p_value,
                "variance_factor": xyz(st.variance_factor), "lag1_correlation": st.lag1_correlation}
        for a, b, o, cov in self.time_resolved():
            r = OffsetResult(o, cov, np.sqrt(np.diag(cov)), self.method, (), (), 1.0, self.interval_s)
            tot, cv, _ = r.for_apply(c_eps, previous_nT)
            out["time_resolved"].append({"valid_from": iso(a), "valid_to": iso(b), "offset_nT": xyz(tot),
                                         "offset_sigma_nT": xyz(np.sqrt(np.diag(cv))),
                                         "offset_covariance_nT2": cv.tolist()})
        bias = [self.intervals[i].compression_bias_nT for i in self.used]
        bias = np.array([x for x in bias if x is not None])
        out["aligned_compression"] = None if bias.size == 0 else {
            "corrected": True, "mean_correction_nT": xyz(bias.mean(axis=0)),
            "largest_correction_nT": float(np.max(np.linalg.norm(bias, axis=1))),
            "note": "Belcher bias of compressive fluctuations along a fixed direction, subtracted per interval"}
        return out

    @property
    def intervals_used(self) -> int:
        """Number of intervals combined."""
        return len(self.used)

    def cov(self, a: str, b: str) -> float:
        """Covariance of two parameters by name (``offset_x_nT`` ...), nT²."""
        return covariance_by_name(self.parameter_names, self.covariance, a, b)

    def for_apply(self, c_eps: np.ndarray | None = None,
                  previous_nT: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The offsets as ``fluxcal apply`` subtracts them, with their covariance.

        Parameters
        ----------
        c_eps : ndarray, shape (3, 3), optional
            Cε of eq. (3) (rows: the sensor axes in the sensor-mirror frame). Given, the input vectors are
            orthogonal sensor-mirror readings and the offsets are carried into the sensor frame that
            ``apply`` subtracts them in: ``O_sensor = Cε O_mirror``, ``Σ_sensor = Cε Σ Cεᵀ``. None: the
            frame of the input vectors.
        previous_nT : ndarray, shape (3,), optional
            Offsets already subtracted from the input (in the output frame), nT; the result is then
            ``previous + residual``. They are taken as exact: the covariance is the residual's.

        Returns
        -------
        offset_nT : ndarray, shape (3,)
            ``previous + residual`` (the residual alone without ``previous_nT``), nT.
        covariance : ndarray, shape (3, 3)
            Of ``offset_nT``, nT².
        residual_nT : ndarray, shape (3,)
            The fitted offset in the output frame, nT.

        Examples
        --------
        >>> r = OffsetResult(np.array([1.0, 0.0, 0.0]), np.diag([0.04, 0.01, 0.01]), np.array([0.2, 0.1, 0.1]),
        ...                  "belcher", (), (), 1.0, 600.0)
        >>> swap = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        >>> o, cov, res = r.for_apply(swap, previous_nT=np.array([0.0, 0.0, 2.0]))
        >>> o.tolist(), np.diag(cov).tolist(), res.tolist()
        ([0.0, 1.0, 2.0], [0.01, 0.04, 0.01], [0.0, 1.0, 0.0])
        """
        o, cov = np.asarray(self.offset_nT, float), np.asarray(self.covariance, float)
        if c_eps is not None:
            c = np.asarray(c_eps, float)
            o, cov = c @ o, c @ cov @ c.T
        total = o if previous_nT is None else o + np.asarray(previous_nT, float)
        return total, cov, o


#: Level of the drift and of the step test of :func:`stationarity_test` (each, over the 3 components).
STATIONARITY_LEVEL = 0.01
#: Least intervals for the stationarity tests, and least per side of a step.
MIN_INTERVALS_TREND, MIN_PER_SIDE = 8, 4


@dataclass(frozen=True)
class Stationarity:
    """Drift and step tests of the interval offsets about their mean (frame of the input vectors).

    Attributes
    ----------
    decision : {"none", "drift", "step"}
        ``none`` when neither test rejects at ``level``; else the model with the smaller weighted
        residual sum of squares among those that reject.
    level : float
        Level of each test (over the three components, Bonferroni).
    slope_nT_per_s, slope_sigma_nT_per_s : ndarray, shape (3,)
        Weighted least-squares slope of the interval offsets against their mid times, and its sigma
        (the residual scatter's variance factor and the intervals' lag-1 correlation included), nT/s.
    drift_p_value : float
        ``3 min_c p_c`` (two-sided Student-t with n − 2 degrees of freedom per component), capped at 1.
    step_nT, step_sigma_nT : ndarray, shape (3,)
        Step (after minus before) at the split with the largest |t|, and its sigma, nT.
    step_after : int
        Index (into the intervals kept) of the first interval after the step.
    step_at_s : float
        Start of that interval, s since the first sample.
    step_p_value : float
        Largest |t| over splits and components, Bonferroni over both (conservative), capped at 1.
    variance_factor : ndarray, shape (3,)
        χ²/(n − 2) of the interval offsets about the trend with their own sigmas.
    lag1_correlation : float
        Lag-1 autocorrelation of the standardised trend residuals, mean over the components; when
        above ``2/√n`` the slope's variance is inflated by ``(1 + ρ)/(1 − ρ)`` (AR(1) sequence).
    interval_sigma_nT : ndarray, shape (n, 3)
        Each interval's sigma scaled by ``sqrt(variance_factor)``: its scatter about the trend, nT.
    """

    decision: str
    level: float
    slope_nT_per_s: np.ndarray
    slope_sigma_nT_per_s: np.ndarray
    drift_p_value: float
    step_nT: np.ndarray
    step_sigma_nT: np.ndarray
    step_after: int
    step_at_s: float
    step_p_value: float
    variance_factor: np.ndarray
    lag1_correlation: float
    interval_sigma_nT: np.ndarray | None = None


def stationarity_test(t_s: np.ndarray, offsets_nT: np.ndarray, sigma_nT: np.ndarray,
                      level: float = STATIONARITY_LEVEL) -> Stationarity | None:
    """Test a sequence of interval offsets for a linear drift and for one step.

    Parameters
    ----------
    t_s : ndarray, shape (n,), s
        Mid times of the intervals, increasing.
    offsets_nT : ndarray, shape (n, 3), nT
        Their offset estimates (any fixed frame; tested per component).
    sigma_nT : ndarray, shape (n, 3), nT
        Their relative one-sigma uncertainties: the weights (``1/σ²``; all ones for equal weights, as
        :func:`estimate_offsets` passes with ``combine="mean"``); their scale is taken from the residual
        scatter (``variance_factor``), so sigmas that are all too small or too large do not change the
        tests' level; sigmas that mis-rank the intervals do.
    level : float
        Level of each test.

    Returns
    -------
    Stationarity or None
        None with fewer than ``MIN_INTERVALS_TREND`` intervals.

    Notes
    -----
    Drift: per component the weighted fit ``o = a + s (t − t̄)``, ``t = s/σ_s`` against Student-t with
    ``n − 2`` degrees of freedom.  Step: for each split with at least ``MIN_PER_SIDE`` intervals on
    each side, the weighted means' difference over its sigma (pooled variance factor, ``n − 2``
    degrees of freedom); the largest |t| is judged with a Bonferroni factor over splits and
    components.  The intervals are longer than the field's correlation time, so their estimates are
    nearly independent; the lag-1 correlation of the residuals is measured and, when significant,
    widens the slope's sigma (``lag1_correlation``).
    """
    from scipy import stats

    t = np.asarray(t_s, dtype=float)
    o = np.asarray(offsets_nT, dtype=float)
    sg = np.asarray(sigma_nT, dtype=float)
    n = t.shape[0]
    if n < MIN_INTERVALS_TREND or not (np.isfinite(sg).all() and (sg > 0).all()):
        return None
    w = 1.0 / sg ** 2
    tc = t[:, None] - np.sum(w * t[:, None], axis=0) / np.sum(w, axis=0)    # (n, 3): weighted centring
    a = np.sum(w * o, axis=0) / np.sum(w, axis=0)
    sxx = np.sum(w * tc ** 2, axis=0)
    slope = np.sum(w * tc * (o - a), axis=0) / sxx
    res = o - a - slope * tc
    vf = np.sum(w * res ** 2, axis=0) / (n - 2)
    zr = res / sg
    zr = zr - zr.mean(axis=0)
    rho = float(np.mean(np.sum(zr[1:] * zr[:-1], axis=0) / np.maximum(np.sum(zr ** 2, axis=0), 1e-300)))
    infl = (1 + rho) / (1 - rho) if 2 / np.sqrt(n) < rho < 1 else 1.0
    slope_sig = np.sqrt(vf / sxx * infl)
    p_drift = float(min(1.0, 3 * np.min(2 * stats.t.sf(np.abs(slope / slope_sig), n - 2))))
    best = (-1.0, 0, np.zeros(3), np.zeros(3))
    splits = range(MIN_PER_SIDE, n - MIN_PER_SIDE + 1)
    for k in splits:
        w1, w2 = w[:k], w[k:]
        m1 = np.sum(w1 * o[:k], axis=0) / np.sum(w1, axis=0)
        m2 = np.sum(w2 * o[k:], axis=0) / np.sum(w2, axis=0)
        v = (np.sum(w1 * (o[:k] - m1) ** 2, axis=0) + np.sum(w2 * (o[k:] - m2) ** 2, axis=0)) / (n - 2)
        sig = np.sqrt(v * (1 / np.sum(w1, axis=0) + 1 / np.sum(w2, axis=0)))
        tmax = float(np.max(np.abs(m2 - m1) / sig))
        if tmax > best[0]:
            best = (tmax, k, m2 - m1, sig)
    tmax, k, step, step_sig = best
    n_splits = max(1, len(splits))
    p_step = float(min(1.0, 3 * n_splits * 2 * stats.t.sf(tmax, n - 2))) if tmax >= 0 else 1.0
    decision = "none"
    if p_drift < level or p_step < level:
        rss_drift = float(np.sum(w * res ** 2))
        m1 = np.sum(w[:k] * o[:k], axis=0) / np.sum(w[:k], axis=0)
        m2 = np.sum(w[k:] * o[k:], axis=0) / np.sum(w[k:], axis=0)
        rss_step = float(np.sum(w[:k] * (o[:k] - m1) ** 2) + np.sum(w[k:] * (o[k:] - m2) ** 2))
        if p_step >= level:
            decision = "drift"
        elif p_drift >= level:
            decision = "step"
        else:
            decision = "step" if rss_step < rss_drift else "drift"
    return Stationarity(decision, float(level), slope, slope_sig, p_drift, step, step_sig, int(k),
                        float("nan"), p_step, vf, rho, sg * np.sqrt(vf))


def aligned_compression_bias(b: np.ndarray, o: np.ndarray) -> np.ndarray:
    """Bias of a Belcher interval estimate from compressive fluctuations along a fixed direction.

    Parameters
    ----------
    b : ndarray, shape (N, 3), nT
        The interval's measured field.
    o : ndarray, shape (3,), nT
        Its Belcher offset (subtracted: ``B_true = B − O``).

    Returns
    -------
    ndarray, shape (3,), nT
        ``cov(b̂)⁻¹ [⟨Q b̂ − (b̂ᵀQb̂) b̂⟩ − ½ cov(b̂, b̂ᵀQb̂)] / F₀`` with ``b̂ = (B − O)/|B − O|``,
        ``F₀ = ⟨|B − O|⟩`` and ``Q`` the traceless quadratic form fitted by least squares to
        ``(|B − O| − F₀)² = b̂ᵀQb̂ + const``: what the Belcher estimate exceeds the true offset by (to order
        ``δ²/F₀``) when the
        magnitude fluctuations come from a vector ``δ`` of covariance ``Q + qI`` independent of the
        rotation.  Zero for compression along the instantaneous direction (``Q`` isotropic).
    """
    d = np.asarray(b, dtype=float) - o
    m = np.linalg.norm(d, axis=1)
    u = d / m[:, None]
    r2 = (m - m.mean()) ** 2
    x, y, z = u.T
    basis = np.column_stack([x * x - z * z, y * y - z * z, 2 * x * y, 2 * x * z, 2 * y * z, np.ones_like(x)])
    c = np.linalg.lstsq(basis, r2, rcond=None)[0]
    q = np.array([[c[0], c[2], c[3]], [c[2], c[1], c[4]], [c[3], c[4], -c[0] - c[1]]])
    qu = u @ q
    quu = np.sum(qu * u, axis=1)
    du = u - u.mean(axis=0)
    # first order: the tilt of b̂ by δ against δ·b̂ in |B − O|; second order in |B − O| (|δ_⊥|²/2F₀, whose
    # mean depends on b̂) against b̂ itself: the same order in δ²/F₀
    lever = ((qu - quu[:, None] * u).mean(axis=0) - 0.5 * (du * (quu - quu.mean())[:, None]).mean(axis=0)) / m.mean()
    return np.linalg.solve(du.T @ du / u.shape[0], lever)


def split_intervals(seconds: np.ndarray, interval_s: float) -> list[np.ndarray]:
    """Index arrays of consecutive, non-overlapping windows of ``interval_s`` seconds.

    Parameters
    ----------
    seconds : ndarray, shape (N,)
        Increasing sample times, s.
    interval_s : float
        Window length, s.
    """
    k = np.floor((seconds - seconds[0]) / interval_s).astype(np.int64)
    edges = np.flatnonzero(np.diff(k)) + 1
    return np.split(np.arange(seconds.shape[0]), edges)


def _batch_cov(z: np.ndarray, nblocks: int = 16) -> np.ndarray:
    """Long-run covariance of the sum of rows of ``z`` (N, k) by batch means."""
    n = z.shape[0]
    nb = max(2, min(nblocks, n // 4))
    sums = np.array([blk.sum(axis=0) for blk in np.array_split(z, nb)])
    sums = sums - sums.mean(axis=0)
    return sums.T @ sums * nb / (nb - 1)


def interval_offset(b: np.ndarray, method: str = "davis-smith", info: dict | None = None,
                    correct_alignment: bool = True) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Offset, covariance, rotation and compressibility of one interval.

    Parameters
    ----------
    b : ndarray, shape (N, 3), nT
    method : {"davis-smith", "belcher"}
    info : dict, optional
        Filled by the Belcher iteration with ``converged`` and ``last_step_nT``, and with
        ``compression_bias_nT`` (the aligned-compression bias subtracted, Belcher only).
    correct_alignment : bool
        Belcher: subtract :func:`aligned_compression_bias` from the estimate (default).  The covariance
        is that of the uncorrected estimate (the correction's own scatter is in the combined sigma,
        which comes from the scatter of the intervals).

    Returns
    -------
    offset : ndarray, shape (3,), nT
    covariance : ndarray, shape (3, 3), nT²
        Sandwich covariance ``H⁻¹ S H⁻¹`` with ``S`` the batch-means long-run covariance of the
        estimating equations (residuals are correlated in time).
    rotation : float
    compressibility : float
    """
    b = np.asarray(b, dtype=float)
    db = b - b.mean(axis=0)
    c = db.T @ db
    mag = np.linalg.norm(b, axis=1).mean()
    lam = np.linalg.eigvalsh(c / b.shape[0])
    rotation = float(np.sqrt(max(lam[0], 0.0)) / mag) if mag > 0 else 0.0
    if lam[0] <= 1e-12 * max(lam[-1], 1e-300):
        nan3 = np.full(3, np.nan)
        return nan3, np.full((3, 3), np.nan), rotation, np.nan
    if method == "davis-smith":
        o = davis_smith_offset(b)
        u = np.sum(b * b, axis=1)
        r = (u - u.mean()) - 2.0 * db @ o          # residual of |B|² = 2 B·O + const
        z = db * r[:, None]                         # estimating equations: Σ db r = 0
        h = 2.0 * c
    elif method == "belcher":
        o = belcher_offset(b, info=info)
        d = b - o
        m = np.linalg.norm(d, axis=1)
        uu = d / m[:, None]
        du = uu - uu.mean(axis=0)
        r = (m - m.mean())
        z = du * r[:, None]
        h = du.T @ du
        if correct_alignment:
            bias = aligned_compression_bias(b, o)
            o = o - bias
            if info is not None:
                info["compression_bias_nT"] = bias
    else:
        raise InputError("method", None, f"one of {', '.join(METHODS)}", repr(method))
    hinv = np.linalg.inv(h)
    cov = hinv @ _batch_cov(z) @ hinv.T
    m = np.linalg.norm(b - o, axis=1)
    comp = float(m.std() / m.mean()) if m.mean() > 0 else np.inf
    return o, 0.5 * (cov + cov.T), rotation, comp


def _xyz_text(v: np.ndarray, e: np.ndarray) -> str:
    """``x +1.2 ± 0.3, y ..`` of three values and their sigmas."""
    return ", ".join(f"{c} {a:+.3g} ± {b:.2g}" for c, a, b in zip("xyz", v, e, strict=True))


def estimate_offsets(seconds: np.ndarray, b: np.ndarray, interval_s: float = 600.0, method: str = "belcher",
                     min_rotation: float = 0.1, max_compressibility: float = 0.05, min_samples: int = 32,
                     source: str = "data", combine: str = "mean") -> OffsetResult:
    """Estimate zero offsets from natural-field data: select intervals, fit each, combine.

    Parameters
    ----------
    seconds : ndarray, shape (N,), s
        Strictly increasing sample times.
    b : ndarray, shape (N, 3), nT
        Calibrated-but-offset vector data (``B_meas = B_true + O``).
    interval_s : float
        Interval length, s.
    method : {"davis-smith", "belcher"}
    min_rotation : float
        Least ``sqrt(λ_min(cov B)) / ⟨|B|⟩`` (the field must turn in all three directions).
    max_compressibility : float
        Largest ``std|B − O_i| / ⟨|B − O_i|⟩`` after the interval's own fit.
    min_samples : int
        Least samples per interval.
    source : str
        Name of the data, for error messages.
    combine : {"mean", "weighted"}
        ``mean`` (default): the unweighted mean of the intervals kept, with the sample covariance
        of the mean times ``(n−1)/(n−3)`` (honest whatever the per-interval sigmas; needs n ≥ 4,
        else ``weighted`` is used).  ``weighted``: inverse-covariance weighted mean with the
        Birge-ratio inflation.

    Returns
    -------
    OffsetResult

    Raises
    ------
    InputError
        Bad arguments, or no suitable interval (the message names the best interval's
        rotation and compressibility and how to relax the selection).
    """
    if method not in METHODS:
        raise InputError("--method", None, f"one of {', '.join(METHODS)}", repr(method))
    if not (np.isfinite(interval_s) and interval_s > 0):
        raise InputError("--interval-s", None, "a positive number of seconds", repr(interval_s))
    seconds = np.asarray(seconds, dtype=float)
    b = np.asarray(b, dtype=float)
    span = float(seconds[-1] - seconds[0]) if seconds.size else 0.0
    parts = split_intervals(seconds, interval_s)
    ests: list[IntervalEstimate] = []
    for idx in parts:
        t0 = float(seconds[idx[0]] - seconds[0])
        t1 = float(seconds[idx[-1]] - seconds[0])
        nan3 = np.full(3, np.nan)
        if idx.size < max(min_samples, 4):
            ests.append(IntervalEstimate(t0, t1, int(idx.size), nan3, np.full((3, 3), np.nan), 0.0, np.nan,
                                         False, f"fewer than {min_samples} samples"))
            continue
        info: dict = {}
        o, cov, rot, comp = interval_offset(b[idx], method, info)
        if not np.isfinite(o).all():
            reason = "the field direction does not change in all three directions"
            ok = False
        elif not info.get("converged", True):
            reason, ok = f"the Belcher iteration did not converge (last step {info['last_step_nT']:.3g} nT)", False
        elif rot < min_rotation:
            reason, ok = f"rotation {rot:.3g} < {min_rotation:g}", False
        elif not comp <= max_compressibility:
            reason, ok = f"compressibility {comp:.3g} > {max_compressibility:g}", False
        else:
            reason, ok = "", True
        ests.append(IntervalEstimate(t0, t1, int(idx.size), o, cov, rot, comp, ok, reason,
                                     info.get("compression_bias_nT") if ok else None))
    acc = [i for i, e in enumerate(ests) if e.accepted]
    if not acc:
        cand = [e for e in ests if e.n >= min_samples]
        if cand:
            best_rot = max(e.rotation for e in cand)
            comps = [e.compressibility for e in cand if np.isfinite(e.compressibility)]
            best_comp = f"{min(comps):.3g}" if comps else "n/a"
            found = (f"none of {len(ests)} intervals of {interval_s:g} s (best rotation {best_rot:.3g}, "
                     f"best compressibility {best_comp})")
        else:
            found = f"{len(ests)} interval(s) of {interval_s:g} s with fewer than {min_samples} samples each"
        if span < interval_s:
            found += f"; the data span only {span:g} s"
        raise InputError(source, None, f"at least one interval with rotation >= {min_rotation:g} and "
                         f"compressibility <= {max_compressibility:g}", found,
                         "use data where the field direction changes at nearly constant magnitude, "
                         "or change --interval-s, --min-rotation, --max-compressibility")
    offs = np.array([ests[i].offset_nT for i in acc])
    used = list(acc)
    if len(acc) >= 5:
        med = np.median(offs, axis=0)
        mad = 1.4826 * np.median(np.abs(offs - med), axis=0)
        floor = 1e-9 + 1e-6 * np.abs(med)
        keep = np.all(np.abs(offs - med) <= 5.0 * np.maximum(mad, floor), axis=1)
        if keep.sum() >= 3:
            used = [i for i, k in zip(acc, keep, strict=True) if k]
    if combine not in ("mean", "weighted"):
        raise InputError("combine", None, "mean or weighted", repr(combine))
    n = len(used)
    combine_used = combine if n >= 4 else "weighted"
    winv = [np.linalg.inv(ests[i].covariance) for i in used]
    w = [np.eye(3) for _ in used] if combine_used == "mean" else winv
    wsum = np.sum(w, axis=0)
    cov = np.linalg.inv(wsum)
    mean = cov @ np.sum([wi @ ests[i].offset_nT for wi, i in zip(w, used, strict=True)], axis=0)
    if n > 1:
        # Birge ratio of the interval estimates about the mean, with their own covariances
        chi2 = float(sum((ests[i].offset_nT - mean) @ wi @ (ests[i].offset_nT - mean)
                         for wi, i in zip(winv, used, strict=True)))
        birge = float(np.sqrt(chi2 / (3 * (n - 1))))
        if combine_used == "mean":
            dev = np.array([ests[i].offset_nT - mean for i in used])
            # sample covariance of the mean, times (n−1)/(n−3) so that the sigma is honest for a
            # Student-t with n−1 degrees of freedom (its variance is (n−1)/(n−3))
            cov = dev.T @ dev / (n * (n - 1)) * (n - 1) / (n - 3)
        else:
            cov = cov * max(1.0, birge ** 2)
    else:
        birge = 1.0
    status, msg = "ok", f"{n} of {len(ests)} intervals combined ({combine_used})"
    if n < 4:
        status = "few-intervals"
        msg += ("; fewer than 4 intervals: the sigma rests on the per-interval covariances and their scatter, "
                "and is less reliable")
    # weights as in the combination: equal for "mean" (the per-interval sigmas do not rank the intervals:
    # weighted by them, the drift test fired in 7 % of 200 stationary runs at its 5 % level, equal 4 %)
    sig_used = np.sqrt(np.array([np.abs(np.diag(ests[i].covariance)) for i in used]))
    stat = stationarity_test(np.array([0.5 * (ests[i].start_s + ests[i].stop_s) for i in used]),
                             np.array([ests[i].offset_nT for i in used]),
                             np.ones_like(sig_used) if combine_used == "mean" else sig_used)
    if stat is not None:
        stat = replace(stat, step_at_s=ests[used[stat.step_after]].start_s)
        if stat.decision == "drift":
            status = "drift"
            msg += (f"; the offsets drift (p = {stat.drift_p_value:.2g}, slope "
                    f"{_xyz_text(stat.slope_nT_per_s * 86400, stat.slope_sigma_nT_per_s * 86400)} nT/day): "
                    "use the per-interval offsets, not the mean")
        elif stat.decision == "step":
            status = "step"
            msg += (f"; the offsets step at {stat.step_at_s:g} s (p = {stat.step_p_value:.2g}, step "
                    f"{_xyz_text(stat.step_nT, stat.step_sigma_nT)} nT): use the offsets before and after it, "
                    "not the mean")
    return OffsetResult(mean, cov, np.sqrt(np.diag(cov)), method, tuple(ests), tuple(used), birge,
                        float(interval_s), status, msg, stationarity=stat)
