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

The fit minimises ``Σ (|B_k(p)| − F_k)²`` by Levenberg–Marquardt on column-scaled parameters
(:mod:`fluxcal.natural._lm`) with the analytic Jacobian::

    ∂|B|/∂p = b̂ · ∂B/∂p,   ∂B/∂s_i = C[:, i] (r_i − O_i),   ∂B/∂O_i = −s_i C[:, i],
    ∂B/∂ε = −C (∂E/∂ε) B

Identifiability: the Jacobian is expressed in "nT-equivalent" units (scales and angles
multiplied by the mean intensity ``F̄``, offsets in nT) and decomposed by SVD.  A right
singular vector whose 1σ (in nT, with the reported sigma method) exceeds ``tolerance_nT`` is an
*undetermined combination*: it is named and held exactly at the prior — the solver runs over
the determined subspace only, and the decision is repeated at the estimate until it no longer
changes.  With every combination determined this is the plain least-squares minimum.  Held
parameters are fixed at their prior values.  The covariance is the sandwich
``(JᵀJ)⁻¹ S (JᵀJ)⁻¹`` with the long-run score covariance ``S`` chosen by the residuals'
autocorrelation (:mod:`fluxcal.natural._longrun`: ``white``, ``hac-ar1`` or ``batch-spread``),
named in ``sigma_method``.  The vector noise reaches ``|B| − F`` through ``b̂ᵀ C S = −∂|B|/∂O``, which
turns with the field: those rows are passed as the noise ``loadings``, so ``hac-ar1`` models the
residual as projected vector noise plus scalar noise rather than as one stationary AR(1) process.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fluxcal._results import covariance_by_name
from fluxcal._thresholds import ILL_CONDITIONED_DESIGN
from fluxcal.errors import ConvergenceError, ConvergenceWarning, FluxcalWarning, IllConditionedWarning, InputError
from fluxcal.natural._lm import levenberg_marquardt
from fluxcal.natural._longrun import METHODS as _METHODS
from fluxcal.natural._longrun import LongRun, long_run_covariance
from fluxcal.natural._tsqr import thin_qr, thin_svd, tsqr_r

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


#: Condition number (column-normalised Jacobian) above which the fit warns
#: (:data:`fluxcal._thresholds.ILL_CONDITIONED_DESIGN`, shared with the offsets fit).
COND_WARN = ILL_CONDITIONED_DESIGN


