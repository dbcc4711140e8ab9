"""Gauss coefficients from a turntable map by linear least squares (section 3.2, eq. 10).

Observation model for sample k of magnetometer j at turntable angle t with current I_k::

    b_k = (I_k / I_ref) Rz(t) Ã(Rz(t)ᵀ p_j, N) q  +  c_(j,t)  +  noise

``q`` are the Gauss coefficients at the reference current ``I_ref`` (the largest |I| of the
map), ``Ã`` the design matrix of :func:`fluxcal.coils.sh.design_matrix` and ``c_(j,t)`` one
unknown constant vector per magnetometer and turntable position: the ambient field plus
the magnetometer's offset.  Eliminating ``c`` (centering data and current within each
group) is the paper's ±current difference; for a ±I pair it *is* that difference.  The
covariance is ``σ² (AᵀA)⁻¹`` with σ the given noise or, by default, the residual estimate
``√(RSS / dof)``, dof = 3 (M − groups) − K.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from fluxcal._results import covariance_by_name
from fluxcal._thresholds import ILL_CONDITIONED_COILS
from fluxcal.coils import sh
from fluxcal.coils.model import CoilModel
from fluxcal.coils.turntable import CoilMap, rz
from fluxcal.errors import FluxcalError, IdentifiabilityError, IllConditionedWarning, InputError

__all__ = ["CoilFit", "fit_coil_model", "map_design", "pair_differences", "truncation_study"]


@dataclass(frozen=True, eq=False)
class CoilFit:
    """Result of :func:`fit_coil_model`.

    Attributes
    ----------
    model : CoilModel
        Fitted model at ``current_A = I_ref``, with ``g_sigma``/``h_sigma`` and ``covariance``.
    degree : int
    parameter_names : list of str
        ``g_1_0, g_1_1, h_1_1, ...``
    estimates : ndarray, shape (K,), nT
    covariance : ndarray, shape (K, K), nT²
    sigma : ndarray, shape (K,), nT
    residuals_nT : ndarray, shape (M, 3), nT
        Residuals of the group-centred data.
    noise_sigma_nT : float
        The σ used for the covariance (given, or estimated from the residuals).
    noise_estimated : bool
    rms_residual_nT : float
    dof : int
    n_data : int
        Independent data, 3 (M − groups).
    singular_values : ndarray
        Of the (column-scaled) design matrix.
    condition_number : float
    status : str
        ``"ok"`` or ``"ill-conditioned"``.
    message : str
    """

    model: CoilModel
    degree: int
    parameter_names: list[str]
    estimates: np.ndarray
    covariance: np.ndarray = field(repr=False)
    sigma: np.ndarray = field(repr=False)
    residuals_nT: np.ndarray = field(repr=False)
    noise_sigma_nT: float
    noise_estimated: bool
    rms_residual_nT: float
    dof: int
    n_data: int
    singular_values: np.ndarray = field(repr=False)
    condition_number: float
    status: str
    message: str

    def cov(self, a: str, b: str) -> float:
        """Covariance of two named parameters, nT²."""
        return covariance_by_name(self.parameter_names, self.covariance, a, b)

    def summary(self) -> dict:
        """JSON-ready summary (no arrays larger than K)."""
        return {"degree": self.degree, "n_parameters": len(self.parameter_names), "n_data": self.n_data,
                "dof": self.dof, "noise_sigma_nT": self.noise_sigma_nT, "noise_estimated": self.noise_estimated,
                "rms_residual_nT": self.rms_residual_nT, "condition_number": self.condition_number,
                "status": self.status, "message": self.message, "reference_current_A": self.model.current_A}


def _groups(cmap: CoilMap) -> tuple[np.ndarray, int]:
    keys = [f"{m}\x00{t!r}" for m, t in zip(cmap.magnetometer, np.round(cmap.turntable_deg, 9))]
    _, inv = np.unique(np.array(keys, dtype=object), return_inverse=True)
    return inv.ravel(), int(inv.max()) + 1 if inv.size else 0


def _null_combinations(null: np.ndarray, names: list[str]) -> list[str]:
    """Canonical (reduced row echelon) form of a null-space basis, as readable combinations."""
    A = np.array(null, dtype=float)
    A /= np.abs(A).max(axis=1, keepdims=True)
    rows, cols = A.shape
    r = 0
    for c in range(cols):
        if r == rows:
            break
        piv = r + int(np.argmax(np.abs(A[r:, c])))
        if abs(A[piv, c]) < 1e-8:
            continue
        A[[r, piv]] = A[[piv, r]]
        A[r] /= A[r, c]
        for k in range(rows):
            if k != r:
                A[k] -= A[k, c] * A[r]
        r += 1
    out = []
    for row in A[:r]:
        terms = [(c, n) for c, n in zip(row, names) if abs(c) > 1e-6]
        out.append(" ".join(f"{c:+.3g}·{n}" for c, n in terms).lstrip("+"))
    return out


def _check_currents(cmap: CoilMap, group: np.ndarray, G: int) -> tuple[np.ndarray, np.ndarray]:
    src = cmap.source or "map"
    cur = cmap.current_A
    counts = np.bincount(group, minlength=G)
    imean = np.bincount(group, weights=cur, minlength=G) / counts
    spread = np.bincount(group, weights=(cur - imean[group]) ** 2, minlength=G)
    flat = np.flatnonzero(spread <= 1e-12 * max(1.0, float(np.abs(cur).max()) ** 2))
    if flat.size:
        k = int(np.flatnonzero(group == flat[0])[0])
        raise InputError(src, f"magnetometer {cmap.magnetometer[k]!r} at turntable {cmap.turntable_deg[k]:g} deg",
                         "samples at two or more different currents (e.g. +2 A and -2 A), so that the ambient "
                         "field and the magnetometer offset cancel", f"only current {cur[k]:g} A")
    return imean, counts


def map_design(cmap: CoilMap, degree: int, reference_current: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Design matrix and data of the map with the ambient/offset constants eliminated.

    Returns
    -------
    A : ndarray, shape (3M, K)
        ``(I − Ī_group) / I_ref · Rz Ã(Rzᵀ p)`` rows (x, y, z of each sample).
    y : ndarray, shape (3M,), nT
        Group-centred readings.
    group : ndarray of int, shape (M,)
    """
    group, G = _groups(cmap)
    imean, counts = _check_currents(cmap, group, G)
    cur = cmap.current_A
    bmean = np.stack([np.bincount(group, weights=cmap.b_nT[:, i], minlength=G) for i in range(3)], 1) / counts[:, None]
    y = (cmap.b_nT - bmean[group]).ravel()
    # design at the unique (magnetometer, angle) groups
    first = np.array([np.flatnonzero(group == g)[0] for g in range(G)])
    pc = cmap.coil_positions()[first]
    Ac = sh.design_matrix(pc, degree, cmap.reference_radius_m)          # (G, 3, K), coil frame
    R = rz(np.radians(cmap.turntable_deg[first]))                       # (G, 3, 3)
    Alab = np.einsum("gij,gjk->gik", R, Ac)
    w = (cur - imean[group]) / reference_current
    A = (Alab[group] * w[:, None, None]).reshape(-1, Alab.shape[-1])
    return A, y, group


