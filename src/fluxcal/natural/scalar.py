"""Vector calibration against a scalar reference (scalar calibration, Olsen et al. 2003 style).

Model and sign conventions
--------------------------
The readings ``r`` (nT, three axes) relate to the true field ``B`` (nT, an orthonormal frame
tied to the sensor: x along sensor axis x, y in the plane of sensor axes x and y) by::

    s_i (r_i − O_i) = e_i · B        ⇔        B = C(ε) S (r − O),   C = E(ε)⁻¹

with ``S = diag(scale_x, scale_y, scale_z)`` (dimensionless, nominal 1: multiply a reading to
get nT), ``O`` the offsets (nT, subtracted from the reading), and ``E`` the matrix whose rows
are the unit sensor axes in the orthonormal frame::

    e_x = (1, 0, 0)
    e_y = (sin ε_xy, cos ε_xy, 0)
    e_z = (sin ε_xz, sin ε_yz, sqrt(1 − sin²ε_xz − sin²ε_yz))

so ``angle(e_x, e_y) = 90° − ε_xy`` and ``angle(e_x, e_z) = 90° − ε_xz`` exactly and
``angle(e_y, e_z) ≈ 90° − ε_yz`` to first order (the ``nonorth_*_deg`` parameters).  A scalar
reference sees only ``|B|``, so the three rotations of the frame are not determinable and are not
parameters (the lower-triangular ``E`` fixes them).

The fit minimises ``Σ (|B_k(p)| − F_k)²`` by Gauss–Newton with the analytic Jacobian::

    ∂|B|/∂p = b̂ · ∂B/∂p,   ∂B/∂s_i = C[:, i] (r_i − O_i),   ∂B/∂O_i = −s_i C[:, i],
    ∂B/∂ε = −C (∂E/∂ε) B

Identifiability: the Jacobian is expressed in "nT-equivalent" units (scales and angles
multiplied by the mean intensity ``F̄``, offsets in nT) and decomposed by SVD.  A right
singular vector whose 1σ (in nT) exceeds ``tolerance_nT`` is an *undetermined combination*; it
is named, and Gauss–Newton steps leave it at the prior value (a truncated-SVD, minimum-norm
step), while its parameters get the large sigmas the full covariance gives.  Held parameters
are fixed at their prior values.  The covariance is ``σ² (JᵀJ)⁻¹`` with the residual variance
``σ²``, or by default a batch-means sandwich that allows for residuals correlated in time.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from fluxcal.errors import ConvergenceError, ConvergenceWarning, IllConditionedWarning, InputError

__all__ = [
    "NOMINAL",
    "PARAMETER_NAMES",
    "ScalarCalibration",
    "apply_scalar_calibration",
    "axis_matrix",
    "fit_scalar",
    "invert_scalar_calibration",
    "scalar_jacobian",
    "scalar_residuals",
]

PARAMETER_NAMES = ("scale_x", "scale_y", "scale_z", "offset_x_nT", "offset_y_nT", "offset_z_nT",
                   "nonorth_xy_deg", "nonorth_xz_deg", "nonorth_yz_deg")
#: Nominal (prior) values: unit scales, zero offsets, orthogonal axes.
NOMINAL = (1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
_ANGLE = slice(6, 9)


def _internal(p: np.ndarray) -> np.ndarray:
    """Parameters with angles in radians (numerics) from the public vector (angles in degrees)."""
    q = np.array(p, dtype=float)
    q[..., _ANGLE] = np.deg2rad(q[..., _ANGLE])
    return q


def axis_matrix(eps_xy: float, eps_xz: float, eps_yz: float) -> tuple[np.ndarray, list[np.ndarray]]:
    """The sensor-axis matrix ``E`` (rows ``e_x, e_y, e_z``) and its derivatives.

    Parameters
    ----------
    eps_xy, eps_xz, eps_yz : float, rad

    Returns
    -------
    E : ndarray, shape (3, 3)
    dE : list of 3 ndarray, shape (3, 3)
        ``∂E/∂ε_xy, ∂E/∂ε_xz, ∂E/∂ε_yz``.
    """
    sxy, cxy = np.sin(eps_xy), np.cos(eps_xy)
    sxz, cxz = np.sin(eps_xz), np.cos(eps_xz)
    syz, cyz = np.sin(eps_yz), np.cos(eps_yz)
    w2 = 1.0 - sxz ** 2 - syz ** 2
    if w2 <= 0:
        raise InputError("nonorthogonality", None, "angles with sin²ε_xz + sin²ε_yz < 1",
                         f"{np.rad2deg(eps_xz):g}°, {np.rad2deg(eps_yz):g}°")
    w = np.sqrt(w2)
    e = np.array([[1.0, 0.0, 0.0], [sxy, cxy, 0.0], [sxz, syz, w]])
    d1 = np.zeros((3, 3))
    d1[1] = [cxy, -sxy, 0.0]
    d2 = np.zeros((3, 3))
    d2[2] = [cxz, 0.0, -sxz * cxz / w]
    d3 = np.zeros((3, 3))
    d3[2] = [0.0, cyz, -syz * cyz / w]
    return e, [d1, d2, d3]


def apply_scalar_calibration(params: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Calibrated field ``B = C(ε) S (r − O)``.

    Parameters
    ----------
    params : array_like, shape (9,)
        In the order of :data:`PARAMETER_NAMES` (angles in degrees).
    r : ndarray, shape (..., 3), nT
        Readings.

    Returns
    -------
    ndarray, shape (..., 3), nT
    """
    q = _internal(params)
    e, _ = axis_matrix(*q[_ANGLE])
    c = np.linalg.inv(e)
    return (np.asarray(r, dtype=float) - q[3:6]) * q[0:3] @ c.T


