"""Levenberg–Marquardt on column-scaled parameters, for the scalar calibration.

The problem ``min_c ||r(c)||²`` (``r`` shape (N,), ``c`` shape (k,)) is solved in the scaled
coordinates ``z = D c`` with ``D = diag(d)``, ``d`` the running maximum of the Jacobian's column norms
(Moré 1978): ill-conditioning from the parameters' units (a scale factor against an offset in nT)
does not slow the iteration.  Each step is the damped Gauss–Newton step from the SVD of ``J D⁻¹``::

    δz(λ) = −V diag(s / (s² + λ)) Uᵀ r

with ``λ`` adapted by the gain ratio (after Nielsen 1999).  The iteration starts undamped (``λ = 0``,
the Gauss–Newton step); an accepted step shrinks ``λ`` (to zero again once it is negligible
against the smallest squared singular value), a rejected one
(a larger misfit, a non-finite misfit or a trial outside the model's domain, which ``fun`` signals by
raising :class:`~fluxcal.errors.InputError`) multiplies it by a growing factor.

Each iteration passes once over the (N, k) Jacobian and never forms an (N, k) SVD: a Householder QR of
``[J | r]`` (tall and skinny, by blocks: :func:`fluxcal.natural._tsqr.tsqr_r`) gives ``J = Q K`` and
``Qᵀ r``; the SVD of the small ``K D⁻¹ = U_K S Vᵀ`` gives ``s``, ``V`` and ``Uᵀ r = U_Kᵀ Qᵀ r`` (the
numbers of the SVD of ``J D⁻¹``, which LAPACK also computes through a QR; never the normal equations,
whose condition is squared), and the column norms and ``Jᵀ r = Kᵀ Qᵀ r`` come from ``K``.

Convergence, any of:

* ``ftol``: an accepted step lowered the misfit by at most ``ftol`` of it, and predicted no more;
* ``gtol``: the largest cosine between the residual vector and a Jacobian column is at most ``gtol``
  (the scaled gradient; zero at a stationary point whatever the units);
* ``xtol``: the scaled step is at most ``xtol`` of the scaled parameters (plus ``xtol``);
* no damping up to ``λ = 1e16 s₁²`` lowers the misfit: the minimum to machine precision.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fluxcal.errors import InputError
from fluxcal.natural._tsqr import tsqr_r

__all__ = ["LMResult", "factor_jacobian", "levenberg_marquardt"]


@dataclass(frozen=True)
class LMResult:
    """Outcome of :func:`levenberg_marquardt`.

    Attributes
    ----------
    x : ndarray, shape (k,)
    fun : ndarray, shape (N,)
        Residuals at ``x``.
    iterations : int
        Jacobian evaluations.
    nfev : int
        Residual evaluations (the first included).
    converged : bool
    reason : str
        Which criterion ended the iteration.
    """

    x: np.ndarray
    fun: np.ndarray
    iterations: int
    nfev: int
    converged: bool
    reason: str


def factor_jacobian(j: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``K`` and ``Qᵀ r`` with ``J = Q K`` (``Q`` orthonormal columns): the QR of ``[J | r]``
    (:func:`~fluxcal.natural._tsqr.tsqr_r`).

    Parameters
    ----------
    j : ndarray, shape (N, k)
    r : ndarray, shape (N,)

    Returns
    -------
    K : ndarray, shape (p, k), p = min(N, k + 1)
    qtr : ndarray, shape (p,)
    """
    rr = tsqr_r(np.column_stack([j, r]))
    return rr[:, :-1], rr[:, -1]


def _sumsq(r: np.ndarray) -> float:
    """``rᵀ r`` elementwise (a BLAS dot of N ~ 1e5 runs threaded, which costs more than it gains)."""
    return float(np.sum(r * r))


def _try(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray) -> np.ndarray | None:
    try:
        r = fun(x)
    except InputError:
        return None
    return r if np.all(np.isfinite(r)) else None


