"""Gradiometry: the spacecraft's own field from two sensors on one boom.

Convention (IMAP MAG L1D's)::

    B = B_o − κ (B_i − B_o)

``B_o``, ``B_i``: the outboard and inboard sensors' calibrated fields in one common frame (nT,
offsets already removed); ``κ`` dimensionless, a scalar or a 3×3 matrix acting on the column
vector ``B_i − B_o`` (``κ @ (B_i − B_o)``, not its transpose).  For a spacecraft dipole at
distances ``r_o > r_i`` along the boom, ``D_i = (r_o/r_i)³ D_o`` and ``κ = 1 / ((r_o/r_i)³ − 1)``.

Estimation.  With ``Δ = B_i − B_o = D_i − D_o`` (the ambient field cancels), ``B_o = B + κ Δ``
in the sensors' (spinning) frame.  The ambient field ``B`` is the noise of this relation.  In the
spinning frame it turns with the spin, in the despun frame it is slow and red while the
spacecraft's field (fixed to the spacecraft) turns; so the relation is taken despun and in first
differences (prewhitening)::

    δ(R B_o)_t = δ(R κ Δ)_t + δ(R B)_t,        δ(x)_t = x_t − x_{t−1},  R_t = Rz(φ_t)

where the spacecraft field shows as its rotation and its switching edges and the ambient field as
its small increments.  The sensors' noise would bias least squares (``B_o``'s noise enters ``Δ``
with the opposite sign), so the design is instrumented by the same expression built from ``Δ̂_t``,
the mean of the spinning-frame ``Δ`` over ``t−1−L … t−2`` and ``t+1 … t+L`` (``L =`` :data:`LAG`),
which holds no noise of the samples ``t`` and ``t − 1`` (white sensor noise).  ``κ`` (1 or 9
elements) is the instrumental-variables solution over the three components; its covariance the
sandwich with the long-run score covariance of :func:`fluxcal.natural.long_run_covariance`.  Only
a field that changes in the spinning frame identifies ``κ`` apart from the ambient field... and a
static spacecraft field is exactly an offset of each sensor: it is found (and removed) through the
rotation, as long as the sensors' own offsets have been removed first (``spin fit``).  Without a
spin phase the relation is taken in the given frame (then only the time-varying spacecraft field
fixes ``κ``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fluxcal.errors import InputError
from fluxcal.natural import long_run_covariance

__all__ = ["LAG", "MAX_CONDITION", "MIN_FIRST_STAGE", "Gradiometry", "apply_gradiometry", "fit_gradiometry"]

#: Half-width (samples) of the edge-detector instrument.
LAG = 8
#: Least correlation between ``δΔ_t`` and its instrument for κ to be determined.
MIN_FIRST_STAGE = 0.05
#: Largest condition number of the instrumented normal matrix (the matrix kind needs Δ in 3 directions).
MAX_CONDITION = 1.0e6


@dataclass(frozen=True)
class Gradiometry:
    """A gradiometer factor and its uncertainty.

    Attributes
    ----------
    kind : {"scalar", "matrix"}
    kappa : ndarray, shape () or (3, 3)
        NaN when undetermined.
    sigma : ndarray, shape () or (3, 3)
        One standard deviation of each element.
    covariance : ndarray, shape (1, 1) or (9, 9)
        Of the elements (row-major for the matrix).
    determined : bool
    sigma_method : str
    first_stage : float
        Correlation of ``δΔ`` with its edge instrument (the strength of the time-varying spacecraft field).
    n_samples : int
    note : str
    """

    kind: str
    kappa: np.ndarray
    sigma: np.ndarray
    covariance: np.ndarray
    determined: bool
    sigma_method: str
    first_stage: float
    n_samples: int
    note: str = ""

    def to_dict(self) -> dict:
        """GRAD.json's body (values null when undetermined)."""
        def lst(a: np.ndarray) -> float | list | None:
            if not np.all(np.isfinite(a)):
                return None
            return a.tolist() if a.ndim else float(a)

        return {"convention": "B = B_o - kappa (B_i - B_o), kappa applied to the column vector (IMAP L1D's "
                              "form; imap-processing 1.0.40 applies kappa transposed: docs/imap.md)",
                "kind": self.kind, "kappa": lst(self.kappa), "kappa_sigma": lst(self.sigma),
                "kappa_covariance": lst(self.covariance), "determined": self.determined,
                "undetermined": [] if self.determined else ["kappa"], "sigma_method": self.sigma_method,
                "first_stage_correlation": self.first_stage, "n_samples": self.n_samples, "note": self.note}


def apply_gradiometry(b_o: np.ndarray, b_i: np.ndarray, kappa: np.ndarray | float) -> np.ndarray:
    """``B = B_o − κ (B_i − B_o)`` (scalar ``κ`` or ``κ @`` the column vector).

    Parameters
    ----------
    b_o, b_i : ndarray, shape (N, 3), nT
    kappa : float or ndarray, shape (3, 3)

    Returns
    -------
    ndarray, shape (N, 3), nT

    Examples
    --------
    >>> import numpy as np
    >>> apply_gradiometry(np.array([[1.0, 0, 0]]), np.array([[3.0, 0, 0]]), 0.5).tolist()
    [[0.0, 0.0, 0.0]]
    """
    b_o = np.asarray(b_o, dtype=float)
    d = np.asarray(b_i, dtype=float) - b_o
    k = np.asarray(kappa, dtype=float)
    return b_o - (k * d if k.ndim == 0 else d @ k.T)