def invert_scalar_calibration(params: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Readings ``r = S⁻¹ E B + O`` that the calibration maps to ``b`` (the inverse of
    :func:`apply_scalar_calibration`).

    Parameters
    ----------
    params : array_like, shape (9,)
    b : ndarray, shape (..., 3), nT
    """
    q = _internal(params)
    e, _ = axis_matrix(*q[_ANGLE])
    return np.asarray(b, dtype=float) @ e.T / q[0:3] + q[3:6]


#: Condition number (column-normalised Jacobian) above which the fit warns.
COND_WARN = 1e6


def scalar_residuals(params: np.ndarray, r: np.ndarray, f: np.ndarray) -> np.ndarray:
    """``|B(p)| − F``, shape (N,), nT."""
    return np.linalg.norm(apply_scalar_calibration(params, r), axis=-1) - np.asarray(f, dtype=float)


def scalar_jacobian(params: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Analytic Jacobian ``∂|B|/∂p``, shape (N, 9), in the public units (per unit scale,
    per nT of offset, per degree of angle).

    Parameters
    ----------
    params : array_like, shape (9,)
    r : ndarray, shape (N, 3), nT
    """
    q = _internal(params)
    e, de = axis_matrix(*q[_ANGLE])
    c = np.linalg.inv(e)
    r = np.asarray(r, dtype=float)
    d = r - q[3:6]
    b = (d * q[0:3]) @ c.T
    bhat = b / np.linalg.norm(b, axis=1, keepdims=True)
    proj = bhat @ c                         # b̂ᵀ C, shape (N, 3): its column i times ∂B_i-term
    jac = np.empty((r.shape[0], 9))
    jac[:, 0:3] = proj * d
    jac[:, 3:6] = -proj * q[0:3]
    for k in range(3):
        jac[:, 6 + k] = -np.einsum("ni,ij,nj->n", proj, de[k], b) * (np.pi / 180.0)
    return jac


@dataclass(frozen=True)
class ScalarCalibration:
    """Result of a scalar calibration.

    Attributes
    ----------
    parameters : ndarray, shape (9,)
        Estimates in the order of ``parameter_names`` (angles in degrees).
    covariance : ndarray, shape (9, 9)
        Public units; held parameters have zero rows and columns.
    sigma : ndarray, shape (9,)
    free : tuple of str
        The parameters fitted (the rest were held at the prior).
    prior : ndarray, shape (9,)
    condition_number : float
        Of the column-normalised Jacobian of the free parameters.
    singular_values : ndarray
        Of the nT-equivalent Jacobian, descending.
    combination_sigma_nT : ndarray
        1σ of each singular direction, nT-equivalent.
    combinations : tuple of str
        Every singular direction, named.
    undetermined : tuple of str
        The named combinations the data cannot determine (1σ > ``tolerance_nT``).
    residual_std_before, residual_std_after, residual_mean_before, residual_mean_after : float, nT
        Of ``|B| − F`` with the prior and with the estimate.
    residuals : ndarray, shape (N,), nT
    n : int
    f_mean_nT : float
        Mean intensity, the nT-equivalent scale for scales and angles.
    iterations : int
    status : {"ok", "undetermined", "not_converged"}
        ``undetermined`` comes with an :class:`~fluxcal.errors.IllConditionedWarning` naming the
        condition number, ``not_converged`` with a :class:`~fluxcal.errors.ConvergenceWarning`.
    message : str
    parameter_names : tuple of str
    """

    parameters: np.ndarray
    covariance: np.ndarray
    sigma: np.ndarray
    free: tuple[str, ...]
    prior: np.ndarray
    condition_number: float
    singular_values: np.ndarray
    combination_sigma_nT: np.ndarray
    combinations: tuple[str, ...]
    undetermined: tuple[str, ...]
    residual_std_before: float
    residual_std_after: float
    residual_mean_before: float
    residual_mean_after: float
    residuals: np.ndarray
    n: int
    f_mean_nT: float
    iterations: int
    status: str
    message: str
    parameter_names: tuple[str, ...] = PARAMETER_NAMES

    def value(self, name: str) -> float:
        """Estimate of one parameter by name."""
        return float(self.parameters[self.parameter_names.index(name)])

    def cov(self, a: str, b: str) -> float:
        """Covariance of two parameters by name."""
        return float(self.covariance[self.parameter_names.index(a), self.parameter_names.index(b)])


def _name_combination(v: np.ndarray, names: list[str], fmean: float, min_coef: float = 0.1) -> str:
    """Name a unit vector in nT-equivalent parameter space, largest terms first."""
    v = v / np.linalg.norm(v)
    k = int(np.argmax(np.abs(v)))
    if v[k] < 0:
        v = -v
    order = np.argsort(-np.abs(v))
    terms = []
    for i in order:
        c = v[i]
        if abs(c) < min_coef and terms:
            break
        n = names[i]
        label = n if n.startswith("offset") else f"{n.replace('_deg', '_rad')}*{fmean:.0f}nT"
        terms.append(f"{'-' if c < 0 else '+'}{abs(c):.2f}*{label}")
    s = " ".join(terms)
    return s[1:] if s.startswith("+") else s


def fit_scalar(r: np.ndarray, f: np.ndarray, hold: dict[str, float | None] | None = None,
               prior: np.ndarray | None = None, tolerance_nT: float = 0.5, covariance: str = "batch",
               max_iterations: int = 50, source: str = "data") -> ScalarCalibration:
    """Fit scales, offsets and non-orthogonality angles to a scalar reference.

    Parameters
    ----------
    r : ndarray, shape (N, 3), nT
        Vector readings.
    f : ndarray, shape (N,), nT
        Scalar reference intensity.
    hold : dict of str to float or None, optional
        Parameters held fixed: name → value (None: the prior value).
    prior : array_like, shape (9,), optional
        Starting and prior values; default :data:`NOMINAL`.
    tolerance_nT : float
        A parameter combination whose 1σ exceeds this (nT-equivalent) is undetermined.
    covariance : {"batch", "white"}
        Batch-means sandwich (residuals correlated in time) or ``σ² (JᵀJ)⁻¹``.
    max_iterations : int
    source : str
        Name of the data, for messages.

    Returns
    -------
    ScalarCalibration

    Raises
    ------
    InputError
        Fewer samples than free parameters, unknown held parameter, every parameter held.
    ConvergenceError
        No decrease of the misfit could be found.
    """
    r = np.asarray(r, dtype=float)
    f = np.asarray(f, dtype=float)
    if r.ndim != 2 or r.shape[1] != 3 or f.shape != (r.shape[0],):
        raise InputError(source, None, "readings of shape (N, 3) and a scalar of shape (N,)",
                         f"{r.shape} and {f.shape}")
    p0 = np.array(NOMINAL if prior is None else prior, dtype=float)
    hold = dict(hold or {})
    for k, v in hold.items():
        if k not in PARAMETER_NAMES:
            raise InputError("--hold", None, f"parameter names among {', '.join(PARAMETER_NAMES)}", repr(k))
        if v is not None:
            p0[PARAMETER_NAMES.index(k)] = float(v)
    free_idx = [i for i, n in enumerate(PARAMETER_NAMES) if n not in hold]
    if not free_idx:
        raise InputError("--hold", None, "at least one free parameter", "all nine held")
    n = r.shape[0]
    if n <= len(free_idx):
        raise InputError(source, None, f"more samples than free parameters ({len(free_idx)})", f"{n} samples",
                         "supply more data or hold parameters with --hold")
    if covariance not in ("batch", "white"):
        raise InputError("--covariance", None, "batch or white", repr(covariance))
    fmean = float(np.mean(f))
    # nT-equivalent scaling of the free parameters
    unit = np.array([1 / fmean] * 3 + [1.0] * 3 + [np.rad2deg(1 / fmean)] * 3)[free_idx]
    names = [PARAMETER_NAMES[i] for i in free_idx]
    p = p0.copy()
    res0 = scalar_residuals(p, r, f)
    res = res0
    cost = float(res @ res)
    it = 0
    converged = False
    while it < max_iterations:
        it += 1
        jx = scalar_jacobian(p, r)[:, free_idx] * unit
        # steps from the normal equations (fast; their precision, about sqrt(eps) of the largest
        # singular value, is ample for a step); the final covariance uses the SVD of jx itself
        w, v = np.linalg.eigh(jx.T @ jx)
        w, v = w[::-1], v[:, ::-1]
        s = np.sqrt(np.maximum(w, 0.0))
        ok = s > s[0] * 1e-7
        ur = np.zeros_like(s)
        ur[ok] = (v[:, ok].T @ (jx.T @ res)) / s[ok]       # = Uᵀ res on the kept directions
        # noise level after the linearised full step (the fit is nearly linear near the solution)
        sig_r = np.sqrt(max(cost - float(ur @ ur), 0.0) / max(n - len(free_idx), 1))
        keep = ok & (sig_r / np.maximum(s, 1e-300) <= tolerance_nT)
        if not keep.any():
            keep[0] = True
        dx = -(v[:, keep] @ (ur[keep] / s[keep]))
        lam = 1.0
        while True:
            trial = p.copy()
            trial[free_idx] += lam * dx * unit
            try:
                rt = scalar_residuals(trial, r, f)
            except InputError:
                rt = None
            if rt is not None and np.all(np.isfinite(rt)) and float(rt @ rt) <= cost * (1 + 1e-12):
                break
            lam *= 0.5
            if lam < 1e-8:
                break
        if lam < 1e-8:      # no step lowers the misfit: at the minimum to machine precision
            converged = True
            break
        step = float(np.max(np.abs(lam * dx)))
        p, res, new = trial, rt, float(rt @ rt)
        done = step < 1e-7 or abs(cost - new) <= 1e-14 * max(cost, 1e-300)
        cost = new
        if done:
            converged = True
            break
    if not np.all(np.isfinite(res)):  # pragma: no cover - guarded by the line search
        raise ConvergenceError(f"{source}: the scalar calibration did not converge (non-finite misfit)")
    # covariance in nT-equivalent units, then public units
    jx = scalar_jacobian(p, r)[:, free_idx] * unit
    u, s, vt = np.linalg.svd(jx, full_matrices=False)
    dof = max(n - len(free_idx), 1)
    sig2 = float(res @ res) / dof
    s_safe = np.maximum(s, s[0] * 1e-15 if s[0] > 0 else 1e-300)
    if covariance == "batch":
        # batch means of the projected residuals: the variance of each singular direction allowing
        # for residuals correlated in time; never less than the white-noise value (diagonal in the
        # SVD basis: a 9 x 9 matrix from a few dozen blocks is too noisy to use whole)
        nb = int(min(64, max(8, n // 50)))
        g = np.array([u[blk].T @ res[blk] for blk in np.array_split(np.arange(n), nb)])
        g = g - g.mean(axis=0)
        batch = np.sum(g * g, axis=0) * nb / (nb - 1) * n / dof
        mid = np.diag(np.maximum(batch, sig2))
    else:
        mid = sig2 * np.eye(len(s))
    cov_svd = (mid / s_safe[:, None]) / s_safe[None, :]
    cov_x = vt.T @ cov_svd @ vt
    comb_sigma = np.sqrt(np.diag(cov_svd))
    cov = np.zeros((9, 9))
    cov[np.ix_(free_idx, free_idx)] = cov_x * unit[:, None] * unit[None, :]
    sigma = np.sqrt(np.maximum(np.diag(cov), 0.0))
    # condition number of the column-normalised Jacobian
    jn = jx / np.linalg.norm(jx, axis=0)
    sn = np.linalg.svd(jn, compute_uv=False)
    cond = float(sn[0] / sn[-1]) if sn[-1] > 0 else float("inf")
    combos = tuple(_name_combination(v, names, fmean) for v in vt)
    und = tuple(c for c, sg in zip(combos, comb_sigma, strict=True) if not sg <= tolerance_nT)
    status = "undetermined" if und else "ok"
    msg = (f"{len(und)} of {len(free_idx)} parameter combinations undetermined (1 sigma > {tolerance_nT:g} nT); "
           "they stay at the prior values" if und else f"all {len(free_idx)} free parameters determined")
    if cond > COND_WARN:
        warnings.warn(IllConditionedWarning(
            f"{source}: the scalar calibration design is ill-conditioned (condition number {cond:.3g} of the "
            f"column-normalised Jacobian); {msg}"), stacklevel=2)
    if not converged:
        status = "not_converged"
        msg = (f"Gauss-Newton stopped at the iteration limit ({max_iterations}) before its tolerance; "
               f"the estimates may be inaccurate; {msg}")
        warnings.warn(ConvergenceWarning(f"{source}: scalar calibration: {msg}"), stacklevel=2)
    return ScalarCalibration(
        parameters=p, covariance=cov, sigma=sigma, free=tuple(names), prior=p0, condition_number=cond,
        singular_values=s, combination_sigma_nT=comb_sigma, combinations=combos, undetermined=und,
        residual_std_before=float(np.std(res0)), residual_std_after=float(np.std(res)),
        residual_mean_before=float(np.mean(res0)), residual_mean_after=float(np.mean(res)),
        residuals=res, n=n, f_mean_nT=fmean, iterations=it, status=status, message=msg)
