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

__all__ = ["LMResult", "levenberg_marquardt"]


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


def _try(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray) -> np.ndarray | None:
    try:
        r = fun(x)
    except InputError:
        return None
    return r if np.all(np.isfinite(r)) else None


def levenberg_marquardt(fun: Callable[[np.ndarray], np.ndarray], jac: Callable[[np.ndarray], np.ndarray],
                        x0: np.ndarray, max_iterations: int = 200, ftol: float = 1e-14, gtol: float = 1e-12,
                        xtol: float = 1e-14) -> LMResult:
    """Minimise ``||fun(x)||²`` from ``x0`` (see the module docstring).

    Parameters
    ----------
    fun : callable
        ``x`` (k,) → residuals (N,); may raise :class:`~fluxcal.errors.InputError` outside its domain.
    jac : callable
        ``x`` (k,) → Jacobian ``∂fun/∂x`` (N, k).
    x0 : ndarray, shape (k,)
        Start; ``fun(x0)`` must be finite.
    max_iterations : int
        Jacobian evaluations at most.
    ftol, gtol, xtol : float
        Relative tolerances (dimensionless).

    Returns
    -------
    LMResult
    """
    x = np.array(x0, dtype=float)
    r = fun(x)
    nfev = 1
    cost = float(r @ r)
    if x.size == 0:
        return LMResult(x, r, 0, nfev, True, "no free parameter")
    d = np.zeros(x.size)
    lam = 0.0
    nu = 2.0
    for it in range(1, max_iterations + 1):
        j = jac(x)
        cn = np.linalg.norm(j, axis=0)
        d = np.maximum(d, cn)
        d[d == 0] = 1.0
        rn = float(np.sqrt(cost))
        if rn == 0.0:
            return LMResult(x, r, it, nfev, True, "zero residual")
        cos = np.abs(j.T @ r) / np.where(cn > 0, cn, 1.0) / rn
        if float(np.max(cos)) <= gtol:
            return LMResult(x, r, it, nfev, True, f"scaled gradient {float(np.max(cos)):.2g} <= gtol")
        u, s, vt = np.linalg.svd(j / d, full_matrices=False)
        keep = s > s[0] * 1e-14 if s[0] > 0 else np.zeros(s.shape, dtype=bool)
        u, s, vt = u[:, keep], s[keep], vt[keep]
        ur = u.T @ r
        while True:
            fac = s / (s * s + lam)
            dz = -(vt.T @ (fac * ur))
            sfu = s * fac * ur
            pred = float(2.0 * np.sum(sfu * ur) - np.sum(sfu * sfu))
            dx = dz / d
            trial = x + dx
            rt = _try(fun, trial)
            nfev += 1
            new = float(rt @ rt) if rt is not None else np.inf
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