def fit_coil_model(cmap: CoilMap, degree: int, noise_nT: float | None = None, name: str = "fitted",
                   reference_current: float | None = None) -> CoilFit:
    """Fit Gauss coefficients of degree ≤ ``degree`` to a turntable map.

    Parameters
    ----------
    cmap : CoilMap
    degree : int
        Truncation degree N ≥ 1 (K = N (N + 2) coefficients).
    noise_nT : float, optional
        Known noise, one standard deviation per component; default: estimated from the
        residuals.
    name : str
        Name of the fitted model.
    reference_current : float, optional
        The current the coefficients refer to (default: the largest |I| in the map), A.

    Returns
    -------
    CoilFit

    Raises
    ------
    InputError
        Fewer independent data than coefficients, or a (magnetometer, angle) with one current only.
    IdentifiabilityError
        The geometry cannot determine every coefficient (rank-deficient design).
    """
    if isinstance(degree, bool) or int(degree) != degree or degree < 1:
        raise InputError("--degree", None, "an integer truncation degree >= 1", repr(degree))
    degree = int(degree)
    src = cmap.source or "map"
    iref = float(np.abs(cmap.current_A).max()) if reference_current is None else float(reference_current)
    if not (math.isfinite(iref) and iref > 0):
        raise InputError(src, "column 'current_A'", "at least one non-zero current", f"largest |I| = {iref:g}")
    names = sh.parameter_names(degree)
    K = len(names)
    group, G = _groups(cmap)
    _check_currents(cmap, group, G)
    n_data = 3 * (cmap.n_samples - G)
    if n_data < K:
        raise InputError(src, None, f"at least {K} independent data for degree {degree} ({K} coefficients; each "
                         "sample beyond the first of its magnetometer and turntable angle gives 3)",
                         f"{n_data} from {cmap.n_samples} samples in {G} groups", "lower --degree or add samples")
    A, y, _ = map_design(cmap, degree, iref)
    scale = np.linalg.norm(A, axis=0)
    big = float(scale.max()) if scale.size and scale.max() > 0 else 1.0
    scale = np.where(scale > 1e-10 * big, scale, big)  # a (numerically) zero column stays zero
    U, s, Vt = np.linalg.svd(A / scale, full_matrices=False)
    tol = s.max() * max(A.shape) * np.finfo(float).eps * 10
    if s.min() <= tol:
        combos = _null_combinations(Vt[s <= tol] / scale, names)
        label = "combination" if len(combos) == 1 else "combinations"
        raise IdentifiabilityError(
            f"{src}: the magnetometer positions and turntable angles cannot determine every coefficient of degree "
            f"{degree}; undetermined {label}: {'; '.join(combos)} (lower --degree or add positions and angles)",
            combos)
    q = (Vt.T @ ((U.T @ y) / s)) / scale
    resid = y - A @ q
    dof = n_data - K
    rss = float(resid @ resid)
    if noise_nT is None:
        if dof <= 0:
            raise InputError(src, None, f"more than {K} independent data to estimate the noise (or give the noise)",
                             f"{n_data}", "pass --noise-nT or add samples")
        sigma_noise = math.sqrt(rss / dof)
        estimated = True
    else:
        sigma_noise = float(noise_nT)
        if not (math.isfinite(sigma_noise) and sigma_noise > 0):
            raise InputError("--noise-nT", None, "a positive noise level in nT", repr(noise_nT))
        estimated = False
    Vs = Vt.T / s
    cov = (sigma_noise**2) * (Vs @ Vs.T) / np.outer(scale, scale)
    sig = np.sqrt(np.diag(cov))
    cond = float(s.max() / s.min())
    status, message = "ok", f"fitted {K} coefficients to {n_data} independent data"
    if cond > ILL_CONDITIONED_COILS:
        status = "ill-conditioned"
        message = (f"condition number {cond:.3g}: coefficients are poorly determined; consider a lower degree")
        warnings.warn(message, IllConditionedWarning, stacklevel=2)
    idx = sh.parameter_index(degree)
    n = np.array([t[1] for t in idx if t[0] == "g"])
    m = np.array([t[2] for t in idx if t[0] == "g"])
    lut = {t: (q[i], sig[i]) for i, t in enumerate(idx)}
    g = np.array([lut[("g", a, b)][0] for a, b in zip(n, m)])
    gs = np.array([lut[("g", a, b)][1] for a, b in zip(n, m)])
    h = np.array([lut[("h", a, b)][0] if b > 0 else 0.0 for a, b in zip(n, m)])
    hs = np.array([lut[("h", a, b)][1] if b > 0 else 0.0 for a, b in zip(n, m)])
    model = CoilModel(name=name, reference_radius_m=cmap.reference_radius_m, current_A=iref, degrees=n, orders=m,
                      g=g, h=h, g_sigma=gs, h_sigma=hs, covariance=cov, source=src)
    r3 = resid.reshape(-1, 3)
    return CoilFit(model=model, degree=degree, parameter_names=names, estimates=q, covariance=cov, sigma=sig,
                   residuals_nT=r3, noise_sigma_nT=sigma_noise, noise_estimated=estimated,
                   rms_residual_nT=float(np.sqrt(np.mean(r3**2))), dof=dof, n_data=n_data, singular_values=s,
                   condition_number=cond, status=status, message=message)


