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
The seed paper (Shimizu et al. 2008, Earth Planets Space 60, 353–363) has no equations for this;
the SELENE team used a Davis–Smith method in flight (Takahashi et al. 2009).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fluxcal._results import covariance_by_name
from fluxcal.errors import InputError

__all__ = [
    "METHODS",
    "IntervalEstimate",
    "OffsetResult",
    "belcher_offset",
    "davis_smith_offset",
    "estimate_offsets",
    "interval_offset",
    "split_intervals",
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
        ``"ok"`` or ``"few-intervals"`` (fewer than 4 intervals: the scatter is poorly known).
    message : str
    parameter_names : tuple of str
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


def interval_offset(b: np.ndarray, method: str = "davis-smith",
                    info: dict | None = None) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Offset, covariance, rotation and compressibility of one interval.

    Parameters
    ----------
    b : ndarray, shape (N, 3), nT
    method : {"davis-smith", "belcher"}
    info : dict, optional
        Filled by the Belcher iteration with ``converged`` and ``last_step_nT``.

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
    else:
        raise InputError("method", None, f"one of {', '.join(METHODS)}", repr(method))
    hinv = np.linalg.inv(h)
    cov = hinv @ _batch_cov(z) @ hinv.T
    m = np.linalg.norm(b - o, axis=1)
    comp = float(m.std() / m.mean()) if m.mean() > 0 else np.inf
    return o, 0.5 * (cov + cov.T), rotation, comp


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
        ests.append(IntervalEstimate(t0, t1, int(idx.size), o, cov, rot, comp, ok, reason))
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
    return OffsetResult(mean, cov, np.sqrt(np.diag(cov)), method, tuple(ests), tuple(used), birge,
                        float(interval_s), status, msg)