def levenberg_marquardt(fun: Callable[[np.ndarray], np.ndarray], jac: Callable[[np.ndarray], np.ndarray] | None,
                        x0: np.ndarray, max_iterations: int = 200, ftol: float = 1e-14, gtol: float = 1e-12,
                        xtol: float = 1e-14,
                        factor: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
                        ) -> LMResult:
    """Minimise ``||fun(x)||²`` from ``x0`` (see the module docstring).

    Parameters
    ----------
    fun : callable
        ``x`` (k,) → residuals (N,); may raise :class:`~fluxcal.errors.InputError` outside its domain.
    jac : callable or None
        ``x`` (k,) → Jacobian ``∂fun/∂x`` (N, k); factored by :func:`factor_jacobian`.  Unused (may be
        None) with ``factor``.
    x0 : ndarray, shape (k,)
        Start; ``fun(x0)`` must be finite.
    max_iterations : int
        Jacobian evaluations at most.
    ftol, gtol, xtol : float
        Relative tolerances (dimensionless).
    factor : callable, optional
        ``x, r`` → ``(K, Qᵀ r)`` with ``∂fun/∂x = Q K`` (``Q`` with orthonormal columns, ``K`` shape (p, k)):
        the Jacobian already factored (e.g. :func:`factor_jacobian` of a Jacobian computed elsewhere).

    Returns
    -------
    LMResult
    """
    x = np.array(x0, dtype=float)
    r = fun(x)
    nfev = 1
    cost = _sumsq(r)
    if x.size == 0:
        return LMResult(x, r, 0, nfev, True, "no free parameter")
    d = np.zeros(x.size)
    lam = 0.0
    nu = 2.0
    if factor is None:
        if jac is None:
            raise TypeError("levenberg_marquardt needs jac or factor")
        jac_fn = jac

        def factor(xx: np.ndarray, rr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return factor_jacobian(jac_fn(xx), rr)
    for it in range(1, max_iterations + 1):
        kk, qtr = factor(x, r)
        cn = np.linalg.norm(kk, axis=0)         # the column norms of J (Q has orthonormal columns)
        d = np.maximum(d, cn)
        d[d == 0] = 1.0
        rn = float(np.sqrt(cost))
        if rn == 0.0:
            return LMResult(x, r, it, nfev, True, "zero residual")
        cos = np.abs(kk.T @ qtr) / np.where(cn > 0, cn, 1.0) / rn          # Jᵀ r = Kᵀ Qᵀ r
        if float(np.max(cos)) <= gtol:
            return LMResult(x, r, it, nfev, True, f"scaled gradient {float(np.max(cos)):.2g} <= gtol")
        uk, s, vt = np.linalg.svd(kk / d, full_matrices=False)
        keep = s > s[0] * 1e-14 if s[0] > 0 else np.zeros(s.shape, dtype=bool)
        s, vt = s[keep], vt[keep]
        ur = uk[:, keep].T @ qtr                # Uᵀ r of J D⁻¹ = (Q U_K) S Vᵀ
        while True:
            fac = s / (s * s + lam)
            dz = -(vt.T @ (fac * ur))
            sfu = s * fac * ur
            pred = float(2.0 * np.sum(sfu * ur) - np.sum(sfu * sfu))
            dx = dz / d
            trial = x + dx
            rt = _try(fun, trial)
            nfev += 1
            new = _sumsq(rt) if rt is not None else np.inf
            rho = (cost - new) / pred if pred > 0 else -1.0
            if rt is not None and new < cost and rho > 0:
                small_x = float(np.linalg.norm(dz)) <= xtol * (float(np.linalg.norm(d * x)) + xtol)
                small_f = cost - new <= ftol * cost and pred <= ftol * cost
                x, r, old, cost = trial, rt, cost, new
                lam *= max(0.1, 1.0 - (2.0 * rho - 1.0) ** 3) if rho < 0.75 else 0.1
                if lam < 1e-6 * float(s[-1]) ** 2:
                    lam = 0.0                     # the Gauss–Newton step is trusted again
                nu = 2.0
                if small_f:
                    return LMResult(x, r, it, nfev, True,
                                    f"relative cost reduction {(old - cost) / old:.2g} <= ftol")
                if small_x:
                    return LMResult(x, r, it, nfev, True, "scaled step <= xtol")
                break
            if pred <= 1e-30 * cost or lam > 1e16 * float(s[0]) ** 2:
                return LMResult(x, r, it, nfev, True, "no damped step lowers the misfit (machine precision)")
            lam = lam * nu if lam > 0 else 1e-3 * float(s[-1]) ** 2
            nu *= 2.0
    return LMResult(x, r, max_iterations, nfev, False, f"iteration limit ({max_iterations})")