def pair_differences(cmap: CoilMap) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The coil field seen at each (magnetometer, angle): the slope of B against current times I_ref.

    For a ±I pair this is ``(B(+I) − B(−I)) / 2``: ambient field and offset cancel.

    Returns
    -------
    labels : ndarray of str, shape (G,)
    angles_deg : ndarray, shape (G,)
    b_nT : ndarray, shape (G, 3)
        Lab-frame coil field at ``I_ref``.
    i_ref : ndarray, shape (G,)
    """
    group, G = _groups(cmap)
    iref = float(np.abs(cmap.current_A).max())
    counts = np.bincount(group, minlength=G)
    imean = np.bincount(group, weights=cmap.current_A, minlength=G) / counts
    ic = cmap.current_A - imean[group]
    sii = np.bincount(group, weights=ic * ic, minlength=G)
    if np.any(sii <= 0):
        raise FluxcalError("every (magnetometer, angle) needs two different currents")
    slope = np.stack([np.bincount(group, weights=ic * cmap.b_nT[:, i], minlength=G) for i in range(3)], 1)
    slope /= sii[:, None]
    first = np.array([np.flatnonzero(group == g)[0] for g in range(G)])
    return cmap.magnetometer[first], cmap.turntable_deg[first], slope * iref, np.full(G, iref)


def truncation_study(cmap: CoilMap, degrees: range | list[int] = range(1, 9),
                     magnetometers: tuple[str, ...] = ("1", "2", "3", "4"), truth=None) -> list[dict]:
    """Misfit of the field intensity against truncation degree (Fig. 8).

    For each degree N the whole map is fitted; at each listed magnetometer and turntable
    angle the intensity of the fitted model is compared with the observed coil field
    (:func:`pair_differences`) and, when ``truth`` (anything with ``field(points, current)``
    and ``rotated_z``) is given, with the true field.

    Returns
    -------
    list of dict
        One row per (degree, magnetometer): ``degree, magnetometer, rms_misfit_percent,
        max_misfit_percent`` (against the observations), ``rms_truth_misfit_percent`` (when
        ``truth``), ``status``.
    """
    labels, angles, b_obs, iref = pair_differences(cmap)
    rows: list[dict] = []
    for N in degrees:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", IllConditionedWarning)
                fit = fit_coil_model(cmap, N)
        except FluxcalError as exc:
            for mag in magnetometers:
                rows.append({"degree": N, "magnetometer": mag, "rms_misfit_percent": None,
                             "max_misfit_percent": None, "status": f"not fitted: {exc}"})
            continue
        for mag in magnetometers:
            sel = labels == mag
            if not np.any(sel):
                continue
            p = cmap.positions[mag]
            R = rz(np.radians(angles[sel]))
            pc = np.einsum("gji,j->gi", R, p)
            b_model = np.einsum("gij,gj->gi", R, fit.model.field(pc, current=iref[sel][0]))
            f_model = np.linalg.norm(b_model, axis=1)
            f_obs = np.linalg.norm(b_obs[sel], axis=1)
            mis = 100 * np.abs(f_model - f_obs) / f_obs
            row = {"degree": N, "magnetometer": mag, "rms_misfit_percent": float(np.sqrt(np.mean(mis**2))),
                   "max_misfit_percent": float(mis.max()), "status": fit.status}
            if truth is not None:
                f_true = np.array([np.linalg.norm(truth.rotated_z(np.radians(a)).field(p, current=iref[sel][0]))
                                   for a in angles[sel]])
                mt = 100 * np.abs(f_model - f_true) / f_true
                row["rms_truth_misfit_percent"] = float(np.sqrt(np.mean(mt**2)))
            rows.append(row)
    return rows
