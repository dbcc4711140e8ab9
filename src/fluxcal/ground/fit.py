"""The ground-calibration estimator: A, Cε and Cδ per range from all setups jointly (eqs. 1-6).

For each range:

1. the samples are averaged per field level and straight lines are fitted per run (setup, coil
   axis) and sensor axis, which eliminates the zero offsets and the facility residual field
   exactly (one free intercept per run and axis; :mod:`fluxcal.ground.solver`);
2. the design is checked (:func:`~fluxcal.ground.identifiability.require_identifiable`) before any
   solving;
3. starting values come from one linear solve (the model linearized at zero angles and
   sensitivities from the slope-row norms), then batched Gauss-Newton with the analytic Jacobian
   (:func:`~fluxcal.ground.model.slope_jacobian`);
4. the noise level of each sensor axis is the residual variance of the whole fit (scatter of the
   level means about their lines plus the lack of fit of the 15-parameter model), the fit is
   re-weighted with it and the covariance is ``(JᵀWJ)⁻¹`` with those weights.  An optional Huber
   loss down-weights outlying levels; an optional residual bootstrap gives a second covariance.

Ranges enter the average angles when their largest angle sigma is at most
``max_angle_sigma_deg`` (default the profile's ``ground.angle_accuracy_deg``, else 0.1°, the
mirror accuracy the paper requires), so a range degraded by the ambient field is left out by its
own uncertainties.  Inter-axis angles (Table 5) follow from the average Cε and Cδ.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from fluxcal import __version__
from fluxcal._results import chi2_limit, covariance_by_name
from fluxcal._thresholds import ILL_CONDITIONED_NORMAL
from fluxcal.errors import ConvergenceWarning, FluxcalError, IllConditionedWarning
from fluxcal.geometry import coil_interaxis_angles, sensor_interaxis_angles
from fluxcal.ground.campaign import Campaign, RangeData
from fluxcal.ground.identifiability import DesignReport, require_identifiable
from fluxcal.ground.linearity import (
    ROUNDING_VARIANCE,
    LinearityTest,
    correlated_poly_fits,
    first_rows,
    linearity_test,
    repeated_runs_test,
)
from fluxcal.ground.model import PARAM_NAMES, lack_of_fit_dof, matrices, slope_jacobian, slope_matrices
from fluxcal.ground.solver import gauss_newton, level_means, line_fits
from fluxcal.profile import COIL_ANGLE_KEYS, SENSOR_ANGLE_KEYS

__all__ = ["GroundFitter", "GroundResult", "Linearity", "RangeFit", "fit_campaign", "fit_range"]

_DEG = np.degrees(1.0)
#: Conversion of a parameter vector to file units (nT/digit, degrees).
UNIT = np.concatenate([np.ones(3), np.full(12, _DEG)])
HUBER_C = 1.345


@dataclass(frozen=True)
class Linearity:
    """Straightness of reading against applied field for one run (setup, coil axis).

    Attributes
    ----------
    setup : str
    coil_axis : str
    sensor_axis : str
        The axis that carries the field (largest coupling in K).
    correlation : float
        Pearson r of the samples of that axis against ``applied_nT``.
    nonlinearity : float
        Largest level-mean residual about the straight line over the reading at the largest
        applied field (an upper bound: ambient disturbances count too); Table 1 asks for < 1e-3.
    poly_nonlinearity : float
        ``max(|q| b_max, |k| b_max²) / |g|`` from a fit ``c + g b + q b² + k b³`` of the level means
        (the quadratic and cubic deviation at full applied field, relative to the reading).
    poly_nonlinearity_sigma : float
        Its one-sigma uncertainty (from the axis's level noise); a value below about twice this is
        not a detected non-linearity.
    poly_coefficients_rel : tuple of float
        ``(q, k) / |g|`` (:func:`fluxcal.ground.linearity.correlated_poly_fits`; empty: too few levels).
    poly_covariance_rel : tuple of tuple of float
        Their covariance (generalized least squares), with the level noise about the polynomial pooled
        over the runs of the axis and the level errors' correlation in time estimated over the range
        (:func:`fluxcal.ground.linearity.correlated_poly_fits`: the least favourable point of its
        confidence set where the range's test is the repeated-runs one, else referred to its bootstrap).
    poly_noise_dof : float
        Degrees of freedom of that pooled noise.
    """

    setup: str
    coil_axis: str
    sensor_axis: str
    correlation: float
    nonlinearity: float
    poly_nonlinearity: float = float("nan")
    poly_nonlinearity_sigma: float = float("nan")
    poly_coefficients_rel: tuple[float, ...] = ()
    poly_covariance_rel: tuple[tuple[float, ...], ...] = ()
    poly_noise_dof: float = float("nan")

    @property
    def within_spec(self) -> bool | None:
        """Polynomial non-linearity below 1e-3 at 2 sigma: True; above at 2 sigma: False; else None (unresolved)."""
        v, s = self.poly_nonlinearity, self.poly_nonlinearity_sigma
        if not np.isfinite(v) or not np.isfinite(s):
            return None
        if v + 2 * s < 1e-3:
            return True
        if v - 2 * s > 1e-3:
            return False
        return None


@dataclass(frozen=True)
class RangeFit:
    """The fit of one range (frozen; estimates in nT/digit and rad, covariance in the same units).

    Attributes
    ----------
    index : int
    params : ndarray, shape (15,)
        In the order of :data:`~fluxcal.ground.model.PARAM_NAMES`.
    covariance : ndarray, shape (15, 15)
    names : tuple of str
    status : str
        ``"converged"`` or ``"max_iter"``.
    message : str
    n_iter : int
    n_samples, n_levels, dof : int
    noise_digits : ndarray, shape (3,)
        Residual standard deviation of a level mean per sensor axis, digits.
    residual_rms_digits : float
        RMS of the sample residuals about the fitted model (all axes), digits.
    residual_rms_axis : ndarray, shape (3,)
    design : DesignReport
    linearity : tuple of Linearity
    setups : tuple of str
    bootstrap_covariance : ndarray (15, 15) or None
    n_bootstrap : int
    loss : str
    lack_of_fit_chi2 : float
        Reduced chi-square of the slopes about the 15-parameter model, with the noise taken from the
        scatter about the run lines alone (9 S − 15 degrees of freedom).  Near 1 when the level errors
        are independent; well below 1 hints at errors correlated between levels (sigmas too large),
        well above 1 at a model error or drifts within runs.
    linearity_result : LinearityTest or None
        The range's linearity test as the fit ran it (:func:`fluxcal.ground.linearity.repeated_runs_test`
        over the repeated runs of each sensor axis); None where the runs cannot make that test, and
        :attr:`linearity_test` is then the model-based test of the per-run coefficients.
    """

    index: int
    params: NDArray[np.float64]
    covariance: NDArray[np.float64]
    names: tuple[str, ...]
    status: str
    message: str
    n_iter: int
    n_samples: int
    n_levels: int
    dof: int
    noise_digits: NDArray[np.float64]
    residual_rms_digits: float
    residual_rms_axis: NDArray[np.float64]
    design: DesignReport
    linearity: tuple[Linearity, ...]
    setups: tuple[str, ...]
    bootstrap_covariance: NDArray[np.float64] | None = None
    n_bootstrap: int = 0
    loss: str = "linear"
    lack_of_fit_chi2: float = float("nan")
    linearity_result: LinearityTest | None = None

    @property
    def sigma(self) -> NDArray[np.float64]:
        """One-sigma uncertainties (nT/digit, rad)."""
        return np.sqrt(np.diag(self.covariance))

    def value(self, name: str) -> float:
        """An estimate by parameter name (nT/digit or rad)."""
        return float(self.params[self.names.index(name)])

    def cov(self, a: str, b: str | None = None) -> float:
        """Covariance element by parameter names (variance when ``b`` is omitted)."""
        return covariance_by_name(self.names, self.covariance, a, b)

    @property
    def lack_of_fit_dof(self) -> int:
        """Degrees of freedom of :attr:`lack_of_fit_chi2` (9 slopes per setup − 15 parameters)."""
        return lack_of_fit_dof(len(self.setups))

    @property
    def lack_of_fit_chi2_limit(self) -> float:
        """Upper 3σ acceptance of :attr:`lack_of_fit_chi2` (:func:`fluxcal._results.chi2_limit`)."""
        return chi2_limit(self.lack_of_fit_dof)

    @property
    def angle_sigma_max_deg(self) -> float:
        """Largest angle sigma, degrees (the average's selection criterion)."""
        return float(np.max(self.sigma[3:]) * _DEG)

    @property
    def min_correlation(self) -> float:
        """Smallest |r| over the runs."""
        return float(min(abs(lin.correlation) for lin in self.linearity))

    @property
    def max_nonlinearity(self) -> float:
        """Largest relative nonlinearity over the runs (max-residual bound)."""
        return float(max(lin.nonlinearity for lin in self.linearity))

    @property
    def linearity_test(self) -> LinearityTest | None:
        """The calibrated linearity test of the range (:mod:`fluxcal.ground.linearity`), spec 1e-3 (Table 1).

        The repeated-runs sign-flip test the fit ran (:attr:`linearity_result`); where the runs cannot
        make it, the Wald test of the per-run coefficients with their bootstrap-scaled covariance.
        """
        if self.linearity_result is not None:
            return self.linearity_result
        runs = [lin for lin in self.linearity if lin.poly_coefficients_rel]
        if not runs or len({len(lin.poly_coefficients_rel) for lin in runs}) != 1:
            return None
        nu = np.array([lin.poly_coefficients_rel for lin in runs])
        cov = np.array([lin.poly_covariance_rel for lin in runs])
        dof = min(lin.poly_noise_dof for lin in runs)
        return linearity_test(nu, cov, max(dof, 1.0), spec=1e-3, alpha=0.05)

    @property
    def linearity_verdict(self) -> str:
        """``"within spec"``, ``"out of spec"`` (above 1e-3 with significance) or ``"not resolved"``."""
        t = self.linearity_test
        return "not resolved" if t is None else t.verdict


@dataclass(frozen=True)
class GroundResult:
    """All ranges, the average alignment and the inter-axis angles (RESULT.json of CONTRACT §1).

    Attributes
    ----------
    instrument : str
    ranges : dict of int to RangeFit
    ranges_used : tuple of int
        Ranges that enter the average (selected by their angle uncertainties).
    average : ndarray, shape (12,)
        Mean angles (rad) over :attr:`ranges_used`, order φ, θ, ϕ, λ.
    average_sigma : ndarray, shape (12,)
    interaxis_deg : dict
        ``{"sensor": {"xy", "yz", "zx"}, "coil": {...}}`` from the average angles.
    interaxis_sigma_deg : dict
    sensitivity_at_average : dict of int to (ndarray (3,), ndarray (3,))
        Sensitivities (and sigmas) refitted with the angles fixed at the average (the paper's Table 6).
    max_angle_sigma_deg : float
        The selection threshold.
    linearity_spec : float
    """

    instrument: str
    ranges: dict[int, RangeFit]
    ranges_used: tuple[int, ...]
    average: NDArray[np.float64]
    average_sigma: NDArray[np.float64]
    interaxis_deg: dict[str, dict[str, float]]
    interaxis_sigma_deg: dict[str, dict[str, float]]
    sensitivity_at_average: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]]
    max_angle_sigma_deg: float
    linearity_spec: float = 1e-3
    notes: tuple[str, ...] = field(default=())

    def to_dict(self) -> dict:
        """RESULT.json content: the contract's keys plus documented extras."""
        out: dict = {"instrument": self.instrument, "fluxcal_version": __version__, "ranges": {}}
        for r, fit in self.ranges.items():
            p, s = fit.params * UNIT, fit.sigma * UNIT
            cov = fit.covariance * np.outer(UNIT, UNIT)
            d = {
                "sensitivity_nT_per_digit": dict(zip("xyz", p[:3])),
                "sensitivity_sigma": dict(zip("xyz", s[:3])),
                "sensor_angles_deg": dict(zip(SENSOR_ANGLE_KEYS, p[3:9])),
                "sensor_angles_sigma_deg": dict(zip(SENSOR_ANGLE_KEYS, s[3:9])),
                "coil_angles_deg": dict(zip(COIL_ANGLE_KEYS, p[9:15])),
                "coil_angles_sigma_deg": dict(zip(COIL_ANGLE_KEYS, s[9:15])),
                "min_correlation": fit.min_correlation,
                "used_in_average": r in self.ranges_used,
                "covariance": {"parameters": list(fit.names), "units": "nT/digit for A_*, degrees for angles",
                               "matrix": cov.tolist()},
                "status": fit.status,
                "message": fit.message,
                "n_iter": fit.n_iter,
                "n_samples": fit.n_samples,
                "n_levels": fit.n_levels,
                "dof": fit.dof,
                "residual_rms_digits": fit.residual_rms_digits,
                "residual_rms_digits_per_axis": dict(zip("xyz", fit.residual_rms_axis)),
                "level_noise_digits": dict(zip("xyz", fit.noise_digits)),
                "loss": fit.loss,
                "lack_of_fit_chi2_reduced": fit.lack_of_fit_chi2,
                "setups": list(fit.setups),
                "design": {"rank": fit.design.rank, "condition_number": fit.design.condition_number,
                           "singular_values": fit.design.singular_values.tolist()},
                "max_angle_sigma_deg": fit.angle_sigma_max_deg,
                "max_nonlinearity": fit.max_nonlinearity,
                "linearity_verdict": fit.linearity_verdict,
                "linearity_test": fit.linearity_test.to_dict() if fit.linearity_test is not None else None,
                "linearity": [{"setup": lin.setup, "coil_axis": lin.coil_axis, "sensor_axis": lin.sensor_axis,
                               "correlation": lin.correlation, "nonlinearity": lin.nonlinearity,
                               "poly_nonlinearity": lin.poly_nonlinearity,
                               "poly_nonlinearity_sigma": lin.poly_nonlinearity_sigma,
                               "poly_coefficients_rel": list(lin.poly_coefficients_rel),
                               "poly_coefficients_sigma_rel": [float(np.sqrt(max(lin.poly_covariance_rel[k][k], 0.0)))
                                                               for k in range(len(lin.poly_coefficients_rel))]}
                              for lin in fit.linearity],
            }
            if r in self.sensitivity_at_average:
                v, sg = self.sensitivity_at_average[r]
                d["sensitivity_at_average_angles_nT_per_digit"] = dict(zip("xyz", v))
                d["sensitivity_at_average_angles_sigma"] = dict(zip("xyz", sg))
            if fit.bootstrap_covariance is not None:
                bs = np.sqrt(np.diag(fit.bootstrap_covariance)) * UNIT
                d["bootstrap"] = {"n": fit.n_bootstrap,
                                  "sigma": dict(zip(fit.names, bs)),
                                  "matrix": (fit.bootstrap_covariance * np.outer(UNIT, UNIT)).tolist()}
            out["ranges"][str(r)] = d
        av, avs = self.average * _DEG, self.average_sigma * _DEG
        out["average"] = {
            "ranges_used": list(self.ranges_used),
            "sensor_angles_deg": dict(zip(SENSOR_ANGLE_KEYS, av[:6])),
            "coil_angles_deg": dict(zip(COIL_ANGLE_KEYS, av[6:])),
            "sensor_angles_sigma_deg": dict(zip(SENSOR_ANGLE_KEYS, avs[:6])),
            "coil_angles_sigma_deg": dict(zip(COIL_ANGLE_KEYS, avs[6:])),
            "selection": f"ranges whose largest angle sigma <= {self.max_angle_sigma_deg:g} deg",
            "max_angle_sigma_deg": self.max_angle_sigma_deg,
        }
        if self.notes:
            out["average"]["notes"] = list(self.notes)
        out["interaxis_deg"] = self.interaxis_deg
        out["interaxis_sigma_deg"] = self.interaxis_sigma_deg
        return out

    def format_tables(self, sensor: str = "Sensor", cell: Callable[[float, float], str] | None = None) -> str:
        """A printout laid out like the paper's Tables 3-6 (ours, with one-sigma values).

        Parameters
        ----------
        sensor : str
            The sensor's name for Table 5's row (the instrument profile's, e.g. ``MGF-S`` for SELENE).
        cell : callable, optional
            ``cell(value, sigma) -> str`` of every table entry (the command line passes its one
            value-at-the-precision-of-its-sigma formatter); default ``value±sigma`` to two significant
            digits of the sigma.

        Returns
        -------
        str
            Each table's columns right-aligned to their widest entry (angles in deg, sensitivities in nT/digit).
        """
        fmt = cell or _sig_fmt
        lines: list[str] = []

        def table(head: list[str], rows: list[tuple[str, list[str]]]) -> None:
            w0 = max([len(r[0]) for r in rows] + [0]) + 2
            widths = [max(len(h), *(len(r[1][i]) for r in rows)) + 2 for i, h in enumerate(head)]
            lines.append(" " * w0 + "".join(f"{h:>{w}}" for h, w in zip(head, widths, strict=True)))
            for label, cells in rows:
                lines.append(f"{label:<{w0}}" + "".join(f"{c:>{w}}" for c, w in zip(cells, widths, strict=True)))

        def cells(vals: NDArray[np.float64], sig: NDArray[np.float64]) -> list[str]:
            return [fmt(float(v), float(s)) for v, s in zip(vals, sig, strict=True)]

        for title, sl, keys in (("Table 3. Sensor-mirror angles (deg)", slice(3, 9), SENSOR_ANGLE_KEYS),
                                ("Table 4. Coil-mirror angles (deg)", slice(9, 15), COIL_ANGLE_KEYS)):
            lines.append(title)
            rows = [(f"range-{r}" + ("" if r in self.ranges_used else " (not used)"),
                     cells(fit.params[sl] * _DEG, fit.sigma[sl] * _DEG)) for r, fit in self.ranges.items()]
            a = slice(sl.start - 3, sl.stop - 3)
            rows.append((f"Average of range-{','.join(map(str, self.ranges_used))}",
                         cells(self.average[a] * _DEG, self.average_sigma[a] * _DEG)))
            table(list(keys), rows)
            lines.append("")
        lines.append("Table 5. Angle between the axes (deg)")
        pairs = ("xy", "yz", "zx")
        table([k.upper() for k in pairs],
              [(label, cells(np.array([self.interaxis_deg[part][k] for k in pairs]),
                             np.array([self.interaxis_sigma_deg[part][k] for k in pairs])))
               for part, label in (("sensor", sensor), ("coil", "Coil"))])
        lines.append("")
        lines.append("Table 6. Sensitivity (nT/digit): joint fit | at the average angles")
        rows = []
        for r, fit in self.ranges.items():
            rows.append((f"range-{r}", cells(fit.params[:3], fit.sigma[:3])))
            if r in self.sensitivity_at_average:
                v, sg = self.sensitivity_at_average[r]
                rows.append(("  at average angles", cells(np.asarray(v), np.asarray(sg))))
        table(["AX", "AY", "AZ"], rows)
        lines.append("")
        lines.append(f"Linearity: min |r| and max nonlinearity (spec < {self.linearity_spec:g})")
        for r, fit in self.ranges.items():
            worst = max(fit.linearity, key=lambda lin: lin.poly_nonlinearity)
            lines.append(f"  range-{r}: min |r| = {fit.min_correlation:.6f}, max residual/reading = "
                         f"{fit.max_nonlinearity:.2e}, polynomial {worst.poly_nonlinearity:.1e}"
                         f"±{worst.poly_nonlinearity_sigma:.1e} ({fit.linearity_verdict}); "
                         f"status {fit.status}, {fit.n_iter} iterations, "
                         f"residual rms {fit.residual_rms_digits:.3g} digits")
        return "\n".join(lines) + "\n"


