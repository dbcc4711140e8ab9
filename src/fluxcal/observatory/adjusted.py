"""Adjusted-data matrices of an observatory: the affine map from variometer HEZ to geographic XYZ.

An observatory's variometer records H (magnetic north-ish), E (east) and Z (down) ordinates in nT;
the DI-flux readings give absolute X (geographic north), Y (east) and Z (down) at the reading times.
The *adjusted matrix* ``M`` (4x4, row-major) maps one to the other::

    [X, Y, Z, 1] = M @ [H, E, Z, 1]        (nT; the last row of M is [0, 0, 0, 1])

and adjusted F is the variometer's F plus the pier correction. USGS geomag-algorithms fits ``M``
over the readings of an interval with a chain of *transforms* (families of affine maps, see
:data:`TRANSFORMS`), each weighted in time by an exponential *memory* about the time the matrix is
made for (causal: later readings weight 0), after a screen of the readings' baselines; the
matrices of the chain compose right to left (each stage fits the output of the previous one).
:func:`fit_adjusted` does the same (USGS's default: ``rotation-translation-xy`` with a 100-day
memory, then ``translate-origins`` with a 10-day memory, one matrix per week) and reproduces USGS's
matrices; beyond USGS it reports:

* the **covariance** of the 12 affine parameters ``M11 .. M34`` (row, column; ``M14``, ``M24``,
  ``M34`` are the X, Y, Z translations in nT, the others dimensionless). The absolutes are taken
  to carry independent noise of one variance per axis (X, Y, Z), estimated from the weighted
  residuals of the fit with the degrees of freedom the estimator uses (the trace of its smoother
  matrix); the covariance is the estimator's Jacobian with respect to the absolutes propagated
  from that noise (exact for the least-squares transforms, to first order for the rotations);
* the **undetermined combinations**: the eigen-directions of that covariance, with the matrix
  elements scaled by the mean field magnitude F0 so that every direction's 1-sigma is in nT of
  field at F0; a direction whose 1-sigma exceeds the tolerance is named (a rotation about an axis
  with the translation that keeps the mean reading fixed, a scale of an ordinate, a translation),
  with its loadings. For one weighted least-squares stage these are the right singular vectors of
  the whitened weighted design and the 1-sigma its inverse singular values;
* a **block-spread check** (:func:`block_spread`): the readings cut into consecutive blocks, one
  matrix per block, the scatter of the blocks' parameters compared with their reported 1-sigma.

Readings: the ordinates used are USGS's reconstruction from each reading's absolutes and baselines
(``e = H_abs * radians(D_abs - D_base)``, ``h = sqrt((H_abs - H_base)**2 - e**2)``,
``z = Z_abs - Z_base``), at the time of the H absolute's end; readings whose D, H or Z absolute is
not valid are left out. A reading whose H absolute is exactly 0 marks an instrument change: a matrix
uses only the readings between the changes around its time, and its validity stops at them.
Times are UTC; the schedule's times are seconds since 1970-01-01T00:00:00Z.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

import numpy as np

from fluxcal.errors import IdentifiabilityError, InputError
from fluxcal.observatory._transforms import TRANSFORMS, Transform, apply_affine, transform
from fluxcal.observatory._weights import baseline_screen, memory_weights
from fluxcal.observatory.readings import Reading

__all__ = [
    "DAY_S",
    "DEFAULT_STAGES",
    "PARAMETER_NAMES",
    "TRANSFORMS",
    "AdjustedFit",
    "AdjustedInputs",
    "AdjustedMatrix",
    "BlockSpread",
    "Combination",
    "Stage",
    "block_spread",
    "fit_adjusted",
    "fit_to_dict",
    "inputs_from_readings",
    "transform_by_name",
]

#: Seconds per day.
DAY_S = 86400.0
#: The 12 affine parameters, row-major (``Mrc``: row r, column c of the 4x4 matrix).
PARAMETER_NAMES = tuple(f"M{r}{c}" for r in (1, 2, 3) for c in (1, 2, 3, 4))
_AXES = ("X", "Y", "Z")
_ORDINATES = ("H", "E", "Z")
#: Finite-difference step of the Jacobian with respect to the absolutes, nT (the least-squares
#: transforms are linear in the absolutes, so any step is exact; for the rotations the second-order
#: error at this step is below 1e-12 of the estimate).
_STEP_NT = 1e-2


@dataclass(frozen=True)
class Stage:
    """One transform of the chain and its time weighting.

    Attributes
    ----------
    transform : str
        A name of :data:`TRANSFORMS` (or USGS's class name).
    memory_s : float, s
        e-folding time of the weights; ``math.inf`` weights every reading equally.
    """

    transform: str
    memory_s: float = math.inf


#: USGS's default chain: a rotation about Z with translations (100-day memory), then a translation
#: (10-day memory).
DEFAULT_STAGES = (Stage("rotation-translation-xy", 100 * DAY_S), Stage("translate-origins", 10 * DAY_S))


@dataclass(frozen=True)
class AdjustedInputs:
    """What the fit uses of the readings (one row per valid reading, in file order).

    Attributes
    ----------
    times_s : ndarray, shape (N,), s
        Reading times (end of the H absolute), seconds since 1970-01-01T00:00:00Z.
    ordinates : ndarray, shape (N, 3), nT
        Variometer H, E, Z at the reading times.
    absolutes : ndarray, shape (N, 3), nT
        Geographic X, Y, Z from the D, H, Z absolutes (X = H cos D, Y = H sin D).
    baselines : ndarray, shape (N, 3)
        H baseline (nT), D baseline (degrees), Z baseline (nT) — screened for outliers.
    pier_correction : ndarray, shape (N,), nT
    reading_index : ndarray of int, shape (N,)
        The reading's position in its file.
    changes_s : tuple of float
        Times of instrument changes (readings whose H absolute is 0), s.
    source : str
        The file the readings come from.
    skipped : int
        Readings left out (not valid, or without absolutes).
    """

    times_s: np.ndarray
    ordinates: np.ndarray
    absolutes: np.ndarray
    baselines: np.ndarray
    pier_correction: np.ndarray
    reading_index: np.ndarray
    changes_s: tuple[float, ...] = ()
    source: str = ""
    skipped: int = 0
    station: str | None = None

    @property
    def count(self) -> int:
        """The number of valid readings."""
        return int(self.times_s.size)

    def subset(self, keep: np.ndarray) -> AdjustedInputs:
        """The inputs of the readings selected by the boolean or index array ``keep``."""
        return AdjustedInputs(self.times_s[keep], self.ordinates[keep], self.absolutes[keep],
                              self.baselines[keep], self.pier_correction[keep], self.reading_index[keep],
                              self.changes_s, self.source, self.skipped, self.station)


def _posix(t: datetime) -> float:
    return t.astimezone(UTC).timestamp()


def inputs_from_readings(readings: Sequence[Reading], source: str = "READINGS") -> AdjustedInputs:
    """The fit's inputs from readings with absolutes (USGS's reading JSON or ``observatory absolutes``).

    Parameters
    ----------
    readings : sequence of Reading
        Readings as :func:`fluxcal.observatory.readings.read_readings` returns them.
    source : str
        The file name, for messages.

    Returns
    -------
    AdjustedInputs

    Raises
    ------
    InputError
        A valid reading without a D, H or Z absolute, baseline or time, or one whose baselines give an
        impossible ordinate; or no valid reading at all.
    """
    rows, changes, skipped = [], [], 0
    for r in readings:
        abs_ = {e: r.absolute(e) for e in ("D", "H", "Z")}
        if any(a is None for a in abs_.values()):
            if r.is_blank or not r.absolutes:
                skipped += 1
                continue
            missing = [e for e, a in abs_.items() if a is None]
            raise InputError(source, f"reading {r.index}, absolutes", "a D, an H and a Z absolute",
                             f"none for {', '.join(missing)}", "reduce the readings with 'fluxcal observatory "
                             "absolutes' first")
        if not all(a.valid for a in abs_.values()):
            skipped += 1
            continue
        h, d, z = abs_["H"], abs_["D"], abs_["Z"]
        for e, a in abs_.items():
            if a.absolute is None or a.baseline is None:
                raise InputError(source, f"reading {r.index}, absolutes ({e})", "an absolute and a baseline",
                                 "null", "reduce the readings with 'fluxcal observatory absolutes' first")
        if h.endtime is None:
            raise InputError(source, f"reading {r.index}, absolutes (H).endtime", "the time of the H absolute",
                             "null")
        if h.absolute == 0.0:
            changes.append(_posix(h.endtime))
            continue
        # USGS's reconstruction takes its own D baseline (D - atan2(e, h + H_b)): fluxcal's files
        # carry it as baseline_usgs beside the contract's, USGS's files as baseline
        d_base = d.baseline if d.baseline_usgs is None else d.baseline_usgs
        d_ord = math.radians(d.absolute - d_base)
        e_ord = h.absolute * d_ord
        h_var = h.absolute - h.baseline
        if h_var * h_var < e_ord * e_ord:
            raise InputError(source, f"reading {r.index}, absolutes (H).baseline",
                             "a baseline that leaves a horizontal ordinate larger than the east ordinate",
                             h.baseline)
        rows.append((_posix(h.endtime), math.sqrt(h_var * h_var - e_ord * e_ord), e_ord, z.absolute - z.baseline,
                     h.absolute * math.cos(math.radians(d.absolute)), h.absolute * math.sin(math.radians(d.absolute)),
                     z.absolute, h.baseline, d_base, z.baseline, r.pier_correction, r.index))
    if not rows:
        raise InputError(source, None, "at least one valid reading with D, H and Z absolutes",
                         f"none of {len(readings)} reading(s)", "reduce the readings with 'fluxcal observatory "
                         "absolutes', or mark them valid")
    a = np.array(rows, dtype=float)
    stations = {str(r.metadata.get("station")) for r in readings if r.metadata.get("station")}
    return AdjustedInputs(times_s=a[:, 0], ordinates=a[:, 1:4], absolutes=a[:, 4:7], baselines=a[:, 7:10],
                          pier_correction=a[:, 10], reading_index=a[:, 11].astype(int),
                          changes_s=tuple(sorted(changes)), source=source, skipped=skipped,
                          station=stations.pop() if len(stations) == 1 else None)


# ------------------------------------------------------------------------------------------ results


@dataclass(frozen=True)
class Combination:
    """A combination of the affine parameters the readings hardly determine.

    Attributes
    ----------
    name : str
        The nearest named mode (e.g. ``"rotation about Z with the translation that keeps the mean
        reading"``), or ``"mixed"``.
    match : float
        |cosine| between the combination and that mode (in the F0-scaled parameter space).
    sigma_nT : float, nT
        1-sigma of the combination as field at F0 (matrix elements times F0, translations in nT).
    loadings : dict
        The unit vector by parameter name (scaled space), the largest first (|loading| >= 0.05).
    """

    name: str
    match: float
    sigma_nT: float
    loadings: dict[str, float]


@dataclass(frozen=True)
class AdjustedMatrix:
    """One adjusted matrix of a schedule, with its uncertainty.

    Attributes
    ----------
    time_s : float, s
        The time the weights are centred on (seconds since 1970-01-01T00:00:00Z).
    starttime_s, endtime_s : float, s
        The interval the matrix is for: ``[time, time + update interval)``, clipped at the end of the
        schedule and at instrument changes.
    matrix : ndarray, shape (4, 4) or None
        HEZ+1 -> XYZ+1 (nT); None when the readings of non-zero weight cannot determine it.
    pier_correction : float or None, nT
        The readings' pier corrections averaged with the last stage's weights (added to F).
    covariance : ndarray, shape (12, 12) or None
        Of :data:`PARAMETER_NAMES` (translations nT, matrix elements dimensionless).
    residual_sigma_nT : ndarray, shape (3,) or None
        The estimated noise of the X, Y, Z absolutes about the fit, nT.
    residual_rms_nT : ndarray, shape (3,) or None
        Weighted rms residual of X, Y, Z (last stage's weights), nT.
    readings_used : int
        Readings of non-zero weight in the last stage.
    effective_readings : float
        ``(sum w)^2 / sum w^2`` of the last stage.
    field_nT : float
        F0, the weighted mean |absolute| the scaled combinations use.
    mean_ordinate_nT : ndarray, shape (3,) or None
        The weighted mean H, E, Z ordinate of the readings (last stage's weights), nT.
    adjusted_sigma_nT : ndarray, shape (3,) or None
        1-sigma of the adjusted X, Y, Z the matrix gives at that mean ordinate, nT: what the readings
        determine of adjusted data near their own field (far smaller than the parameters' sigmas, whose
        correlations cancel there).
    undetermined : tuple of Combination
    fixed : tuple of str
        Parameters the transforms hold (no readings can move them).
    status : str
        ``"ok"``, or why there is no matrix or no covariance.
    """

    time_s: float
    starttime_s: float
    endtime_s: float
    matrix: np.ndarray | None
    pier_correction: float | None
    covariance: np.ndarray | None = None
    residual_sigma_nT: np.ndarray | None = None
    residual_rms_nT: np.ndarray | None = None
    readings_used: int = 0
    effective_readings: float = 0.0
    field_nT: float = 0.0
    undetermined: tuple[Combination, ...] = ()
    fixed: tuple[str, ...] = ()
    status: str = "ok"
    mean_ordinate_nT: np.ndarray | None = None
    adjusted_sigma_nT: np.ndarray | None = None

    @property
    def sigma(self) -> dict[str, float]:
        """1-sigma of each affine parameter by name (empty without a covariance)."""
        if self.covariance is None:
            return {}
        return dict(zip(PARAMETER_NAMES, np.sqrt(np.clip(np.diag(self.covariance), 0, None)).tolist(),
                        strict=True))

    def covariance_of(self, a: str, b: str) -> float:
        """Covariance of two parameters by name (e.g. ``covariance_of("M14", "M11")``)."""
        if self.covariance is None:
            raise KeyError("no covariance")
        return float(self.covariance[PARAMETER_NAMES.index(a), PARAMETER_NAMES.index(b)])


@dataclass(frozen=True)
class AdjustedFit:
    """The matrices of a schedule and how they were made.

    Attributes
    ----------
    matrices : tuple of AdjustedMatrix
        One per update interval, in time order.
    stages : tuple of Stage
    acausal : bool
    update_interval_s : float or None
        None: one matrix for the whole interval.
    start_s, end_s : float, s
    tolerance_nT : float
        The 1-sigma (nT at F0) above which a combination is reported undetermined.
    readings : int
        Valid readings in the input.
    skipped : int
        Readings left out.
    source : str
    station : str or None
    """

    matrices: tuple[AdjustedMatrix, ...]
    stages: tuple[Stage, ...]
    acausal: bool
    update_interval_s: float | None
    start_s: float
    end_s: float
    tolerance_nT: float
    readings: int
    skipped: int = 0
    source: str = ""
    station: str | None = None
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def latest(self) -> AdjustedMatrix | None:
        """The last matrix of the schedule that could be determined."""
        good = [m for m in self.matrices if m.matrix is not None]
        return good[-1] if good else None

    def to_dict(self, version: str, instrument: str | None = None,
                spread: BlockSpread | None = None) -> dict[str, Any]:
        """ADJUSTED.json as a dict (see :func:`fit_to_dict`)."""
        return fit_to_dict(self, version, instrument, spread)


# ------------------------------------------------------------------------------------------ fitting


def transform_by_name(name: str) -> Transform:
    """The transform of a fluxcal name or of USGS's class name (case-insensitive; see :data:`TRANSFORMS`).

    Raises
    ------
    InputError
        An unknown name (``--transform``).
    """
    try:
        return transform(name)
    except KeyError:
        raise InputError("--transform", None, "a transform among " + ", ".join(TRANSFORMS) + " (or USGS's class "
                         "name)", repr(name)) from None


def _resolve(stages: Sequence[Stage]) -> list[Transform]:
    out = []
    for s in stages:
        out.append(transform_by_name(s.transform))
        if not (s.memory_s > 0):
            raise InputError("--memory", None, "a positive number of days or 'inf'", s.memory_s)
    if not out:
        raise InputError("--transform", None, "at least one transform", "none")
    return out


def _chain(transforms: Sequence[Transform], weights: Sequence[np.ndarray], ordinates: np.ndarray,
           absolutes: np.ndarray) -> np.ndarray:
    """Compose the stages (each fits the previous stage's output): the (..., 4, 4) composed matrix.

    ``absolutes`` may carry leading batch axes (..., N, 3); ``ordinates`` is (N, 3).
    """
    composed = np.eye(4)
    inputs = ordinates
    for t, w in zip(transforms, weights, strict=True):
        m = np.asarray(t.estimate(inputs, absolutes, w), dtype=float)
        inputs = apply_affine(m, inputs)
        composed = m @ composed
    return composed


def _stage_weights(inputs: AdjustedInputs, stages: Sequence[Stage], at_s: float, acausal: bool,
                   threshold: float) -> list[np.ndarray]:
    return [baseline_screen(inputs.baselines, memory_weights(inputs.times_s, at_s, s.memory_s, acausal), threshold)
            for s in stages]


def _affine_design(ordinates: np.ndarray) -> np.ndarray:
    """(3N, 12): fitted X, Y, Z of every reading (reading-major) as a linear map of the 12 parameters."""
    n = ordinates.shape[0]
    aug = np.hstack([ordinates, np.ones((n, 1))])
    design = np.zeros((n, 3, 12))
    for r in range(3):
        design[:, r, 4 * r:4 * r + 4] = aug
    return design.reshape(3 * n, 12)


def _jacobian(transforms: Sequence[Transform], weights: Sequence[np.ndarray], ordinates: np.ndarray,
              absolutes: np.ndarray, active: np.ndarray) -> np.ndarray:
    """d(12 parameters)/d(absolutes of the active readings), shape (12, 3 * active.sum()): central
    differences, every perturbation in one batch (reading-major, X, Y, Z of each reading)."""
    idx = np.flatnonzero(active)
    k = 3 * idx.size
    batch = np.broadcast_to(absolutes, (2 * k, *absolutes.shape)).copy()
    rows, comps = np.repeat(idx, 3), np.tile(np.arange(3), idx.size)
    batch[np.arange(k), rows, comps] += _STEP_NT
    batch[k + np.arange(k), rows, comps] -= _STEP_NT
    m = _chain(transforms, weights, ordinates, batch)[:, :3, :].reshape(2 * k, 12)
    return ((m[:k] - m[k:]) / (2 * _STEP_NT)).T


def _modes(matrix: np.ndarray, mean_ordinate: np.ndarray, mean_field: np.ndarray) -> dict[str, np.ndarray]:
    """Named directions of the 12 parameters (unscaled), at the fitted matrix."""
    m = matrix[:3, :]
    aug = np.append(mean_ordinate, 1.0)

    def keep_mean(dm: np.ndarray) -> np.ndarray:
        dm = dm.copy()
        dm[:, 3] -= dm @ aug          # the translation that leaves M @ [mean ordinate, 1] unchanged
        return dm.ravel()

    def cross(u: np.ndarray) -> np.ndarray:
        u = u / np.linalg.norm(u)
        return np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])

    out: dict[str, np.ndarray] = {}
    for k, ax in enumerate(_AXES):
        e = np.zeros((3, 4))
        e[k, 3] = 1.0
        out[f"translation in {ax}"] = e.ravel()
    horizontal = np.array([mean_field[0], mean_field[1], 0.0])
    axes = {"X": np.eye(3)[0], "Y": np.eye(3)[1], "Z": np.eye(3)[2], "the mean field direction": mean_field}
    if np.linalg.norm(horizontal) > 0:
        axes["the mean horizontal field direction"] = horizontal
    for name, u in axes.items():
        if np.linalg.norm(u) > 0:
            out[f"rotation about {name} with the translation that keeps the mean reading"] = keep_mean(cross(u) @ m)
    for k, o in enumerate(_ORDINATES):
        dm = np.zeros((3, 4))
        dm[:, k] = m[:, k]
        out[f"scale of the {o} ordinate with the translation that keeps the mean reading"] = keep_mean(dm)
    dm = m.copy()
    dm[:, 3] = 0.0
    out["overall scale with the translation that keeps the mean reading"] = keep_mean(dm)
    return out


def _keep_mean_part(v: np.ndarray, scale: np.ndarray, mean_ordinate: np.ndarray) -> float:
    """|cosine| between a scaled direction and its projection on the directions that leave the mean reading's
    adjusted field unchanged (a change of the 3x3 part with the translation that compensates it)."""
    dm = (v / scale).reshape(3, 4)
    dm[:, 3] = -dm[:, :3] @ mean_ordinate
    u = dm.ravel() * scale
    n = np.linalg.norm(u)
    return abs(float(u @ v)) / n if n > 0 else 0.0


def _combinations(cov: np.ndarray, scale: np.ndarray, modes: dict[str, np.ndarray], tolerance_nT: float,
                  mean_ordinate: np.ndarray) -> tuple[Combination, ...]:
    scaled = cov * np.outer(scale, scale)
    vals, vecs = np.linalg.eigh((scaled + scaled.T) / 2)
    named = {k: v * scale / np.linalg.norm(v * scale) for k, v in modes.items() if np.linalg.norm(v * scale) > 0}
    out = []
    for lam, v in sorted(zip(vals, vecs.T, strict=True), key=lambda p: -p[0]):
        sig = math.sqrt(max(lam, 0.0))
        if not sig > tolerance_nT:
            break
        best, cos = "mixed", 0.0
        for k, u in named.items():
            c = abs(float(u @ v))
            if c > cos:
                best, cos = k, c
        sign = 1.0 if v[np.argmax(np.abs(v))] >= 0 else -1.0
        order = np.argsort(-np.abs(v))
        loads = {PARAMETER_NAMES[i]: round(float(sign * v[i]), 4) for i in order if abs(v[i]) >= 0.05}
        if cos < 0.9:
            elements = [n for n in loads if not n.endswith("4")][:4]
            keep = _keep_mean_part(v, scale, mean_ordinate)
            if keep >= 0.9 and elements:
                best, cos = (f"a combination of {', '.join(elements)} with the translation that keeps the mean "
                             "reading"), keep
            else:
                best = "mixed"
        out.append(Combination(best, round(cos, 4), sig, loads))
    return tuple(out)


def _one_matrix(inputs: AdjustedInputs, transforms: Sequence[Transform], stages: Sequence[Stage], at_s: float,
                interval: tuple[float, float], acausal: bool, threshold: float, tolerance_nT: float,
                uncertainty: bool = True) -> AdjustedMatrix:
    weights = _stage_weights(inputs, stages, at_s, acausal, threshold)
    last = weights[-1]
    for t, w in zip(transforms, weights, strict=True):
        n = int(np.count_nonzero(w))
        if n < t.min_readings:
            return AdjustedMatrix(at_s, *interval, None, None,
                                  status=f"no matrix: {n} reading(s) of non-zero weight for {t.name}, which needs "
                                         f"{t.min_readings}")
    try:
        matrix = _chain(transforms, weights, inputs.ordinates, inputs.absolutes)
    except IdentifiabilityError as exc:
        return AdjustedMatrix(at_s, *interval, None, None, status=f"no matrix: {exc}")
    pier = float(np.average(inputs.pier_correction, weights=last))
    used = int(np.count_nonzero(last))
    n_eff = float(last.sum() ** 2 / (last ** 2).sum())
    fitted = apply_affine(matrix, inputs.ordinates)
    resid = inputs.absolutes - fitted
    rms = np.sqrt((last[:, None] * resid ** 2).sum(axis=0) / last.sum())
    f0 = float(np.average(np.linalg.norm(inputs.absolutes, axis=1), weights=last))
    base = AdjustedMatrix(at_s, *interval, matrix, pier, residual_rms_nT=rms, readings_used=used,
                          effective_readings=n_eff, field_nT=f0)
    if not uncertainty:
        return base
    active = np.zeros(inputs.count, dtype=bool)
    for w in weights:
        active |= w > 0
    jac = _jacobian(transforms, weights, inputs.ordinates, inputs.absolutes, active)
    fixed = tuple(PARAMETER_NAMES[i] for i in range(12) if not np.any(np.abs(jac[i]) > 1e-12))
    # residual noise per axis: E[sum_i w_i r_ic^2] = sum_c' sigma_c'^2 T[c, c'] with r = (I - S) a
    design = _affine_design(inputs.ordinates[active])
    smoother = design @ jac                                   # d fitted / d absolutes (active readings)
    resid_map = np.eye(smoother.shape[0]) - smoother
    wa = np.repeat(last[active], 3)
    comp = np.tile(np.arange(3), int(active.sum()))
    sq = wa[:, None] * resid_map ** 2
    t = np.array([[sq[comp == c][:, comp == k].sum() for k in range(3)] for c in range(3)])
    e = np.array([(last[active] * resid[active, c] ** 2).sum() for c in range(3)])
    try:
        var = np.linalg.solve(t, e)
    except np.linalg.LinAlgError:
        var = None
    if var is None or not np.all(np.isfinite(var)) or np.any(np.diag(t) <= 1e-9 * np.maximum(wa.sum(), 1)):
        return _replace(base, fixed=fixed, status="no covariance: the readings leave no residual degrees of "
                                                  "freedom to estimate the noise")
    var = np.clip(var, 0.0, None)
    noise = np.tile(var, int(active.sum()))
    cov = (jac * noise) @ jac.T
    aug_mean = np.average(inputs.ordinates, axis=0, weights=last)
    mean_field = np.average(inputs.absolutes, axis=0, weights=last)
    scale = np.array([f0 if (i % 4) < 3 else 1.0 for i in range(12)])
    combos = _combinations(cov, scale, _modes(matrix, aug_mean, mean_field), tolerance_nT, aug_mean)
    at_mean = _affine_design(aug_mean[None, :])
    adj = np.sqrt(np.clip(np.diag(at_mean @ cov @ at_mean.T), 0.0, None))
    return _replace(base, covariance=cov, residual_sigma_nT=np.sqrt(var), fixed=fixed, undetermined=combos,
                    mean_ordinate_nT=aug_mean, adjusted_sigma_nT=adj)


def _replace(m: AdjustedMatrix, **kw: Any) -> AdjustedMatrix:
    from dataclasses import replace

    return replace(m, **kw)


def _segment(inputs: AdjustedInputs, at_s: float) -> tuple[np.ndarray, float, float]:
    """Readings between the instrument changes around ``at_s``, and those changes (-inf/inf if none)."""
    before = [c for c in inputs.changes_s if c <= at_s]
    after = [c for c in inputs.changes_s if c > at_s]
    lo = max(before) if before else -math.inf
    hi = min(after) if after else math.inf
    return (inputs.times_s > lo) & (inputs.times_s < hi), lo, hi


def fit_adjusted(inputs: AdjustedInputs, stages: Sequence[Stage] = DEFAULT_STAGES, *, start_s: float,
                 end_s: float, update_interval_s: float | None = 7 * DAY_S, acausal: bool = False,
                 threshold: float = 3.0, tolerance_nT: float = 1.0, uncertainty: bool = True) -> AdjustedFit:
    """Adjusted matrices from ``start_s`` to ``end_s``, one per update interval (USGS's Affine schedule).

    The matrices are made at ``start, start + interval, ...`` while before ``end``; each from the
    readings weighted about its time (see :mod:`fluxcal.observatory._weights`), the stages composed
    right to left.

    Parameters
    ----------
    inputs : AdjustedInputs
    stages : sequence of Stage
        The chain (default USGS's: rotation-translation-xy over 100 days, then translate-origins over 10).
    start_s, end_s : float, s
        The schedule (seconds since 1970-01-01T00:00:00Z), ``start_s < end_s``.
    update_interval_s : float or None, s
        Time between matrices; None: one matrix at ``start_s`` for the whole interval.
    acausal : bool
        Use readings after each matrix's time too (default False: causal, as in real time).
    threshold : float
        The baseline screen's multiple of the quartile distance (USGS: 3).
    tolerance_nT : float, nT
        Combinations with a 1-sigma above this (as field at F0) are reported undetermined.
    uncertainty : bool
        False: matrices only (no covariance), as USGS computes them.

    Returns
    -------
    AdjustedFit

    Raises
    ------
    InputError
        An unknown transform, a non-positive memory or interval, ``start_s >= end_s``, or no matrix of the
        schedule determined.
    """
    transforms = _resolve(stages)
    if not (math.isfinite(start_s) and math.isfinite(end_s) and start_s < end_s):
        raise InputError("--start/--end", None, "a start before the end", f"{_iso(start_s)} .. {_iso(end_s)}")
    if update_interval_s is not None and not (update_interval_s > 0 and math.isfinite(update_interval_s)):
        raise InputError("--update-interval", None, "a positive number of days", update_interval_s)
    step = update_interval_s if update_interval_s is not None else end_s - start_s
    out = []
    k = 0
    while start_s + k * step < end_s:
        at = start_s + k * step
        seg, lo, hi = _segment(inputs, at)
        interval = (max(at, lo), min(at + step, end_s, hi))
        sub = inputs.subset(seg)
        if sub.count == 0:
            out.append(AdjustedMatrix(at, *interval, None, None, status="no matrix: no readings in this segment"))
        else:
            out.append(_one_matrix(sub, transforms, stages, at, interval, acausal, threshold, tolerance_nT,
                                   uncertainty))
        k += 1
    if not any(m.matrix is not None for m in out):
        raise InputError(inputs.source, None, "readings that determine at least one matrix of the schedule",
                         out[0].status, "widen --start/--end, use --acausal or a longer --memory")
    return AdjustedFit(tuple(out), tuple(stages), acausal, update_interval_s, start_s, end_s, tolerance_nT,
                       inputs.count, inputs.skipped, inputs.source, inputs.station)


# ------------------------------------------------------------------------------------------ block spread


@dataclass(frozen=True)
class BlockSpread:
    """The scatter of per-block matrices against their reported 1-sigma.

    Attributes
    ----------
    blocks : int
        Number of consecutive blocks of readings.
    readings_per_block : tuple of int
    ratio : dict
        Per free parameter: ``sqrt(chi2 / (blocks - 1))`` of the block estimates about their
        inverse-variance weighted mean (1 when the sigma is honest and the map constant in time).
    pooled_ratio : float
        ``sqrt`` of the mean ``chi2 / (blocks - 1)`` over the free parameters.
    estimates : dict
        Per free parameter, the block estimates.
    sigmas : dict
        Per free parameter, the blocks' reported 1-sigma.
    """

    blocks: int
    readings_per_block: tuple[int, ...]
    ratio: dict[str, float]
    pooled_ratio: float
    estimates: dict[str, list[float]]
    sigmas: dict[str, list[float]]


def block_spread(inputs: AdjustedInputs, stages: Sequence[Stage] = DEFAULT_STAGES, blocks: int = 4,
                 threshold: float = 3.0) -> BlockSpread:
    """Fit one matrix per block of consecutive readings (every stage with infinite memory, acausal) and
    compare the blocks' scatter with their reported sigma.

    A ratio near 1 says the reported sigma describes the scatter between independent sets of readings;
    above 1, something the white-noise model leaves out (baseline drift, correlated DI errors) is there.

    Parameters
    ----------
    inputs : AdjustedInputs
    stages : sequence of Stage
        The transforms (their memories are replaced by infinity).
    blocks : int
        Number of blocks (>= 2), of equal size to within one reading, in time order.
    threshold : float
        The baseline screen's multiple of the quartile distance.

    Returns
    -------
    BlockSpread
    """
    if blocks < 2:
        raise InputError("--blocks", None, "an integer >= 2", blocks)
    order = np.argsort(inputs.times_s, kind="stable")
    parts = np.array_split(order, blocks)
    transforms = _resolve(stages)
    flat = [Stage(s.transform, math.inf) for s in stages]
    fits = []
    for idx in parts:
        sub = inputs.subset(np.sort(idx))
        t0 = float(sub.times_s.min())
        m = _one_matrix(sub, transforms, flat, t0, (t0, float(sub.times_s.max())), True, threshold, math.inf)
        if m.matrix is None or m.covariance is None:
            raise InputError(inputs.source, None, f"{blocks} blocks of readings that each determine a matrix",
                             m.status, "use fewer blocks")
        fits.append(m)
    free = [i for i in range(12) if all(f.covariance[i, i] > 0 for f in fits)]
    ratio, est, sig, chis = {}, {}, {}, []
    for i in free:
        v = np.array([f.matrix[i // 4, i % 4] for f in fits])
        s = np.array([math.sqrt(f.covariance[i, i]) for f in fits])
        mean = np.sum(v / s ** 2) / np.sum(1 / s ** 2)
        chi = float(np.sum(((v - mean) / s) ** 2) / (blocks - 1))
        name = PARAMETER_NAMES[i]
        ratio[name], est[name], sig[name] = math.sqrt(chi), v.tolist(), s.tolist()
        chis.append(chi)
    pooled = math.sqrt(float(np.mean(chis))) if chis else math.nan
    return BlockSpread(blocks, tuple(len(p) for p in parts), ratio, pooled, est, sig)


# ------------------------------------------------------------------------------------------ document


def _iso(t: float | None) -> str | None:
    if t is None or not math.isfinite(t):
        return None
    return datetime.fromtimestamp(t, UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _matrix_dict(m: AdjustedMatrix) -> dict[str, Any]:
    d: dict[str, Any] = {
        "time": _iso(m.time_s), "starttime": _iso(m.starttime_s), "endtime": _iso(m.endtime_s),
        "matrix": None if m.matrix is None else m.matrix.tolist(),
        "pier_correction": m.pier_correction, "status": m.status,
    }
    if m.matrix is None:
        return d
    d.update({
        "sigma": m.sigma or None,
        "covariance": None if m.covariance is None else m.covariance.tolist(),
        "residual_sigma_nT": None if m.residual_sigma_nT is None else dict(zip(_AXES, m.residual_sigma_nT.tolist(),
                                                                                strict=True)),
        "residual_rms_nT": None if m.residual_rms_nT is None else dict(zip(_AXES, m.residual_rms_nT.tolist(),
                                                                            strict=True)),
        "readings_used": m.readings_used, "effective_readings": m.effective_readings, "field_nT": m.field_nT,
        "mean_ordinate_nT": None if m.mean_ordinate_nT is None else dict(zip(_ORDINATES, m.mean_ordinate_nT.tolist(),
                                                                              strict=True)),
        "adjusted_sigma_nT": None if m.adjusted_sigma_nT is None else dict(zip(_AXES, m.adjusted_sigma_nT.tolist(),
                                                                                strict=True)),
        "undetermined": [{"combination": c.name, "match": c.match, "sigma_nT": c.sigma_nT, "loadings": c.loadings}
                         for c in m.undetermined],
        "fixed": list(m.fixed),
    })
    return d


def fit_to_dict(fit: AdjustedFit, version: str, instrument: str | None = None,
                spread: BlockSpread | None = None) -> dict[str, Any]:
    """ADJUSTED.json: USGS's state keys (``matrix``, ``pier_correction``) of the newest determined matrix,
    fluxcal's keys, and the whole ``schedule`` when the fit made more than one matrix.

    Parameters
    ----------
    fit : AdjustedFit
    version : str
        fluxcal's version.
    instrument : str, optional
        The variometer or observatory (default: the readings' station).
    spread : BlockSpread, optional
        A block-spread check to record.
    """
    latest = fit.latest
    if latest is None:
        raise ValueError("an AdjustedFit without any determined matrix (fit_adjusted refuses those)")
    top = _matrix_dict(latest)
    doc: dict[str, Any] = {
        "kind": "observatory-adjusted",
        "fluxcal_version": version,
        "instrument": instrument or fit.station,
        "matrix": top["matrix"],
        "pier_correction": top["pier_correction"],
        "starttime": top["starttime"],
        "endtime": top["endtime"],
        "frame": "[X, Y, Z, 1] = matrix @ [H, E, Z, 1]; X geographic north, Y east, Z down; H, E, Z variometer "
                 "ordinates; nT; adjusted F = F + pier_correction",
        "transform": {
            "stages": [{"name": transform(s.transform).name, "usgs": transform(s.transform).usgs,
                        "memory_days": None if math.isinf(s.memory_s) else s.memory_s / DAY_S}
                       for s in fit.stages],
            "acausal": fit.acausal,
            "update_interval_days": None if fit.update_interval_s is None else fit.update_interval_s / DAY_S,
            "schedule_start": _iso(fit.start_s), "schedule_end": _iso(fit.end_s),
        },
        "parameters": list(PARAMETER_NAMES),
        "parameter_units": {n: ("nT" if n.endswith("4") else "1") for n in PARAMETER_NAMES},
        "covariance": top.get("covariance"),
        "sigma": top.get("sigma"),
        "residual_sigma_nT": top.get("residual_sigma_nT"),
        "mean_ordinate_nT": top.get("mean_ordinate_nT"),
        "adjusted_sigma_nT": top.get("adjusted_sigma_nT"),
        "undetermined": top.get("undetermined", []),
        "undetermined_tolerance_nT": fit.tolerance_nT,
        "fixed": top.get("fixed", []),
        "readings": {"file": fit.source, "valid": fit.readings, "skipped": fit.skipped,
                     "used": top.get("readings_used"), "effective": top.get("effective_readings")},
        "status": latest.status,
    }
    if len(fit.matrices) > 1:
        doc["schedule"] = [_matrix_dict(m) for m in fit.matrices]
    doc["sigma_method"] = "white (not checked)"
    if spread is not None:
        factor, threshold = sigma_inflation(spread)
        doc["block_spread"] = {"blocks": spread.blocks, "readings_per_block": list(spread.readings_per_block),
                               "ratio": spread.ratio, "pooled_ratio": spread.pooled_ratio,
                               "threshold_ratio": threshold}
        doc["sigma_method"] = "white"
        if factor > 1.0:
            doc["sigma_method"] = "block-spread"
            doc["sigma_inflation"] = factor
            for entry in [doc, *doc.get("schedule", [])]:
                _inflate(entry, factor)
    return doc


def sigma_inflation(spread: BlockSpread, level: float = 0.95) -> tuple[float, float]:
    """The factor the white-noise sigmas are multiplied by when the block spread says they are too small.

    The pooled ratio squared is a mean of chi^2/dof over the free parameters, each with ``blocks - 1``
    degrees of freedom; the parameters of one matrix are strongly correlated (|r| up to 0.99998 on BOU),
    so the pooled statistic is taken to have only ``blocks - 1`` independent degrees of freedom (the
    conservative choice: it raises the threshold).  Above the ``level`` quantile of chi^2/dof the sigmas
    are scaled by the pooled ratio (the scatter the blocks show), else left as they are.

    Returns
    -------
    factor : float
        1.0, or the pooled ratio when it exceeds the threshold.
    threshold : float
        The pooled ratio a white-noise fit exceeds with probability ``1 - level``.
    """
    from scipy.stats import chi2

    dof = spread.blocks - 1
    threshold = math.sqrt(float(chi2.ppf(level, dof)) / dof)
    ratio = spread.pooled_ratio
    return (ratio if math.isfinite(ratio) and ratio > threshold else 1.0), threshold


def _inflate(entry: dict[str, Any], factor: float) -> None:
    """Scale one matrix entry's sigmas by ``factor`` (its covariance by ``factor**2``) in place."""
    if entry.get("covariance") is not None:
        entry["covariance"] = (np.asarray(entry["covariance"]) * factor ** 2).tolist()
    if entry.get("sigma"):
        entry["sigma"] = {k: v * factor for k, v in entry["sigma"].items()}
    if entry.get("adjusted_sigma_nT"):
        entry["adjusted_sigma_nT"] = {k: v * factor for k, v in entry["adjusted_sigma_nT"].items()}
    for c in entry.get("undetermined") or []:
        c["sigma_nT"] = c["sigma_nT"] * factor