def _lincomb(coef: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``Σ_j coef_j rows_j`` over the non-zero ``coef_j`` (``rows`` shape (3, N)); a zero term adds nothing."""
    out: np.ndarray | None = None
    for cj, xj in zip(coef.tolist(), rows, strict=True):
        if cj == 0.0:
            continue
        out = cj * xj if out is None else out + cj * xj
    return np.zeros(rows.shape[1]) if out is None else out


def _field_t(q: np.ndarray, rt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Calibrated field, component-major: ``B`` (3, N), ``|B|`` (N,) and ``C`` (3, 3).

    ``q`` the internal parameters (angles in radians), ``rt`` the readings transposed, shape (3, N),
    C-contiguous.  ``B_i = Σ_j (C S)_ij r_j − (C S O)_i``, elementwise over the three component rows
    (``C`` is lower triangular: its zeros are skipped; a (N, 3) @ (3, 3) product is memory-bound and
    runs threaded BLAS for no gain).
    """
    e, _ = axis_matrix(*q[_ANGLE])
    c = np.linalg.inv(e)
    m = c * q[0:3]
    off = m @ q[3:6]
    b = np.empty(rt.shape)
    for i in range(3):
        b[i] = _lincomb(m[i], rt)
        if off[i] != 0.0:
            b[i] -= off[i]
    bn = np.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
    return b, bn, c


def _jacobian_t(q: np.ndarray, rt: np.ndarray, b: np.ndarray, bn: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``∂|B|/∂p`` component-major, shape (9, N), public units, from :func:`_field_t`'s outputs."""
    _, de = axis_matrix(*q[_ANGLE])
    inv = 1.0 / bn
    jt = np.empty((9, b.shape[1]))
    proj = [_lincomb(c[:, j], b) * inv for j in range(3)]            # (b̂ᵀ C)_j
    for j in range(3):
        np.multiply(proj[j], rt[j] - q[3 + j] if q[3 + j] != 0.0 else rt[j], out=jt[j])
        np.multiply(proj[j], -q[j], out=jt[3 + j])
    # ∂|B|/∂ε_k = −b̂ᵀ C (∂E/∂ε_k) B = −Σ_i (b̂ᵀ C)_i ((∂E/∂ε_k) B)_i, in degrees
    for k in range(3):
        acc: np.ndarray | None = None
        for i in range(3):
            row = de[k][i] * (-np.pi / 180.0)
            if not np.any(row):
                continue
            term = proj[i] * _lincomb(row, b)
            acc = term if acc is None else acc + term
        jt[6 + k] = 0.0 if acc is None else acc
    return jt


def scalar_residuals(params: np.ndarray, r: np.ndarray, f: np.ndarray) -> np.ndarray:
    """``|B(p)| − F``, shape (N,), nT (``r`` shape (N, 3); any (..., 3) gives shape (...))."""
    r = np.asarray(r, dtype=float)
    rt = np.ascontiguousarray(r.reshape(-1, 3).T)
    return _field_t(_internal(params), rt)[1].reshape(r.shape[:-1]) - np.asarray(f, dtype=float)


def scalar_jacobian(params: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Analytic Jacobian ``∂|B|/∂p``, shape (N, 9), in the public units (per unit scale,
    per nT of offset, per degree of angle)::

        ∂|B|/∂s_i = (b̂ᵀC)_i (r_i − O_i),   ∂|B|/∂O_i = −(b̂ᵀC)_i s_i,   ∂|B|/∂ε = −b̂ᵀ C (∂E/∂ε) B

    Parameters
    ----------
    params : array_like, shape (9,)
    r : ndarray, shape (N, 3), nT

    Returns
    -------
    ndarray, shape (N, 9)
        A transposed view of a component-major array (Fortran order).
    """
    q = _internal(params)
    rt = np.ascontiguousarray(np.asarray(r, dtype=float).T)
    return _jacobian_t(q, rt, *_field_t(q, rt)).T


class _ScalarModel:
    """Residuals and Jacobian of one record, the readings held component-major; the Jacobian reuses the
    field of the last residual evaluation when it is asked at the same parameters (the accepted trial)."""

    def __init__(self, r: np.ndarray, f: np.ndarray) -> None:
        self.rt = np.ascontiguousarray(np.asarray(r, dtype=float).T)
        self.f = np.asarray(f, dtype=float)
        self._last: tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None

    def residuals(self, params: np.ndarray) -> np.ndarray:
        """``|B| − F``, shape (N,), nT; raises :class:`~fluxcal.errors.InputError` outside the angles' domain."""
        q = _internal(params)
        fld = _field_t(q, self.rt)
        self._last = (q, fld)
        return fld[1] - self.f

    def jacobian_t(self, params: np.ndarray) -> np.ndarray:
        """``∂|B|/∂p`` transposed, shape (9, N), public units."""
        q = _internal(params)
        if self._last is not None and np.array_equal(self._last[0], q):
            fld = self._last[1]
        else:
            fld = _field_t(q, self.rt)
        return _jacobian_t(q, self.rt, *fld)


@dataclass(frozen=True)
class ScalarCalibration:
    """Result of a scalar calibration.

    Attributes
    ----------
    parameters : ndarray, shape (9,)
        Estimates in the order of ``parameter_names`` (angles in degrees): the prior moved only
        along the determined combinations.
    covariance : ndarray, shape (9, 9)
        Public units, of the *full* model (every free parameter free), with the long-run score
        covariance of ``sigma_method``: large along undetermined combinations, which is what the
        data say about them.  Held parameters have zero rows and columns.
    sigma : ndarray, shape (9,)
    free : tuple of str
        The parameters fitted (the rest were held at the prior).
    prior : ndarray, shape (9,)
    condition_number : float
        Of the column-normalised Jacobian of the free parameters.
    singular_values : ndarray
        Of the nT-equivalent Jacobian, descending.
    combination_sigma_nT : ndarray
        1σ of each singular direction of the full model, nT-equivalent.
    combinations : tuple of str
        Every singular direction, named.
    undetermined : tuple of str
        The named combinations held at the prior (1σ > ``tolerance_nT`` with the reported sigma
        method), best determined first.
    determined_vectors : ndarray, shape (k, F)
        Unit vectors over the free parameters (nT-equivalent units) of the determined
        combinations, best determined first; the largest coefficient is positive.
    determined_value_nT, determined_sigma_nT : ndarray, shape (k,)
        ``v · (x − x_prior)`` in nT-equivalent units and its 1σ (sandwich with ``sigma_method``,
        the undetermined combinations held).
    determined_names : tuple of str, length k
    undetermined_vectors : ndarray, shape (F − k, F)
        Orthonormal basis of the held combinations: ``undetermined_vectors @ (x − x_prior) = 0``.
    undetermined_sigma_nT : ndarray, shape (F − k,)
        Their 1σ if they were freed (full model), nT-equivalent.
    sigma_method : str
        ``white``, ``hac-ar1``, ``newey-west`` or ``batch-spread`` (:mod:`fluxcal.natural._longrun`), or
        ``short-record-ar1-bound`` (:func:`_long_run`: too few effective samples to estimate the
        residuals' correlation; the sigmas are conservative bounds and ``sigma_warning`` says so).
    sigma_method_detail : str
    residual_autocorrelation : float
        Lag-1 autocorrelation of the residuals.
    residual_std_before, residual_std_after, residual_mean_before, residual_mean_after : float, nT
        Of ``|B| − F`` with the prior and with the estimate.
    residuals : ndarray, shape (N,), nT
    n : int
    f_mean_nT : float
        Mean intensity, the nT-equivalent scale for scales and angles.
    iterations : int
    status : {"ok", "undetermined", "drift", "step", "not_converged", "valley"}
        ``undetermined`` comes with an :class:`~fluxcal.errors.IllConditionedWarning` naming the
        condition number when it exceeds :data:`COND_WARN`.  At the iteration limit with the remaining step
        above :data:`STAT_CHI2_TOL` in χ²: ``valley`` when that step runs mostly along a combination whose
        1σ exceeds :data:`VALLEY_SIGMA_NT` (a flat valley), else ``not_converged``; both with a
        :class:`~fluxcal.errors.ConvergenceWarning` and ``valley`` filled.
    message : str
    tolerance_nT : float
    parameter_names : tuple of str
    drift_test : dict
        The trend/step test on per-block estimates of the determined combinations
        (:func:`_drift_test`); a drift or step found sets ``status`` to ``drift`` or ``step`` when it
        would be ``ok`` (an ``undetermined`` status stays; ``drift_test["status"]`` and the message
        say it).
    valley : dict
        Empty when the solver converged; else :func:`_valley` at the estimate: the combination along which
        the misfit still falls, its 1σ, how far the fit moved along it and how far the local model's
        minimum lies, in sigmas.
    block_check : dict
        Whether the sigma a block alone would report ranks the blocks (:func:`_block_check`): weighted and
        unweighted block ratios, the between-block scatter the block sigmas miss, a verdict and its reason.
    sigma_warning : str
        Empty, or why the sigmas are conservative bounds (a record too short to estimate the
        residuals' correlation: ``sigma_method`` :data:`SHORT_METHOD`).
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
    determined_vectors: np.ndarray = field(default_factory=lambda: np.zeros((0, 9)))
    determined_value_nT: np.ndarray = field(default_factory=lambda: np.zeros(0))
    determined_sigma_nT: np.ndarray = field(default_factory=lambda: np.zeros(0))
    determined_names: tuple[str, ...] = ()
    undetermined_vectors: np.ndarray = field(default_factory=lambda: np.zeros((0, 9)))
    undetermined_sigma_nT: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sigma_method: str = "white"
    sigma_method_detail: str = ""
    residual_autocorrelation: float = float("nan")
    tolerance_nT: float = 0.5
    parameter_names: tuple[str, ...] = PARAMETER_NAMES
    sigma_warning: str = ""
    drift_test: dict[str, Any] = field(default_factory=dict)
    valley: dict[str, Any] = field(default_factory=dict)
    block_check: dict[str, Any] = field(default_factory=dict)

    def value(self, name: str) -> float:
        """Estimate of one parameter by name."""
        return float(self.parameters[self.parameter_names.index(name)])

    def cov(self, a: str, b: str) -> float:
        """Covariance of two parameters by name."""
        return covariance_by_name(self.parameter_names, self.covariance, a, b)

    def unit_nT(self) -> np.ndarray:
        """nT-equivalent size of one public unit of each free parameter, shape (F,)."""
        return _unit(self.f_mean_nT)[[self.parameter_names.index(k) for k in self.free]]

    def to_dict(self) -> dict[str, Any]:
        """The result's keys of SCALAR.json (CONTRACT §6), JSON-ready.

        ``determined``: one entry per determined combination, best first, with its unit
        coefficient vector over the free parameters (nT-equivalent units), ``value_nT``,
        ``sigma_nT`` and ``sigma_method``; ``undetermined``: the held combinations by name, with
        ``undetermined_combinations`` giving their vectors and their 1σ if freed.
        """
        names = self.parameter_names

        def vec(v: np.ndarray) -> dict[str, float]:
            return {k: float(c) for k, c in zip(self.free, v.tolist(), strict=True)}

        return {
            "parameters": dict(zip(names, self.parameters.tolist(), strict=True)),
            "sigma": dict(zip(names, self.sigma.tolist(), strict=True)),
            "condition_number": self.condition_number,
            "undetermined": list(self.undetermined),
            "residual_std_nT_before": self.residual_std_before,
            "residual_std_nT_after": self.residual_std_after,
            "residual_mean_nT_before": self.residual_mean_before,
            "residual_mean_nT_after": self.residual_mean_after,
            "determined": [{"combination": vec(v), "name": nm, "value_nT": float(x), "sigma_nT": float(s),
                            "sigma_method": self.sigma_method}
                           for v, nm, x, s in zip(self.determined_vectors, self.determined_names,
                                                  self.determined_value_nT.tolist(),
                                                  self.determined_sigma_nT.tolist(), strict=True)],
            "undetermined_combinations": [{"combination": vec(v), "name": nm, "sigma_if_free_nT": float(s)}
                                          for v, nm, s in zip(self.undetermined_vectors, self.undetermined,
                                                              self.undetermined_sigma_nT.tolist(), strict=True)],
            "sigma_method": self.sigma_method,
            "sigma_method_detail": self.sigma_method_detail,
            "sigma_warning": self.sigma_warning,
            "drift_test": self.drift_test,
            "valley": self.valley,
            "block_check": self.block_check,
            "residual_autocorrelation_lag1": self.residual_autocorrelation,
            "tolerance_nT": self.tolerance_nT,
            "combination_units": f"nT-equivalent: offsets in nT, scales and angles (rad) times mean F "
                                 f"{self.f_mean_nT:.1f} nT",
            "combinations": [{"combination": c, "sigma_nT": s, "singular_value": sv}
                             for c, s, sv in zip(self.combinations, self.combination_sigma_nT.tolist(),
                                                 self.singular_values.tolist(), strict=True)],
            "free": list(self.free),
            "held": {n: float(v) for n, v in zip(names, self.parameters.tolist(), strict=True) if n not in self.free},
            "prior": dict(zip(names, self.prior.tolist(), strict=True)),
            "covariance": self.covariance.tolist(),
            "samples": self.n,
            "iterations": self.iterations,
            "status": self.status,
            "message": self.message,
        }


def _unit(fmean: float) -> np.ndarray:
    """nT-equivalent size of one public unit of each of the nine parameters."""
    return np.array([fmean] * 3 + [1.0] * 3 + [np.deg2rad(1.0) * fmean] * 3)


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


def _sign(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` with their largest-magnitude coefficient made positive."""
    v = np.atleast_2d(v).copy()
    for i in range(v.shape[0]):
        if v[i, int(np.argmax(np.abs(v[i])))] < 0:
            v[i] = -v[i]
    return v


#: Singular values below this fraction of the largest are numerically zero (never stepped, never determined).
NUMERICAL_RANK_RTOL = 1e-12


#: Effective samples per free parameter, counted with the upper confidence bound of the residuals'
#: lag-1 correlation, below which the record is too short to estimate that correlation: the
#: conservative sigma (:func:`_long_run`) is reported, with a warning.
SHORT_NEFF_PER_PARAMETER = 4.0
#: One-sided normal quantile of the upper confidence bound of the lag-1 correlation (95 %).
RHO_UPPER_Z = 1.645
#: ``sigma_method`` of the conservative short-record sigma.
SHORT_METHOD = "short-record-ar1-bound"


#: Relative uncertainty of the AR(1) sigma that the lag-1 correlation's own spread causes,
#: ``1 / sqrt(N (1 − ρ²))`` (from ``d ln sqrt((1 + ρ)/(1 − ρ)) / dρ = 1/(1 − ρ²)`` and ``sd(ρ̂) = sqrt((1 − ρ²)/N)``),
#: above which the record is too short to estimate the correlation.
SHORT_SIGMA_REL = 0.2


def _rho_upper(rho: float, n: int, k: int, z: float = RHO_UPPER_Z) -> float:
    """Upper confidence bound of the residuals' lag-1 correlation (dimensionless; ``z = 1.645``: 95 %).

    The sample value is biased low by ``(1 + 4ρ)/N`` for an AR(1) process (Marriott & Pope 1954) and
    by about ``k/N`` more for residuals of ``k`` fitted parameters; its spread is
    ``sqrt((1 − ρ²)/N)``.  Capped at ``1 − 1/N`` (the whole record one effective sample).  ``z = 0``
    gives the bias-corrected estimate.
    """
    r = float(np.clip(rho, -1.0, 1.0)) if np.isfinite(rho) else 0.0
    bias = (1.0 + 4.0 * max(r, 0.0) + k) / n
    spread = np.sqrt(max(1.0 - r * r, 1.0 / n) / n)
    return float(min(max(r, 0.0) + bias + z * spread, 1.0 - 1.0 / n))


def _long_run(a: np.ndarray, e: np.ndarray, method: str, dof: int, loadings: np.ndarray | None = None
              ) -> LongRun:
    """:func:`~fluxcal.natural._longrun.long_run_covariance`, tested for a record too short for it.

    With ``method="auto"``, at every length, from the noise model's ``ρ``
    (:func:`fluxcal.natural._longrun._vector_share` with ``loadings``) bias-corrected to ``ρ_c``
    (:func:`_rho_upper` with ``z = 0``): the effective sample size ``N (1 − ρ_c)/(1 + ρ_c)`` and the AR(1)
    sigma's own relative uncertainty ``1/sqrt(N (1 − ρ_c²))``; with fewer than
    :data:`SHORT_NEFF_PER_PARAMETER` effective samples per column of ``a``, an uncertainty above
    :data:`SHORT_SIGMA_REL` for residuals found correlated (or below the 32 samples the long-run methods
    need, when a Ljung–Box test rejects white residuals at 1 %) the correlation cannot be estimated from
    the record, and the score covariance is the
    AR(1) one at ``ρ_u`` (with the vector share ``φ``): ``S = σ² Aᵀ R(ρ_u) A`` with
    ``σ² = eᵀe / max(N − tr(H R), 1)`` (the residuals
    lack the fitted part ``H``), scaled up where needed so that no direction's variance is below the
    chosen method's.
    """
    lr = long_run_covariance(a, e, method, dof, loadings)
    n, k = a.shape
    if method != "auto" or n <= k:
        return lr
    from fluxcal.natural._longrun import _vector_share, ar1_gram

    # the noise's own lag-1 correlation: with turning loadings the residual's is lower (it decorrelates
    # with the field direction), so the bound is on the noise model's rho
    w = None if loadings is None else np.asarray(loadings, dtype=float)
    if w is None:
        phi, rho = 0.0, lr.rho1
    else:       # the hac-ar1 sandwich's own split when it was computed (the same e, w and lag-1 value)
        phi, rho = lr.vector_share if lr.vector_share is not None else _vector_share(e, w, lr.rho1)
    rho_u = _rho_upper(max(rho, lr.rho1), n, k)
    rho_c = _rho_upper(max(rho, lr.rho1), n, k, z=0.0)
    n_eff = n * (1.0 - rho_c) / (1.0 + rho_c)
    rel = 1.0 / np.sqrt(n * (1.0 - rho_c * rho_c))
    short = (n_eff < SHORT_NEFF_PER_PARAMETER * k or (rel > SHORT_SIGMA_REL and lr.method != "white")
             or (n < 32 and lr.ljung_box_p <= 0.01))
    if not short:
        return lr

    def filt(x: np.ndarray) -> np.ndarray:
        return ar1_gram(x, rho_u)

    m = (1.0 - phi) * filt(a)                        # Aᵀ R(ρ_u) A, R the residual model's correlation
    if w is not None and phi > 0:
        wn = float(np.mean(np.sum(w ** 2, axis=1)))
        for i in range(w.shape[1]):
            m = m + phi / wn * filt(a * w[:, i:i + 1])
    m = 0.5 * (m + m.T)
    tr_hr = float(np.trace(np.linalg.solve(a.T @ a, m)))
    var = float(e @ e) / max(n - tr_hr, 1.0)
    s = var * m
    # never below the chosen method's in any direction: scaled by the largest generalised eigenvalue above 1
    try:
        grow = float(np.max(np.real(np.linalg.eigvals(np.linalg.solve(s, lr.s)))))
    except np.linalg.LinAlgError:  # pragma: no cover - s is positive definite for a full-rank design
        return lr
    s = s * max(grow, 1.0)
    return LongRun(s, SHORT_METHOD,
                   f"record too short to estimate the residuals' correlation (lag-1 {lr.rho1:.3f}, upper 95 % bound "
                   f"{rho_u:.3f}; bias-corrected {rho_c:.3f}: {n_eff:.1f} effective samples for {k} combinations, the "
                   f"AR(1) sigma uncertain by {100 * rel:.0f} %): conservative AR(1) sandwich "
                   f"at the upper bound", lr.rho1, lr.ljung_box_p, 0, float("nan"))


def _sandwich(a: np.ndarray, e: np.ndarray, method: str, dof: int, loadings: np.ndarray | None = None
              ) -> tuple[np.ndarray, LongRun]:
    """Covariance ``(AᵀA)⁻¹ S (AᵀA)⁻¹`` of the coefficients of the columns of ``a`` (full column rank).

    Computed through ``A = Q R`` (``S(A) = Rᵀ S(Q) R``), never through the normal equations.
    """
    q, rr = thin_qr(a)
    lr = _long_run(q, e, method, dof, loadings)
    rinv = np.linalg.solve(rr, np.eye(rr.shape[0]))
    return rinv @ lr.s @ rinv.T, lr


def _direction_sigmas(jx: np.ndarray, e: np.ndarray, method: str, dof: int, loadings: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, LongRun]:
    """SVD of the full nT-equivalent Jacobian and each singular direction's 1σ (full model).

    Returns ``s, vt, sigma, cov_svd, longrun``; directions with a numerically zero singular value
    get a sigma of 1e20 nT-equivalent (unknown).
    """
    u, s, vt = thin_svd(jx)
    ok = s > s[0] * NUMERICAL_RANK_RTOL if s[0] > 0 else np.zeros(s.shape, dtype=bool)
    lr = _long_run(u[:, ok], e, method, dof, loadings)       # A = U S: (AᵀA)⁻¹ S(A) (AᵀA)⁻¹ = S⁻¹ S(U) S⁻¹
    cov_svd = np.zeros((s.size, s.size))
    cov_svd[np.ix_(ok, ok)] = lr.s / s[ok][:, None] / s[ok][None, :]
    idx = np.flatnonzero(~ok)
    cov_svd[idx, idx] = 1e40      # numerically zero singular value: unknown (1e20 nT-equivalent)
    return s, vt, np.sqrt(np.diag(cov_svd)), cov_svd, lr


#: Remaining Gauss–Newton step, as a χ² in the reported sigma method's covariance, below which a fit stopped at
#: its iteration limit is converged statistically (the step is below 0.1σ jointly in every direction).
STAT_CHI2_TOL = 0.01
#: 1σ (nT-equivalent) above which the combination carrying an unconverged fit's remaining step is a flat
#: valley (``status`` ``valley``): the default ``tolerance_nT`` of :func:`fit_scalar`, which holds it at the prior.
VALLEY_SIGMA_NT = 0.5


def _valley(jx: np.ndarray, res: np.ndarray, s: np.ndarray, vt: np.ndarray, dsig: np.ndarray, lr: LongRun,
            x_move: np.ndarray, names: list[str], fmean: float) -> dict[str, Any]:
    """Where an unconverged fit stands: the remaining Gauss–Newton step measured in sigmas.

    With ``J = U diag(s) Vᵀ`` (nT-equivalent, at the estimate) the undamped step is ``δ = −V diag(1/s) Uᵀ e``;
    along singular direction ``i`` it is ``t_i = −(Uᵀe)_i / sqrt(S_ii)`` of that direction's 1σ (``S`` the
    long-run score covariance of ``U`` with the reported method), and the decrease it promises is
    ``χ² = (Uᵀe)ᵀ S⁻¹ (Uᵀe)`` in that covariance (``(Uᵀe)ᵀ(Uᵀe)/σ²`` with the white one).  The *valley* is
    the direction that carries the largest ``|t_i|``: the misfit still falls along it.

    Returns
    -------
    dict
        ``combination`` (name), ``vector`` (unit, over the free parameters, nT-equivalent), ``sigma_nT``
        (its 1σ), ``moved_sigma`` (the fit's move from the prior along it, in its 1σ), ``remaining_step_sigma``
        (``t_i``), ``remaining_chi2`` (honest χ² of the whole remaining step), ``remaining_chi2_white`` and
        ``statistically_converged`` (``remaining_chi2 <= STAT_CHI2_TOL``).
    """
    ok = s > s[0] * NUMERICAL_RANK_RTOL if s[0] > 0 else np.zeros(s.shape, dtype=bool)
    ur = (vt[ok] @ (jx.T @ res)) / s[ok]                   # Uᵀ e without forming U
    var = float(res @ res) / max(res.size - int(ok.sum()), 1)
    t = -ur / np.sqrt(np.maximum(np.diag(lr.s), 1e-300))
    try:
        chi2 = float(ur @ np.linalg.solve(lr.s, ur))
    except np.linalg.LinAlgError:  # pragma: no cover - lr.s is positive definite for a full-rank design
        chi2 = float(t @ t)
    i = int(np.argmax(np.abs(t)))
    v = vt[ok][i]
    sign = 1.0 if v[int(np.argmax(np.abs(v)))] > 0 else -1.0
    v = sign * v
    return {"combination": _name_combination(v, names, fmean),
            "vector": {k: float(c) for k, c in zip(names, v.tolist(), strict=True)},
            "sigma_nT": float(dsig[ok][i]), "moved_sigma": float(v @ x_move / dsig[ok][i]),
            "remaining_step_sigma": float(sign * t[i]), "remaining_chi2": chi2,
            "remaining_chi2_white": float(ur @ ur) / var, "sigma_method": lr.method,
            "statistically_converged": bool(chi2 <= STAT_CHI2_TOL)}


#: Consecutive blocks of the drift/step test (:func:`_drift_test`) and its family-wise level.
DRIFT_BLOCKS = 8
DRIFT_ALPHA = 0.05


def _block_estimates(a: np.ndarray, res: np.ndarray, parts: list[np.ndarray]) -> np.ndarray | str:
    """Per block, the linearised step ``argmin ||e_b − A_b δ||`` (shape (K, k)), or why a block cannot give it."""
    est = np.empty((len(parts), a.shape[1]))
    for i, idx in enumerate(parts):
        # least squares through the QR of [A_b | e_b]: R₁ δ = Qᵀe, with lstsq's rank rule (rcond = ε max(N_b, k))
        rr = tsqr_r(np.column_stack([a[idx], res[idx]]))
        uk, sk, vtk = np.linalg.svd(rr[:, :-1], full_matrices=False)
        if sk.size < a.shape[1] or not sk[-1] > np.finfo(float).eps * max(idx.size, a.shape[1]) * sk[0]:
            return f"block {i + 1} of {len(parts)} does not determine every combination"
        est[i] = vtk.T @ ((uk.T @ rr[:, -1]) / sk)
    return est


#: Blocks of the sigma-ranking check (:func:`_block_check`) and the range of its weighted ratio called honest.
RANK_BLOCKS = 8
RANK_RANGE = (0.7, 1.5)


def _block_check(jx: np.ndarray, res: np.ndarray, dvec: np.ndarray, names: tuple[str, ...], method: str,
                 loadings: np.ndarray) -> dict[str, Any]:
    """Do the per-block sigmas rank the blocks?  The record cut into :data:`RANK_BLOCKS` consecutive blocks.

    In each block the determined combinations are re-estimated (one linearised step, nT-equivalent) and
    given the sigma a fit of that block alone would report (the method chosen on every direction of the
    block's Jacobian, as :func:`fit_scalar` does, then the sandwich on the determined combinations).
    Per combination: the *unweighted* ratio ``std(δ_b) / rms(σ_b)`` and the *weighted* one
    ``sqrt(Q / (K − 1))`` with ``Q = Σ ((δ_b − δ̄_w)/σ_b)²`` about the inverse-variance mean (1 for sigmas
    that rank the blocks), the p-value of ``Q`` against χ²(K − 1), and the between-block scatter the
    sigmas miss, ``τ`` (DerSimonian–Laird: ``(Q − (K − 1)) / (Σw − Σw²/Σw)``, zero when ``Q < K − 1``),
    which a block's sigma lacks in quadrature.  The verdict is ``rank`` when every weighted ratio lies in
    :data:`RANK_RANGE`, else ``do_not_rank`` with the reason.

    Returns
    -------
    dict
        ``tested``, ``blocks``, ``verdict`` (``rank``, ``do_not_rank`` or ``not_tested``), ``reason`` and
        ``combinations`` (per combination ``name``, ``ratio_unweighted``, ``ratio_weighted``, ``q_p_value``,
        ``tau_nT``, ``block_sigma_nT`` (min, max)).
    """
    from scipy import special  # the t and chi2 tails of scipy.stats, without importing scipy.stats

    n, k, kb = res.size, dvec.shape[0], RANK_BLOCKS
    out: dict[str, Any] = {"tested": False, "blocks": kb, "verdict": "not_tested", "range": list(RANK_RANGE),
                           "combinations": []}
    if k == 0 or n < kb * max(8 * k, 32):
        out["reason"] = f"needs {kb} blocks of at least {max(8 * k, 32)} samples and a determined combination"
        return out
    parts = np.array_split(np.arange(n), kb)
    a = jx @ dvec.T
    est = _block_estimates(a, res, parts)
    if isinstance(est, str):
        out["reason"] = est
        return out
    sig = np.empty((kb, k))
    for i, idx in enumerate(parts):
        e_b = res[idx] - a[idx] @ est[i]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # the method as a fit of the block chooses it: on every direction
            lr_b = _direction_sigmas(jx[idx], e_b, method, max(idx.size - jx.shape[1], 1), loadings[idx])[4]
            cov_b, _ = _sandwich(a[idx], e_b, "auto" if lr_b.method == SHORT_METHOD else lr_b.method,
                                 max(idx.size - jx.shape[1], 1), loadings[idx])
        sig[i] = np.sqrt(np.maximum(np.diag(cov_b), 1e-300))
    combos, bad = [], []
    for j in range(k):
        y, s_b = est[:, j], sig[:, j]
        w = 1.0 / s_b ** 2
        q = float(np.sum(w * (y - np.sum(w * y) / np.sum(w)) ** 2))
        tau2 = max(0.0, (q - (kb - 1)) / float(np.sum(w) - np.sum(w ** 2) / np.sum(w)))
        c = {"name": names[j], "ratio_unweighted": float(np.std(y, ddof=1) / np.sqrt(np.mean(s_b ** 2))),
             "ratio_weighted": float(np.sqrt(q / (kb - 1))), "q_p_value": float(special.chdtrc(kb - 1, q)),
             "tau_nT": float(np.sqrt(tau2)), "block_sigma_nT": [float(s_b.min()), float(s_b.max())]}
        combos.append(c)
        if not RANK_RANGE[0] <= c["ratio_weighted"] <= RANK_RANGE[1]:
            bad.append(c)
    out.update(tested=True, combinations=combos, verdict="do_not_rank" if bad else "rank")
    if bad:
        c = bad[0]
        out["reason"] = (
            f"{c['name']}: weighted by their own sigmas the {kb} block estimates scatter {c['ratio_weighted']:.2f}x "
            f"(unweighted {c['ratio_unweighted']:.2f}x): "
            + (f"the blocks share a wander of {c['tau_nT']:.2g} nT-equivalent that no block's own residuals can "
               f"show (long-memory or heteroscedastic residuals); add it in quadrature to a block's sigma or "
               f"weight blocks equally" if c["ratio_weighted"] > RANK_RANGE[1] else
               "the block sigmas are larger than the blocks' scatter: they are conservative"))
    else:
        out["reason"] = f"weighted block ratios within {RANK_RANGE[0]}-{RANK_RANGE[1]}"
    return out


def _drift_test(jx: np.ndarray, res: np.ndarray, dvec: np.ndarray, names: tuple[str, ...]) -> dict[str, Any]:
    """Trend and step test on per-block estimates of the determined combinations.

    The record (time order) is cut into :data:`DRIFT_BLOCKS` consecutive blocks; in each block the
    determined combinations are re-estimated by one linearised step from the global estimate
    (``δ_b = argmin ||e_b − J_b Vᵀ δ||``, nT-equivalent).  Per combination: the least-squares slope of
    ``δ_b`` against the block centre (``slope_nT_per_record``: the change over the whole record) and
    the largest two-sample difference over the ``K − 1`` places a step can take, both with Student-t
    statistics on the blocks' own scatter (``K − 2`` degrees of freedom; the reported sigma is not
    trusted for this).  Bonferroni over the two tests, the step places and the combinations keeps the
    family-wise false-alarm rate at most :data:`DRIFT_ALPHA`.

    Returns
    -------
    dict
        ``tested`` (bool), ``status`` (``ok``, ``drift``, ``step`` or ``not_tested``), ``alpha``,
        ``blocks``, ``p_value`` (the smallest adjusted one) and ``combinations`` (per combination its
        name, slope and sigma, step size, sigma and place as the first sample after it, adjusted p).
    """
    from scipy import special  # the t and chi2 tails of scipy.stats, without importing scipy.stats

    n = res.size
    k = dvec.shape[0]
    kb = DRIFT_BLOCKS
    out: dict[str, Any] = {"tested": False, "status": "not_tested", "alpha": DRIFT_ALPHA, "blocks": kb,
                           "p_value": float("nan"), "combinations": []}
    if k == 0 or n < kb * max(4 * k, 8):
        out["reason"] = f"needs {kb} blocks of at least {max(4 * k, 8)} samples and a determined combination"
        return out
    parts = np.array_split(np.arange(n), kb)
    est = _block_estimates(jx @ dvec.T, res, parts)
    if isinstance(est, str):
        out["reason"] = est
        return out
    t = np.array([float(np.mean(idx)) for idx in parts]) / max(n - 1, 1)
    dof = kb - 2
    tests = 2 * (kb - 1) * k          # one trend and K - 1 step places per combination
    combos, best = [], (1.0, "ok")
    for j in range(k):
        y = est[:, j]
        tc = t - t.mean()
        slope = float(tc @ (y - y.mean()) / (tc @ tc))
        fit = y.mean() + slope * tc
        s2 = float(np.sum((y - fit) ** 2)) / dof
        slope_sig = float(np.sqrt(s2 / (tc @ tc)))
        p_trend = float(2 * special.stdtr(dof, -abs(slope) / slope_sig)) if slope_sig > 0 else 0.0
        step = (0.0, float("inf"), 1, 1.0)
        for m in range(1, kb):
            d = float(y[m:].mean() - y[:m].mean())
            within = float(np.sum((y[:m] - y[:m].mean()) ** 2) + np.sum((y[m:] - y[m:].mean()) ** 2)) / dof
            sd = float(np.sqrt(within * (1.0 / m + 1.0 / (kb - m))))
            p = float(2 * special.stdtr(dof, -abs(d) / sd)) if sd > 0 else 0.0
            if p < step[3]:
                step = (d, sd, m, p)
        p_trend_adj = min(1.0, p_trend * tests)
        p_step_adj = min(1.0, step[3] * tests)
        combos.append({"name": names[j], "slope_nT_per_record": slope, "slope_sigma_nT": slope_sig,
                       "trend_p_adjusted": p_trend_adj, "step_nT": step[0], "step_sigma_nT": step[1],
                       "step_after_block": step[2], "step_first_sample": int(parts[step[2]][0]),
                       "step_p_adjusted": p_step_adj})
        for p, kind in ((p_trend_adj, "drift"), (p_step_adj, "step")):
            if p < best[0]:
                best = (p, kind)
    out.update(tested=True, p_value=best[0], combinations=combos,
               status=best[1] if best[0] < DRIFT_ALPHA else "ok")
    return out


def _subspace_fit(p0: np.ndarray, r: np.ndarray, f: np.ndarray, free_idx: list[int], unit: np.ndarray,
                  basis: np.ndarray, max_iterations: int) -> tuple[np.ndarray, np.ndarray, int, bool]:
    """Levenberg–Marquardt (:func:`fluxcal.natural._lm.levenberg_marquardt`: column-scaled, analytic
    Jacobian) over ``x = x_prior + basis c`` only (nT-equivalent units).

    The parameters never leave that subspace: ``(I − basis basisᵀ)(x − x_prior) = 0`` exactly, up
    to rounding.  Trials outside the angles' domain are rejected steps.  Returns
    ``p, residuals, iterations, converged``.
    """
    def params(cc: np.ndarray) -> np.ndarray:
        q = p0.copy()
        q[free_idx] = p0[free_idx] + (basis @ cc) / unit
        return q

    if basis.shape[1] == 0:
        return p0.copy(), scalar_residuals(p0, r, f), 0, True
    model = _ScalarModel(r, f)
    nf = len(free_idx)

    def factor(cc: np.ndarray, res: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # [J_free | r] = Q R (one pass over N rows); the subspace Jacobian (J_free / unit) basis = Q (R₁ / unit) basis
        a = np.empty((nf + 1, res.size))
        a[:nf] = model.jacobian_t(params(cc))[free_idx]
        a[nf] = res
        rr = tsqr_r(a.T)
        return (rr[:, :nf] / unit) @ basis, rr[:, nf]

    out = levenberg_marquardt(lambda cc: model.residuals(params(cc)), None, np.zeros(basis.shape[1]),
                              max_iterations=max_iterations, factor=factor)
    return params(out.x), out.fun, out.iterations, out.converged


def fit_scalar(r: np.ndarray, f: np.ndarray, hold: dict[str, float | None] | None = None,
               prior: np.ndarray | None = None, tolerance_nT: float = 0.5, covariance: str = "auto",
               max_iterations: int = 100, source: str = "data") -> ScalarCalibration:
    """Fit scales, offsets and non-orthogonality angles to a scalar reference.

    The data decide which parameter combinations they determine: a singular direction of the
    nT-equivalent Jacobian is *determined* when its 1σ, computed with the reported sigma method,
    is at most ``tolerance_nT``.  The fit then minimises the misfit over the determined subspace
    only — the undetermined combinations stay exactly at the prior — and repeats the decision at
    the new estimate until it no longer changes.  With every combination determined this is the
    ordinary least-squares minimum (Levenberg–Marquardt on the column-scaled Jacobian, no truncation).

    Parameters
    ----------
    r : ndarray, shape (N, 3), nT
        Vector readings, in time order.
    f : ndarray, shape (N,), nT
        Scalar reference intensity.
    hold : dict of str to float or None, optional
        Parameters held fixed: name → value (None: the prior value).
    prior : array_like, shape (9,), optional
        Starting and prior values; default :data:`NOMINAL`.
    tolerance_nT : float
        A parameter combination whose 1σ exceeds this (nT-equivalent) is undetermined.
    covariance : {"auto", "white", "hac-ar1", "newey-west", "batch-spread", "batch"}
        Long-run covariance of the scores (:func:`fluxcal.natural._longrun.long_run_covariance`);
        ``auto`` (and its old name ``batch``) chooses by the residuals' autocorrelation.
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
    method = "auto" if covariance == "batch" else covariance
    if method not in _METHODS:
        raise InputError("--covariance", None, ", ".join(_METHODS), repr(covariance))
    if not (np.isfinite(tolerance_nT) and tolerance_nT > 0):
        raise InputError("--tolerance-nT", None, "a positive finite number", tolerance_nT)
    fmean = float(np.mean(f))
    unit = _unit(fmean)[free_idx]               # nT-equivalent size of one public unit
    names = [PARAMETER_NAMES[i] for i in free_idx]
    nf = len(free_idx)
    dof = max(n - nf, 1)
    res0 = scalar_residuals(p0, r, f)
    # first decision at the prior, with the residuals of the linearised full step (the noise, not the misfit)
    jfull = scalar_jacobian(p0, r)
    jx = jfull[:, free_idx] / unit
    u0, s0, _ = thin_svd(jx)
    ok0 = s0 > s0[0] * NUMERICAL_RANK_RTOL
    e_lin = res0 - u0[:, ok0] @ (u0[:, ok0].T @ res0)
    # the vector noise reaches |B| - F through -d|B|/dO = b^T C S (the calibrated field direction)
    s, vt, dsig, cov_svd, lr = _direction_sigmas(jx, e_lin, method, dof, -jfull[:, 3:6])
    basis = vt[dsig <= tolerance_nT].T
    p, res, it_total, converged = p0.copy(), res0, 0, True
    for _outer in range(6):
        p, res, it, converged = _subspace_fit(p0, r, f, free_idx, unit, basis, max_iterations)
        it_total += it
        jfull = scalar_jacobian(p, r)
        jx = jfull[:, free_idx] / unit
        s, vt, dsig, cov_svd, lr = _direction_sigmas(jx, res, method, dof, -jfull[:, 3:6])
        new = vt[dsig <= tolerance_nT].T
        same = new.shape[1] == basis.shape[1] and (
            new.shape[1] == 0 or np.linalg.norm(new @ new.T - basis @ basis.T, 2) < 1e-6)
        if same:
            break
        if new.shape[1] == basis.shape[1] and np.linalg.norm(new @ new.T - basis @ basis.T, 2) < 1e-3:
            break        # the same subspace to the precision that matters: keep the one the fit used
        basis = new
    if not np.all(np.isfinite(res)):  # pragma: no cover - guarded by the line search
        raise ConvergenceError(f"{source}: the scalar calibration did not converge (non-finite misfit)")
    k = basis.shape[1]
    x_move = (p[free_idx] - p0[free_idx]) * unit
    # determined combinations: the fit's own subspace, rotated to its singular directions at the estimate
    if k:
        jb = jx @ basis
        _, _, wt = np.linalg.svd(tsqr_r(jb), full_matrices=False)     # the right singular vectors of jb
        dvec = _sign((basis @ wt.T).T)
        cov_d, lr_d = _sandwich(jx @ dvec.T, res, "auto" if lr.method == SHORT_METHOD else lr.method, dof,
                                -jfull[:, 3:6])
        dsig_det = np.sqrt(np.maximum(np.diag(cov_d), 0.0))
        dval = dvec @ x_move
    else:
        dvec, dsig_det, dval, lr_d = np.zeros((0, nf)), np.zeros(0), np.zeros(0), lr
    # undetermined: the orthogonal complement, best-determined first, with its full-model 1σ
    q_full = np.linalg.svd(np.eye(nf) - basis @ basis.T)[0][:, : nf - k] if k < nf else np.zeros((nf, 0))
    if nf - k:
        _, _, wu = np.linalg.svd(tsqr_r(jx @ q_full), full_matrices=False)
        uvec = _sign((q_full @ wu.T).T)
        cov_full_x = vt.T @ cov_svd @ vt
        usig = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", uvec, cov_full_x, uvec), 0.0))
    else:
        uvec, usig = np.zeros((0, nf)), np.zeros(0)
    cov_x = vt.T @ cov_svd @ vt
    cov = np.zeros((9, 9))
    cov[np.ix_(free_idx, free_idx)] = cov_x / unit[:, None] / unit[None, :]
    sigma = np.sqrt(np.maximum(np.diag(cov), 0.0))
    jn = jx / np.linalg.norm(jx, axis=0)
    sn = np.linalg.svd(tsqr_r(jn), compute_uv=False)
    cond = float(sn[0] / sn[-1]) if sn[-1] > 0 else float("inf")
    combos = tuple(_name_combination(v, names, fmean) for v in vt)
    dnames = tuple(_name_combination(v, names, fmean) for v in dvec)
    und = tuple(_name_combination(v, names, fmean) for v in uvec)
    status = "undetermined" if und else "ok"
    msg = (f"{k} of {nf} parameter combinations determined (1 sigma <= {tolerance_nT:g} nT-equivalent, sigma "
           f"method {lr_d.method}); the other {nf - k} are held at the prior values" if und else
           f"all {nf} free parameters determined (sigma method {lr_d.method})")
    if cond > COND_WARN:
        warnings.warn(IllConditionedWarning(
            f"{source}: the scalar calibration design is ill-conditioned (condition number {cond:.3g} of the "
            f"column-normalised Jacobian); {msg}"), stacklevel=2)
    drift = _drift_test(jx, res, dvec, dnames)
    block_check = _block_check(jx, res, dvec, dnames, method, -jfull[:, 3:6])
    if drift["status"] in ("drift", "step"):
        worst = min(drift["combinations"], key=lambda c: min(c["trend_p_adjusted"], c["step_p_adjusted"]))
        evidence = (f"slope {worst['slope_nT_per_record']:.3g} +- {worst['slope_sigma_nT']:.2g} nT-equivalent over "
                    f"the record" if drift["status"] == "drift" else
                    f"step {worst['step_nT']:.3g} +- {worst['step_sigma_nT']:.2g} nT-equivalent from sample "
                    f"{worst['step_first_sample']}")
        msg = (f"{msg}; {drift['status']} found in {worst['name']} across {drift['blocks']} blocks ({evidence}, "
               f"adjusted p = {drift['p_value']:.2g}): the estimate is a mean over a changing calibration")
        if status == "ok":
            status = drift["status"]        # "undetermined" stays: drift_test["status"] says it beside
    sigma_warning = ""
    if SHORT_METHOD in (lr.method, lr_d.method):
        detail = lr_d.detail if lr_d.method == SHORT_METHOD else lr.detail
        sigma_warning = (f"the sigmas are conservative bounds, not estimates: {detail}; use a longer record for "
                         f"an estimated sigma")
        msg = f"{msg}; {sigma_warning}"
        warnings.warn(FluxcalWarning(f"{source}: scalar calibration: {sigma_warning}"), stacklevel=2)
    valley: dict[str, Any] = {}
    if not converged:
        valley = _valley(jx, res, s, vt, dsig, lr, x_move, names, fmean)
        where = (f"the remaining Gauss-Newton step is {np.sqrt(valley['remaining_chi2']):.2g} sigma (chi2 "
                 f"{valley['remaining_chi2']:.2g} with sigma method {valley['sigma_method']}, "
                 f"{valley['remaining_chi2_white']:.3g} with the white one)")
        if valley["statistically_converged"]:
            msg = (f"Levenberg-Marquardt stopped at the iteration limit ({max_iterations}) but is converged "
                   f"statistically: {where}; {msg}")
        elif valley["sigma_nT"] <= VALLEY_SIGMA_NT:
            status = "not_converged"
            msg = (f"Levenberg-Marquardt stopped at the iteration limit ({max_iterations}) before its tolerance: "
                   f"{where}, mostly along {valley['combination']} (1 sigma {valley['sigma_nT']:.3g} "
                   f"nT-equivalent); the estimates may be inaccurate; {msg}")
            warnings.warn(ConvergenceWarning(f"{source}: scalar calibration: {msg}"), stacklevel=2)
        else:
            status = "valley"
            msg = (f"no minimum reached in {max_iterations} iterations: the misfit keeps falling along a flat "
                   f"valley, {valley['combination']} (1 sigma {valley['sigma_nT']:.3g} nT-equivalent); the fit "
                   f"moved {valley['moved_sigma']:.3g} sigma along it from the prior and {where}, "
                   f"{valley['remaining_step_sigma']:.2g} sigma of it along the valley; the estimate is a point "
                   f"on the valley, not its minimum: hold parameters (--hold) or keep the default --tolerance-nT, "
                   f"which holds such combinations at the prior; {msg}")
            warnings.warn(ConvergenceWarning(f"{source}: scalar calibration: {msg}"), stacklevel=2)
    return ScalarCalibration(
        parameters=p, covariance=cov, sigma=sigma, free=tuple(names), prior=p0, condition_number=cond,
        singular_values=s, combination_sigma_nT=dsig, combinations=combos, undetermined=und,
        residual_std_before=float(np.std(res0)), residual_std_after=float(np.std(res)),
        residual_mean_before=float(np.mean(res0)), residual_mean_after=float(np.mean(res)),
        residuals=res, n=n, f_mean_nT=fmean, iterations=it_total, status=status, message=msg,
        determined_vectors=dvec, determined_value_nT=dval, determined_sigma_nT=dsig_det, determined_names=dnames,
        undetermined_vectors=uvec, undetermined_sigma_nT=usig, sigma_method=lr_d.method,
        sigma_method_detail=lr_d.detail, residual_autocorrelation=lr_d.rho1, tolerance_nT=float(tolerance_nT),
        sigma_warning=sigma_warning, drift_test=drift, valley=valley, block_check=block_check)