def _sig_fmt(v: float, s: float) -> str:
    if not (s > 0 and np.isfinite(s)):
        return f"{v:.6g}"
    dec = max(0, int(-np.floor(np.log10(float(f"{s:.2g}")))) + 1)
    return f"{v:.{dec}f}±{s:.{dec}f}"


def _poly_nonlinearity(b: NDArray[np.float64], y: NDArray[np.float64], sigma: float) -> tuple[float, float]:
    """Quadratic/cubic deviation at full field relative to the reading, and its sigma (level means)."""
    deg = 3 if np.unique(b).size >= 5 else 2
    if np.unique(b).size < deg + 2:
        return float("nan"), float("nan")
    bmax = float(np.max(np.abs(b)))
    x = np.vander(b / bmax, deg + 1, increasing=True)          # 1, u, u², u³ with u = b / b_max
    xtx_inv = np.linalg.inv(x.T @ x)
    coef = xtx_inv @ x.T @ y
    g = coef[1]
    if g == 0:
        return float("inf"), float("inf")
    rel = np.abs(coef[2:]) / abs(g)
    sig = sigma * np.sqrt(np.diag(xtx_inv)[2:]) / abs(g)
    k = int(np.argmax(rel))
    return float(rel[k]), float(sig[k])


def _linearity(rd: RangeData, names: tuple[str, ...], ks: NDArray[np.float64], lm, slopes,
               sigma: NDArray[np.float64]) -> tuple:
    out: list[Linearity] = []
    runs = []
    for s, sname in enumerate(names):
        for j in range(3):
            i = int(np.argmax(np.abs(ks[s][:, j])))
            sel = (rd.setup == s) & (rd.coil_axis == j)
            b = rd.applied_nT[sel]
            m = rd.digits[sel, i].astype(float)
            sb, sm = b.std(), m.std()
            r = float(np.mean((b - b.mean()) * (m - m.mean())) / (sb * sm)) if sb > 0 and sm > 0 else 0.0
            lsel = lm.run == s * 3 + j
            g = slopes.g[s, i, j]
            c = slopes.ybar[s, i, j] - g * slopes.bbar[s, i, j]
            res = lm.y[lsel, i] - c - g * lm.b[lsel]
            full = abs(g) * np.max(np.abs(lm.b[lsel]))
            nl = float(np.max(np.abs(res)) / full) if full > 0 else float("inf")
            pn, ps = _poly_nonlinearity(lm.b[lsel], lm.y[lsel, i], float(sigma[i]))
            out.append(Linearity(sname, "xyz"[j], "xyz"[i], r, nl, pn, ps))
            runs.append((len(out) - 1, lm.b[lsel], lm.y[lsel, i], i, lsel))
    # the test: the runs of each loaded sensor axis (one per setup) are repeated measurements of its
    # non-linearity, and a sign-flip test over them holds its level whatever the level errors' correlation
    # in time (repeated_runs_test); where there are too few repeated runs, the model-based test: noise of a
    # level mean about the polynomial itself, pooled per loaded axis, with the level errors' correlation in
    # time estimated and the statistic referred to a parametric bootstrap.  The per-run coefficients are the
    # GLS ones either way (at the least favourable point of the correlation's confidence set where the
    # repeated-runs test decides: no bootstrap is then run); the levels' acquisition order is their first
    # sample's row
    b_list = [b for _k, b, _y, _i, _s in runs]
    y_list = [y for _k, _b, y, _i, _s in runs]
    g_list = [i for _k, _b, _y, i, _s in runs]
    test = repeated_runs_test(b_list, y_list, g_list, spec=1e-3, alpha=0.05, quantum=ROUNDING_VARIANCE)
    first = first_rows(lm.sample_level, lm.n.size)
    nu, cv, dof, _corr = correlated_poly_fits(b_list, y_list, [first[lsel] for _k, _b, _y, _i, lsel in runs], g_list,
                                              correlated=True, quantum=ROUNDING_VARIANCE,
                                              method="bound" if test is not None else "bootstrap")
    for (k, _b, _y, _i, _s), nu_k, cv_k, dof_k in zip(runs, nu, cv, dof):
        if nu_k.size:
            out[k] = replace(out[k], poly_coefficients_rel=tuple(nu_k.tolist()),
                             poly_covariance_rel=tuple(tuple(row) for row in cv_k.tolist()),
                             poly_noise_dof=float(dof_k))
    return tuple(out), test