def _rotate(phase_rad: np.ndarray | None, v: np.ndarray) -> np.ndarray:
    """``Rz(φ_t)`` as matrices (N, 3, 3) (identity without a phase)."""
    if phase_rad is None:
        return np.broadcast_to(np.eye(3), (v.shape[0], 3, 3))
    c, s = np.cos(phase_rad), np.sin(phase_rad)
    r = np.zeros((c.size, 3, 3))
    r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1], r[:, 2, 2] = c, -s, s, c, 1.0
    return r


def _design(r: np.ndarray, d: np.ndarray, t: np.ndarray, kind: str) -> np.ndarray:
    """Rows ``δ(R κ Δ)_t`` per element of κ: shape (n, 3, 1) scalar or (n, 3, 9) matrix."""
    if kind == "scalar":
        return (np.einsum("nij,nj->ni", r[t], d[t]) - np.einsum("nij,nj->ni", r[t - 1], d[t - 1]))[:, :, None]
    now = np.einsum("nca,nb->ncab", r[t], d[t]) - np.einsum("nca,nb->ncab", r[t - 1], d[t - 1])
    return now.reshape(t.size, 3, 9)


def fit_gradiometry(b_o: np.ndarray, b_i: np.ndarray, kind: str = "scalar", lag: int = LAG,
                    phase_rad: np.ndarray | None = None, static: bool = True) -> Gradiometry:
    """Estimate κ from two sensors' simultaneous series (see the module docstring).

    Parameters
    ----------
    b_o, b_i : ndarray, shape (N, 3), nT
        Outboard and inboard fields, same times, common spinning (sensor) frame, offsets removed.
    kind : {"scalar", "matrix"}
    lag : int
        Half-width of the windows of the instrument, samples.
    phase_rad : ndarray, shape (N,), optional
        Unwrapped spin phase (rad): the relation is taken despun.
    static : bool
        Use the static spacecraft field too (the sensors' offsets must have been removed: a static
        difference of offsets is indistinguishable from a static spacecraft field).  False: the
        spinning-frame means of ``Δ`` and of ``B_o``'s spin-plane components are removed first, and
        only the time-varying spacecraft field fixes κ.

    Returns
    -------
    Gradiometry
    """
    if kind not in ("scalar", "matrix"):
        raise InputError("--kind", None, "scalar or matrix", repr(kind))
    b_o = np.asarray(b_o, dtype=float)
    d = np.asarray(b_i, dtype=float) - b_o
    if not static:
        d = d - d.mean(axis=0)
        b_o = b_o.copy()
        b_o[:, :2] -= b_o[:, :2].mean(axis=0)
    n_all = b_o.shape[0]
    if n_all < 4 * lag + 32:
        raise InputError("DATA", None, f"at least {4 * lag + 32} simultaneous samples", n_all)
    c = np.vstack([np.zeros((1, 3)), np.cumsum(d, axis=0)])
    t = np.arange(lag + 2, n_all - lag)                   # rows with both windows inside the data
    dhat = (c[t + lag + 1] - c[t + 1] + c[t - 1] - c[t - 1 - lag]) / (2 * lag)
    r = _rotate(phase_rad, b_o)
    x = _design(r, d, t, kind)                            # (n, 3, p)
    # the instrument: the same Δ̂ at t and t − 1
    zz = np.einsum("nij,nj->ni", r[t], dhat) - np.einsum("nij,nj->ni", r[t - 1], dhat)
    if kind == "scalar":
        z = zz[:, :, None]
    else:
        z = (np.einsum("nca,nb->ncab", r[t], dhat) - np.einsum("nca,nb->ncab", r[t - 1], dhat)).reshape(t.size, 3, 9)
    rb = np.einsum("nij,nj->ni", r, b_o)
    y = rb[t] - rb[t - 1]
    n = t.size
    p = x.shape[2]
    xs = x.transpose(1, 0, 2).reshape(3 * n, p)          # the components one after another
    zs = z.transpose(1, 0, 2).reshape(3 * n, p)
    ys = y.T.reshape(-1)
    fs = float(np.sum(zs * xs) / np.sqrt(np.sum(zs * zs) * np.sum(xs * xs))) if np.sum(xs * xs) > 0 else 0.0
    shape = (3, 3) if kind == "matrix" else ()
    if not fs >= MIN_FIRST_STAGE:
        nanv = np.full(shape, np.nan)
        return Gradiometry(kind, nanv, nanv.copy(), np.full((p, p), np.nan), False, "none", fs, int(n_all),
                           f"B_i - B_o does not change in the despun frame (instrument correlation {fs:.3g} < "
                           f"{MIN_FIRST_STAGE:g}): kappa is not fixed")
    zx = zs.T @ xs
    sv = np.linalg.svd(zx, compute_uv=False)
    if not sv[-1] > MAX_CONDITION ** -1 * sv[0]:
        nanv = np.full(shape, np.nan)
        return Gradiometry(kind, nanv, nanv.copy(), np.full((p, p), np.nan), False, "none", fs, int(n_all),
                           f"B_i - B_o spans fewer than 3 directions in the spinning frame (condition "
                           f"{sv[0] / max(sv[-1], 1e-300):.3g}): a 3x3 kappa is not fixed; use --kind scalar")
    kap = np.linalg.solve(zx, zs.T @ ys)
    e = ys - xs @ kap
    lr = long_run_covariance(zs, e, dof=max(3 * n - p, 1))
    inv = np.linalg.inv(zx)
    cov = inv @ lr.s @ inv.T
    cov = 0.5 * (cov + cov.T)
    sd = np.sqrt(np.diag(cov))
    return Gradiometry(kind, kap.reshape(shape), sd.reshape(shape), cov, True,
                       f"instrumental variables on despun first differences (instrument windows of {lag} samples), "
                       f"{lr.method}: {lr.detail}", fs, int(n_all))
