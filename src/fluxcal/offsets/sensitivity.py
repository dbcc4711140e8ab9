"""Relative sensitivity against temperature (section 2.2, Fig. 6) and the automatic diagnosis.

The experiment: one oblique setup in a cooled box, fields ``h`` (−60, 0, +60 nT) along the
coil x axis at each temperature step.  At each step ``T`` and for each axis ``k`` the response
``g_k(T)`` (digits per nT) is the slope of the block-mean reading against ``h``; the offset
drops out.  The *relative sensitivity* is ``ρ_k(T) = A_k(T) / A_k(T_ref) = g_k(T_ref) / g_k(T)``
(the paper's "ratio to the sensitivity at 14.7 °C").

Diagnosis (the paper's reasoning made a test).  With the reference sensitivities, the
response vector in the orthogonal sensor-mirror frame is ``b(T) = Cε⁻¹ (A ⊙ g(T))``:

* a **rotation** of the sensor in the box turns ``b`` but keeps ``|b|`` (components change,
  the total intensity does not);
* a **gain** change scales components and changes ``|b|`` (all together for a common gain).

Two tests, each an F test against the noise pooled from the 3-level line fits (the
denominator's degrees of freedom by Satterthwaite's rule, since the statistics mix axes;
for the direction the smaller of the two principal directions'):
``intensity`` (is ``|b(T)|`` constant?) and ``direction`` (is ``b(T)/|b(T)|`` constant?).
Diagnosis: neither significant -> ``"no_change"``; the direction moves significantly and the
intensity changes by less than ``RATIO`` (0.25) times the direction change (in rad) ->
``"rotation"`` (the paper: components 1.7%, total < 0.34%); otherwise a significant intensity
change -> ``"gain"`` (``gain_pattern`` ``"common"`` when the direction stays, ``"per_axis"``
when it moves significantly too, by at least ``PATTERN_RATIO`` times the intensity change:
per-axis gains can explain any direction change, a rotation alone can never change the
intensity).  The magnitude rule keeps a 5% false alarm of the intensity test from
turning a clear rotation into a gain change.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluxcal.errors import InputError
from fluxcal.offsets.model import AXES, block_means

__all__ = ["MIN_AXIS_SHARE", "PATTERN_RATIO", "RATIO", "SensitivityTemperatureResult", "sensitivity_vs_temperature"]

#: A change is a rotation when the direction moves significantly and the intensity changes by
#: less than RATIO times the direction change (rad): a gain pattern that moves the direction by
#: ψ changes the intensity by ψ/1.4 for one axis of an oblique setup, a rotation by nothing.
RATIO = 0.25
#: A gain change is "per_axis" when the direction also moves significantly, by at least
#: PATTERN_RATIO times the intensity change (one axis of an oblique setup: about 1.4), else "common".
PATTERN_RATIO = 0.5
#: Every sensor axis must see at least this fraction of the applied field (an oblique setup).
MIN_AXIS_SHARE = 0.05


@dataclass(frozen=True)
class SensitivityTemperatureResult:
    """Result of :func:`sensitivity_vs_temperature`.

    Attributes
    ----------
    temperatures_C : ndarray, shape (S,)
        The temperature steps (mean recorded temperature of each).
    reference_C : float
        The nominal reference temperature (14.7 °C in the paper).
    reference_step_C : float
        The mean recorded temperature of the reference step.
    response : ndarray, shape (S, 3), digits/nT
        ``g_k(T)``.
    response_sigma : ndarray, shape (S, 3)
    relative_sensitivity, relative_sensitivity_sigma : ndarray, shape (S, 3)
        ``ρ_k(T) = A_k(T)/A_k(T_ref)`` (Fig. 6) and its one sigma (reference noise included).
    component_change : ndarray, shape (S, 3)
        ``g_k(T)/g_k(T_ref) − 1``: relative change of each reading.
    intensity_change : ndarray, shape (S,)
        ``|b(T)|/|b(T_ref)| − 1``.
    direction_change_deg : ndarray, shape (S,)
        Angle between ``b(T)`` and ``b(T_ref)``.
    intensity_test, direction_test : dict
        ``{"statistic", "dof", "dof_noise", "p_value", "significant"}`` (F tests).
    diagnosis : str
        ``"no_change"``, ``"rotation"`` or ``"gain"``.
    gain_pattern : str
        ``"common"``, ``"per_axis"`` or ``""`` (no gain change).
    rotation_deg_max : float
    slope_per_C, slope_sigma, slope_p : ndarray, shape (3,)
        Linear fit ``ρ_k = 1 + s_k (T − T_ref)``.
    slope_significant : ndarray of bool, shape (3,)
    model_slope_per_C : ndarray, shape (3,)
        The slope written to a temperature model: ``s_k`` where significant and the diagnosis is
        a gain change, else 0.
    noise_nT : ndarray, shape (3,)
        Noise of one block mean, pooled from the line fits.
    alpha : float
    message : str
    """

    temperatures_C: NDArray[np.float64]
    reference_C: float
    reference_step_C: float
    response: NDArray[np.float64]
    response_sigma: NDArray[np.float64]
    relative_sensitivity: NDArray[np.float64]
    relative_sensitivity_sigma: NDArray[np.float64]
    component_change: NDArray[np.float64]
    intensity_change: NDArray[np.float64]
    direction_change_deg: NDArray[np.float64]
    intensity_test: dict[str, Any]
    direction_test: dict[str, Any]
    diagnosis: str
    gain_pattern: str
    rotation_deg_max: float
    slope_per_C: NDArray[np.float64]
    slope_sigma: NDArray[np.float64]
    slope_p: NDArray[np.float64]
    slope_significant: NDArray[np.bool_]
    model_slope_per_C: NDArray[np.float64]
    noise_nT: NDArray[np.float64]
    alpha: float
    message: str

    def to_dict(self) -> dict[str, Any]:
        """The JSON layout of ``fluxcal offset temperature`` (without instrument/version)."""
        def ax(v: ArrayLike) -> dict[str, Any]:
            a = np.asarray(v)
            return {k: a[..., i].tolist() for i, k in enumerate(AXES)}

        return {
            "reference_C": self.reference_C,
            "reference_step_C": self.reference_step_C,
            "temperatures_C": self.temperatures_C.tolist(),
            "relative_sensitivity": ax(self.relative_sensitivity),
            "relative_sensitivity_sigma": ax(self.relative_sensitivity_sigma),
            "component_change": ax(self.component_change),
            "intensity_change": self.intensity_change.tolist(),
            "direction_change_deg": self.direction_change_deg.tolist(),
            "component_change_max_percent": float(100 * np.max(np.abs(self.component_change))),
            "intensity_change_max_percent": float(100 * np.max(np.abs(self.intensity_change))),
            "direction_change_max_deg": self.rotation_deg_max,
            "intensity_test": self.intensity_test,
            "direction_test": self.direction_test,
            "diagnosis": self.diagnosis,
            "gain_pattern": self.gain_pattern,
            "sensitivity_rel_slope_per_C": ax(self.slope_per_C),
            "sensitivity_rel_slope_sigma": ax(self.slope_sigma),
            "sensitivity_rel_slope_p": ax(self.slope_p),
            "sensitivity_slope_significant": {k: bool(v) for k, v in zip(AXES, self.slope_significant)},
            "temperature_model": {"reference_C": self.reference_C,
                                  "sensitivity_rel_slope_per_C": ax(self.model_slope_per_C)},
            "noise_block_nT": ax(self.noise_nT),
            "alpha": self.alpha,
            "message": self.message,
        }


def _ftest(chi2: float, dof: float, dof_noise: float, alpha: float) -> dict[str, Any]:
    from scipy import stats

    stat = chi2 / dof if dof > 0 else 0.0
    p = float(stats.f.sf(stat, dof, dof_noise)) if dof > 0 else 1.0
    return {"statistic": float(stat), "dof": float(dof), "dof_noise": float(dof_noise), "p_value": p,
            "significant": bool(p < alpha)}


def _steps(temps: NDArray[np.float64], tol: float) -> NDArray[np.int64]:
    """Cluster block temperatures into steps (a gap larger than ``tol`` starts a new step)."""
    order = np.argsort(temps)
    st = np.zeros(temps.size, dtype=np.int64)
    st[order] = np.cumsum(np.r_[0, np.diff(temps[order]) > tol])
    return st


def sensitivity_vs_temperature(temperature_C: ArrayLike, applied_nT: ArrayLike, digits: ArrayLike,
                               sensitivity: ArrayLike, c_eps: ArrayLike | None = None, *,
                               reference_C: float = 14.7, alpha: float = 0.05, tolerance_C: float = 0.5,
                               source: str = "sweep") -> SensitivityTemperatureResult:
    """Relative sensitivity per axis against temperature, and gain-vs-rotation diagnosis.

    Parameters
    ----------
    temperature_C : array_like, shape (N,), °C
    applied_nT : array_like, shape (N,), nT
        Field along the coil axis (at least two levels per step, three somewhere for the noise).
    digits : array_like, shape (N, 3)
    sensitivity : array_like, shape (3,), nT/digit
        Reference sensitivities ``A`` (ground result or profile).
    c_eps : array_like, shape (3, 3), optional
        Cε (eq. 3) for the total intensity in the orthogonal frame; identity when omitted.
    reference_C : float
        A temperature step must lie within ``tolerance_C`` of it (14.7 °C in the paper).
    alpha : float
        False-alarm rate of each test.
    tolerance_C : float
        Readings whose temperatures differ by less than this belong to one step.
    source : str
        File name for messages.

    Returns
    -------
    SensitivityTemperatureResult

    Raises
    ------
    InputError
        No step at the reference temperature, too few field levels, or an axis that does not
        see the applied field (the setup is not oblique).
    """
    from scipy import stats

    t = np.asarray(temperature_C, dtype=float)
    h = np.asarray(applied_nT, dtype=float)
    m = np.asarray(digits, dtype=float)
    a = np.asarray(sensitivity, dtype=float)
    ce = np.eye(3) if c_eps is None else np.asarray(c_eps, dtype=float)
    n = t.shape[0]
    if t.shape != (n,) or h.shape != (n,) or m.shape != (n, 3) or a.shape != (3,):
        raise InputError(source, None, "temperatures (N,), applied fields (N,), readings (N, 3), sensitivities (3,)",
                         f"shapes {t.shape}, {h.shape}, {m.shape}, {a.shape}")
    for name, arr in (("temperatures", t), ("applied fields", h), ("readings", m), ("sensitivities", a)):
        if not np.all(np.isfinite(arr)):
            raise InputError(source, None, f"finite {name}", "NaN or infinity")
    if np.any(a <= 0):
        raise InputError(source, None, "positive sensitivities (nT/digit)", a.tolist())
    # blocks: consecutive readings at one level and one temperature
    new = np.ones(t.size, dtype=bool)
    new[1:] = (h[1:] != h[:-1]) | (np.abs(np.diff(t)) > tolerance_C)
    blk = np.cumsum(new) - 1
    mb, _ = block_means(blk, m)
    tb, _ = block_means(blk, t)
    hb, _ = block_means(blk, h)
    step = _steps(tb, tolerance_C)
    ns = int(step.max()) + 1
    temps = np.array([tb[step == s].mean() for s in range(ns)])
    g = np.zeros((ns, 3))
    sxx = np.zeros(ns)
    rss = np.zeros(3)
    dof_noise = 0
    for s in range(ns):
        sel = step == s
        hs, ms = hb[sel], mb[sel]
        if np.unique(hs).size < 2:
            raise InputError(source, f"temperature step {temps[s]:.1f} C", "at least two applied field levels",
                             f"{np.unique(hs).size} level(s) {sorted(set(hs.tolist()))}")
        hc = hs - hs.mean()
        sxx[s] = float(hc @ hc)
        g[s] = hc @ (ms - ms.mean(axis=0)) / sxx[s]
        r = ms - ms.mean(axis=0) - np.outer(hc, g[s])
        rss += np.sum(r ** 2, axis=0)
        dof_noise += hs.size - 2
    if dof_noise < 1:
        raise InputError(source, None, "three or more applied field levels at some temperature step (to estimate "
                         "the noise from the line fits)", "two levels at every step", "add the 0 nT level")
    sig_m = np.sqrt(rss / dof_noise)                  # digits, one block mean
    gs = sig_m[None, :] / np.sqrt(sxx)[:, None]      # (S, 3)
    iref = int(np.argmin(np.abs(temps - reference_C)))
    if abs(temps[iref] - reference_C) > tolerance_C:
        raise InputError(source, "column 'temperature_C'", f"a temperature step at the reference {reference_C:g} C "
                         f"(within {tolerance_C:g} C)", f"steps at {', '.join(f'{x:.1f}' for x in temps)}",
                         "set reference_C to one of the steps")
    zref = np.abs(g[iref]) / gs[iref]
    share = np.abs(g[iref] * a) / np.linalg.norm(g[iref] * a)
    if np.any(zref < 5.0) or np.any(share < MIN_AXIS_SHARE):
        k = int(np.argmin(np.minimum(zref / 5.0, share / MIN_AXIS_SHARE)))
        raise InputError(source, f"axis {AXES[k]}", "an oblique setup in which every sensor axis sees the applied "
                         f"field (at least {MIN_AXIS_SHARE:.0%} of it, 5 sigma)",
                         f"{share[k]:.1%} of the field (response {g[iref, k]:.3g} +/- {gs[iref, k]:.2g} digit/nT)",
                         "turn the sensor oblique to the coil axis")
    rel = g[iref] / g                                  # A(T)/A(ref)
    rel_sig = np.abs(rel) * np.sqrt((gs / g) ** 2 + (gs[iref] / g[iref]) ** 2)
    rel_sig[iref] = 0.0
    comp = g / g[iref] - 1.0
    # response vectors in the orthogonal frame
    v = g * a                                          # nT reading per nT applied, sensor frame
    vs = gs * a
    cinv = np.linalg.inv(ce)
    b = v @ cinv.T                                     # (S, 3)
    cov = np.einsum("ij,sj,kj->sik", cinv, vs ** 2, cinv)   # (S, 3, 3)
    f = np.linalg.norm(b, axis=1)
    u = b / f[:, None]
    var_f = np.einsum("si,sij,sj->s", u, cov, u)
    w = 1.0 / var_f
    fbar = np.sum(w * f) / np.sum(w)
    chi_f = float(np.sum(w * (f - fbar) ** 2))
    # direction: project unit vectors on the plane perpendicular to the mean direction
    dbar = np.sum(u / var_f[:, None], axis=0)
    dbar /= np.linalg.norm(dbar)
    q = np.linalg.svd(np.eye(3) - np.outer(dbar, dbar))[0][:, :2]     # (3, 2) basis of the plane
    e = u @ q                                         # (S, 2)
    ce2 = np.einsum("ia,sij,jb->sab", q, cov, q) / (f ** 2)[:, None, None]
    ci = np.linalg.inv(ce2)
    ebar = np.linalg.solve(ci.sum(axis=0), np.einsum("sab,sb->a", ci, e))
    de = e - ebar
    chi_d = float(np.einsum("sa,sab,sb->", de, ci, de))
    # Satterthwaite: each axis' noise variance is estimated with dof_noise degrees of freedom;
    # a statistic that mixes the axes has more effective degrees of freedom.
    var_k = (sig_m * a) ** 2
    c_int = (u[iref] @ cinv) ** 2 * var_k
    _, evec = np.linalg.eigh(q.T @ cov[iref] @ q)
    c_dir = ((q @ evec).T @ cinv) ** 2 * var_k          # (2, 3): per principal direction of the plane
    nu_int = float(dof_noise * c_int.sum() ** 2 / np.sum(c_int ** 2))
    nu_dir = float(np.min(dof_noise * c_dir.sum(axis=1) ** 2 / np.sum(c_dir ** 2, axis=1)))
    itest = _ftest(chi_f, ns - 1, nu_int, alpha)
    dtest = _ftest(chi_d, 2 * (ns - 1), nu_dir, alpha)
    ang = np.degrees(np.arccos(np.clip(u @ u[iref], -1.0, 1.0)))
    inten = f / f[iref] - 1.0
    size_i = float(np.max(np.abs(inten)))               # relative intensity change
    size_d = float(np.radians(np.max(ang)))             # direction change, rad (= relative perpendicular change)
    if dtest["significant"] and (not itest["significant"] or size_i < RATIO * size_d):
        diagnosis, pattern = "rotation", ""
    elif itest["significant"]:
        diagnosis = "gain"
        pattern = "per_axis" if (dtest["significant"] and size_d >= PATTERN_RATIO * size_i) else "common"
    else:
        diagnosis, pattern = "no_change", ""
    # linear slopes of rho_k(T) (weighted; reference step's own noise ignored)
    x = temps - reference_C
    slope = np.zeros(3)
    slope_sig = np.zeros(3)
    slope_p = np.ones(3)
    sd = np.where(rel_sig > 0, rel_sig, np.abs(rel) * np.sqrt(2) * gs / np.abs(g))
    for k in range(3):
        wk = 1.0 / sd[:, k] ** 2
        X = np.stack([np.ones(ns), x], axis=1)
        cv = np.linalg.inv(X.T @ (X * wk[:, None]))
        beta = cv @ (X.T @ (wk * rel[:, k]))
        resid = rel[:, k] - X @ beta
        dofk = ns - 2
        scale = max(1.0, float(np.sum(wk * resid ** 2)) / dofk) if dofk > 0 else 1.0
        slope[k] = beta[1]
        slope_sig[k] = np.sqrt(cv[1, 1] * scale)
        slope_p[k] = float(2 * stats.t.sf(abs(slope[k] / slope_sig[k]), max(dofk, 1)))
    sig = slope_p < alpha
    model = np.where(sig & (diagnosis == "gain"), slope, 0.0)
    comp_max = 100 * float(np.max(np.abs(comp)))
    int_max = 100 * float(np.max(np.abs(inten)))
    rot_max = float(np.max(ang))
    texts = {"gain": f"gain change: total intensity changes by up to {int_max:.3g}% "
                     f"(p = {itest['p_value']:.2g}) with components up to {comp_max:.3g}%",
             "rotation": f"rotation of the sensor: components change by up to {comp_max:.3g}% while the total "
                         f"intensity stays within {int_max:.3g}% (p = {itest['p_value']:.2g}); direction moves "
                         f"{rot_max:.3g} deg (p = {dtest['p_value']:.2g})",
             "no_change": f"no significant change: components within {comp_max:.3g}%, total within {int_max:.3g}%"}
    return SensitivityTemperatureResult(
        temperatures_C=temps, reference_C=float(reference_C), reference_step_C=float(temps[iref]), response=g,
        response_sigma=gs,
        relative_sensitivity=rel, relative_sensitivity_sigma=rel_sig, component_change=comp,
        intensity_change=inten, direction_change_deg=ang, intensity_test=itest, direction_test=dtest,
        diagnosis=diagnosis, gain_pattern=pattern, rotation_deg_max=rot_max, slope_per_C=slope,
        slope_sigma=slope_sig, slope_p=slope_p, slope_significant=sig, model_slope_per_C=model,
        noise_nT=sig_m * a, alpha=float(alpha), message=texts[diagnosis])