def _start(g_obs: NDArray[np.float64], weight: NDArray[np.float64], ks: NDArray[np.float64]) -> NDArray[np.float64]:
    """Starting values from one linear solve (the model linearized at zero angles)."""
    row_norm = np.linalg.norm(g_obs, axis=-1).mean(axis=-2)        # (..., 3): ≈ 1/A
    p0 = np.concatenate([1.0 / row_norm, np.zeros((*row_norm.shape[:-1], 12))], axis=-1)
    g0, jac = slope_jacobian(p0, ks)
    nb = p0.shape[0]
    r = ((g_obs - g0) * weight).reshape(nb, -1)
    j = (jac * weight[..., None]).reshape(nb, r.shape[1], 15)
    scl = np.concatenate([p0[:, :3], np.ones((nb, 12))], axis=1)
    out = p0.copy()
    for b in range(nb):
        step, *_ = np.linalg.lstsq(j[b] * scl[b], r[b], rcond=None)
        out[b] += step * scl[b]
    return out


def _solve(slopes, sig: NDArray[np.float64], ks: NDArray[np.float64], p0: NDArray[np.float64],
           free: NDArray[np.bool_] | None = None) -> tuple:
    weight = (np.sqrt(slopes.sbb) / sig[None, :, None])[None]
    p, nit, conv = gauss_newton(slopes.g[None], weight, ks, p0, free=free)
    return p, nit, conv, weight[0]


def fit_range(campaign: Campaign, index: int, loss: str = "linear", bootstrap: int = 0,
              random_state: int | np.random.Generator | None = None, check: bool = True) -> RangeFit:
    """Fit the 15 parameters of one range from all of its setups.

    Parameters
    ----------
    campaign : Campaign
    index : int
        The range.
    loss : {"linear", "huber"}
        ``huber`` down-weights outlying field levels (Huber weights, c = 1.345 sigma).
    bootstrap : int
        Number of residual-bootstrap resamples (0: none).
    random_state : int or Generator, optional
        Seed of the bootstrap.
    check : bool
        Run the identifiability check first (raises IdentifiabilityError).

    Returns
    -------
    RangeFit

    Raises
    ------
    IdentifiabilityError
        The setups of this range cannot determine every parameter.
    """
    if loss not in ("linear", "huber"):
        raise FluxcalError(f"loss must be 'linear' or 'huber', got {loss!r}")
    rd = campaign.ranges[index]
    used = np.unique(rd.setup)
    # re-index setups to the ones present in this range
    remap = -np.ones(len(campaign.setup_names), dtype=int)
    remap[used] = np.arange(used.size)
    setup = remap[rd.setup]
    ks = campaign.ks[used]
    names = tuple(campaign.setup_names[i] for i in used)
    lm = level_means(setup, rd.coil_axis, rd.applied_nT, rd.digits)
    ns = used.size
    w_lev = np.ones_like(lm.y)
    slopes = line_fits(lm.run, lm.b, lm.y, ns, w_lev)
    n_runs = 3 * ns
    n_lev = lm.b.size
    dof_axis = n_lev - n_runs - 5
    if dof_axis < 1:
        raise FluxcalError(f"range {index}: {n_lev} field levels in {n_runs} runs leave no degrees of freedom "
                           "for the residual variance; apply more field levels")
    pre_w = np.sqrt(slopes.sbb)
    design = (require_identifiable(ks, names, f"range {index}", weight=pre_w) if check
              else None)
    sig0 = np.sqrt(np.maximum(slopes.ss_within / max(n_lev - 2 * n_runs, 1), 1e-30))
    p0 = _start(slopes.g[None], (pre_w / sig0[:, None])[None], ks)
    n_total = 0
    for _it in range(4 if loss == "huber" else 1):
        p, nit, conv, weight = _solve(slopes, sig0, ks, p0)
        n_total += int(nit[0])
        sig = _axis_sigma(slopes, p[0], ks, dof_axis)
        if loss == "huber":
            w_lev = _huber_weights(lm, slopes, p[0], ks, sig, ns)
            slopes = line_fits(lm.run, lm.b, lm.y, ns, w_lev)
        sig0 = sig
        p0 = p
    p, nit2, conv, weight = _solve(slopes, sig0, ks, p0)
    n_total += int(nit2[0])
    sig = _axis_sigma(slopes, p[0], ks, dof_axis)
    weight = np.sqrt(slopes.sbb) / sig[None, :, None]
    p = p[0]
    _g, jac = slope_jacobian(p, ks)
    jw = (jac * weight[..., None]).reshape(-1, 15)
    scl = np.concatenate([np.abs(p[:3]), np.ones(12)])
    js = jw * scl
    jtj = js.T @ js
    cond = np.linalg.cond(jtj)
    if cond > ILL_CONDITIONED_NORMAL:
        warnings.warn(f"range {index}: the normal matrix is ill-conditioned (condition number {cond:.3g})",
                      IllConditionedWarning, stacklevel=2)
    cov = np.linalg.inv(jtj) / np.outer(1 / scl, 1 / scl)
    status = "converged" if bool(conv[0]) else "max_iter"
    message = (f"Gauss-Newton converged in {n_total} iterations" if status == "converged"
               else "Gauss-Newton stopped at the iteration limit before its tolerance")
    if status != "converged":
        warnings.warn(f"range {index}: {message}", ConvergenceWarning, stacklevel=2)
    if cond > ILL_CONDITIONED_NORMAL:
        message += f"; the normal matrix is ill-conditioned (condition number {cond:.3g})"
    # sample residuals about the fitted model (digits)
    gfit = slope_matrices(p, ks)
    cfit = slopes.ybar - gfit * slopes.bbar                       # (S, 3, 3): intercepts [s, i, j]
    run_s, run_j = lm.run // 3, lm.run % 3
    pred_lev = cfit[run_s, :, run_j] + gfit[run_s, :, run_j] * lm.b[:, None]   # (L, 3)
    res_samples = rd.digits - pred_lev[lm.sample_level]
    rms_axis = np.sqrt(np.mean(res_samples ** 2, axis=0))
    lin, lin_test = _linearity(RangeData(rd.index, setup, rd.coil_axis, rd.applied_nT, rd.digits, rd.lines), names,
                               ks, lm, slopes, sig)
    sig_w = np.sqrt(np.maximum(slopes.ss_within / max(n_lev - 2 * n_runs, 1), 1e-30))
    lof = float(np.sum(slopes.sbb * ((slopes.g - gfit) / sig_w[None, :, None]) ** 2) / lack_of_fit_dof(ns))
    bcov = None
    if bootstrap > 0:
        bcov = _bootstrap(lm, slopes, p, ks, sig, ns, n_lev, dof_axis, w_lev, bootstrap, random_state)
    if design is None:
        from fluxcal.ground.identifiability import analyze_design
        design = analyze_design(ks, weight=pre_w)
    return RangeFit(index=index, params=p, covariance=cov, names=PARAM_NAMES, status=status, message=message,
                    n_iter=n_total, n_samples=int(rd.digits.shape[0]), n_levels=int(n_lev), dof=int(3 * dof_axis),
                    noise_digits=sig, residual_rms_digits=float(np.sqrt(np.mean(res_samples ** 2))),
                    residual_rms_axis=rms_axis, design=design, linearity=lin, setups=names,
                    bootstrap_covariance=bcov, n_bootstrap=int(bootstrap), loss=loss,
                    lack_of_fit_chi2=lof, linearity_result=lin_test)


def _axis_sigma(slopes, p: NDArray[np.float64], ks: NDArray[np.float64], dof_axis: int) -> NDArray[np.float64]:
    """Residual standard deviation of a level mean per sensor axis: within-line scatter plus lack of fit."""
    g = slope_matrices(p, ks)
    lof = np.sum(slopes.sbb * (slopes.g - g) ** 2, axis=(-3, -1))      # (..., 3) over s, j
    return np.sqrt(np.maximum((slopes.ss_within + lof) / dof_axis, 1e-30))


def _huber_weights(lm, slopes, p, ks, sig, ns) -> NDArray[np.float64]:
    g = slope_matrices(p, ks)
    c = slopes.ybar - g * slopes.bbar
    rs, rj = lm.run // 3, lm.run % 3
    pred = c[rs, :, rj] + g[rs, :, rj] * lm.b[:, None]
    u = np.abs(lm.y - pred) / sig
    return np.where(u <= HUBER_C, 1.0, HUBER_C / np.maximum(u, 1e-300))


def _bootstrap(lm, slopes, p, ks, sig, ns, n_lev, dof_axis, w_lev, n_boot, random_state) -> NDArray[np.float64]:
    """Residual bootstrap of the level means (residuals resampled per sensor axis), batched refits."""
    rng = random_state if isinstance(random_state, np.random.Generator) else np.random.default_rng(random_state)
    g = slope_matrices(p, ks)
    c = slopes.ybar - g * slopes.bbar
    rs, rj = lm.run // 3, lm.run % 3
    pred = c[rs, :, rj] + g[rs, :, rj] * lm.b[:, None]           # (L, 3)
    res = (lm.y - pred) * np.sqrt(n_lev / dof_axis)
    idx = rng.integers(0, n_lev, size=(n_boot, n_lev, 3))
    ystar = pred[None] + np.take_along_axis(np.broadcast_to(res, (n_boot, n_lev, 3)), idx, axis=1)
    sl = line_fits(lm.run, lm.b, ystar, ns, w_lev)
    weight = np.sqrt(sl.sbb) / sig[None, None, :, None]
    pb, _n, _c = gauss_newton(sl.g, weight, ks, np.broadcast_to(p, (n_boot, 15)).copy())
    return np.cov(pb, rowvar=False)


@dataclass
class GroundFitter:
    """Fit every range of a campaign and combine them (configuration stored, validated in :meth:`fit`).

    Parameters
    ----------
    max_angle_sigma_deg : float, optional
        A range enters the average when its largest angle sigma is at most this (default the
        profile's ``ground.angle_accuracy_deg`` or 0.1°).
    loss : {"linear", "huber"}
    bootstrap : int
    random_state : int, optional
    ranges : list of int, optional
        Ranges to fit (default all in the data).
    """

    max_angle_sigma_deg: float | None = None
    loss: str = "linear"
    bootstrap: int = 0
    random_state: int | None = None
    ranges: list[int] | None = None

    def fit(self, campaign: Campaign) -> GroundResult:
        """Fit the campaign; raises IdentifiabilityError before solving an undeterminable range."""
        if self.bootstrap < 0:
            raise FluxcalError(f"bootstrap must be >= 0, got {self.bootstrap}")
        thr = self.max_angle_sigma_deg
        if thr is None:
            thr = float(campaign.profile.section("ground").get("angle_accuracy_deg", 0.1))
        if not thr > 0:
            raise FluxcalError(f"max_angle_sigma_deg must be > 0, got {thr}")
        todo = sorted(campaign.ranges) if self.ranges is None else list(self.ranges)
        for r in todo:
            if r not in campaign.ranges:
                raise FluxcalError(f"range {r} has no samples in {campaign.data_source} "
                                   f"(ranges present: {', '.join(map(str, sorted(campaign.ranges)))})")
        rng = np.random.default_rng(self.random_state)
        # identifiability of every range first, so nothing is solved for a campaign that will be refused
        for r in todo:
            rd = campaign.ranges[r]
            used = np.unique(rd.setup)
            require_identifiable(campaign.ks[used], [campaign.setup_names[i] for i in used],
                                 f"{campaign.source}: range {r}")
        fits = {r: fit_range(campaign, r, loss=self.loss, bootstrap=self.bootstrap, random_state=rng)
                for r in todo}
        return combine(campaign.profile.name, fits, thr, float(campaign.profile.raw.get("linearity", 1e-3)),
                       campaign)


def combine(instrument: str, fits: dict[int, RangeFit], thr: float, spec: float = 1e-3,
            campaign: Campaign | None = None) -> GroundResult:
    """Select the ranges for the average from their uncertainties, average, and derive Table 5."""
    notes = []
    used = tuple(r for r, f in fits.items() if f.angle_sigma_max_deg <= thr)
    if not used:
        best = min(fits, key=lambda r: fits[r].angle_sigma_max_deg)
        used = (best,)
        notes.append(f"no range has every angle sigma <= {thr:g} deg; the average is range {best} alone")
    ang = np.array([fits[r].params[3:] for r in used])
    cov = sum(fits[r].covariance[3:, 3:] for r in used) / len(used) ** 2
    avg = ang.mean(axis=0)
    avg_sig = np.sqrt(np.diag(cov))
    inter, inter_sig = _interaxis(avg, cov)
    sens_avg = {}
    if campaign is not None:
        for r in fits:
            sens_avg[r] = _sensitivity_at(campaign, r, avg, fits[r])
    return GroundResult(instrument=instrument, ranges=dict(fits), ranges_used=used, average=avg,
                        average_sigma=avg_sig, interaxis_deg=inter, interaxis_sigma_deg=inter_sig,
                        sensitivity_at_average=sens_avg, max_angle_sigma_deg=thr, linearity_spec=spec,
                        notes=tuple(notes))


def _interaxis(avg: NDArray[np.float64], cov: NDArray[np.float64]) -> tuple[dict, dict]:
    def f(q: NDArray[np.float64]) -> NDArray[np.float64]:
        _a, ce, cd = matrices(np.concatenate([np.ones(3), q]))
        s, c = sensor_interaxis_angles(ce), coil_interaxis_angles(cd)
        return np.degrees([s["xy"], s["yz"], s["zx"], c["xy"], c["yz"], c["zx"]])

    v = f(avg)
    h = 1e-7
    jac = np.stack([(f(avg + h * e) - f(avg - h * e)) / (2 * h) for e in np.eye(12)], axis=1)
    sg = np.sqrt(np.diag(jac @ cov @ jac.T))
    keys = ("xy", "yz", "zx")
    return ({"sensor": dict(zip(keys, v[:3])), "coil": dict(zip(keys, v[3:]))},
            {"sensor": dict(zip(keys, sg[:3])), "coil": dict(zip(keys, sg[3:]))})


def _sensitivity_at(campaign: Campaign, r: int, avg: NDArray[np.float64], fit: RangeFit) -> tuple:
    """Refit the sensitivities of range ``r`` with the angles fixed at the average (Table 6 practice)."""
    rd = campaign.ranges[r]
    used = np.unique(rd.setup)
    remap = -np.ones(len(campaign.setup_names), dtype=int)
    remap[used] = np.arange(used.size)
    ks = campaign.ks[used]
    lm = level_means(remap[rd.setup], rd.coil_axis, rd.applied_nT, rd.digits)
    sl = line_fits(lm.run, lm.b, lm.y, used.size)
    p0 = np.concatenate([fit.params[:3], avg])[None]
    free = np.zeros(15, dtype=bool)
    free[:3] = True
    weight = np.sqrt(sl.sbb) / fit.noise_digits[None, :, None]
    p, _n, _c = gauss_newton(sl.g[None], weight[None], ks, p0, free=free)
    _g, jac = slope_jacobian(p[0], ks)
    j = (jac * weight[..., None]).reshape(-1, 15)[:, :3]
    # lack of fit at fixed angles inflates the scatter: scale by the reduced chi-square when above 1
    r_ = ((sl.g - slope_matrices(p[0], ks)) * weight).ravel()
    chi2 = float(r_ @ r_) / max(r_.size - 3, 1)
    cov = np.linalg.inv(j.T @ j) * max(chi2, 1.0)
    return p[0, :3], np.sqrt(np.diag(cov))


def fit_campaign(campaign: Campaign, **kwargs) -> GroundResult:
    """Shorthand for ``GroundFitter(**kwargs).fit(campaign)``."""
    return GroundFitter(**kwargs).fit(campaign)
