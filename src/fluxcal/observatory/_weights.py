"""Time weights of the adjusted-matrix fit and the baseline outlier screen (private).

The weighting follows USGS geomag-algorithms' adjusted algorithm (``geomagio/adjusted``): each
reading gets the weight ``exp(-|t - t0| / memory)`` relative to the time ``t0`` a matrix is made for
(all ones when the memory is infinite); a causal fit gives the readings after ``t0`` weight 0.
Readings whose baselines lie too far from the weighted median of the readings in use (in units of
the weighted quartile distances) are then given weight 0, iterated until the set of kept readings
no longer changes. Written for fluxcal from that description; no code is shared.

Times are seconds (any common origin, e.g. POSIX seconds, UTC); weights are dimensionless.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["baseline_screen", "memory_weights", "quartile_screen", "weighted_quantile"]


def memory_weights(times_s: np.ndarray, at_s: float, memory_s: float, acausal: bool) -> np.ndarray:
    """Exponential-memory weights of readings about the time a matrix is made for.

    Parameters
    ----------
    times_s : ndarray, shape (N,), s
        Reading times.
    at_s : float, s
        The time of the matrix (same origin as ``times_s``).
    memory_s : float, s
        The e-folding time of the weights; ``math.inf`` gives every reading weight 1.
    acausal : bool
        False: readings after ``at_s`` get weight 0 (a causal, real-time fit); True: they are
        weighted by their distance in time like the earlier ones.

    Returns
    -------
    ndarray, shape (N,)
        Weights in [0, 1].
    """
    t = np.asarray(times_s, dtype=float)
    if math.isinf(memory_s):
        w = np.ones_like(t)
    else:
        w = np.exp(-np.abs(t - at_s) / memory_s)
    if not acausal:
        w = np.where(t > at_s, 0.0, w)
    return w


def weighted_quantile(values: np.ndarray, weights: np.ndarray, q: float) -> float:
    """The weighted quantile ``q`` of ``values``, linear between the weights' mid-points.

    Each sorted value sits at the cumulative weight up to its middle, divided by the total weight;
    the quantile is interpolated linearly there (clamped to the smallest and largest value).

    Parameters
    ----------
    values, weights : ndarray, shape (M,)
        Values and their non-negative weights (total > 0).
    q : float
        Quantile in [0, 1].
    """
    order = np.argsort(values, kind="stable")
    v = np.asarray(values, dtype=float)[order]
    w = np.asarray(weights, dtype=float)[order]
    cum = np.cumsum(w)
    position = (cum - 0.5 * w) / cum[-1]
    return float(np.interp(q, position, v))


def quartile_screen(series: np.ndarray, weights: np.ndarray, threshold: float = 3.0) -> np.ndarray:
    """Readings of one series within ``threshold`` weighted quartile distances of its weighted median.

    A value is kept when it lies no more than ``threshold * (median - q25)`` below the median and no
    more than ``threshold * (q75 - median)`` above it, the quantiles taken over the readings still
    kept; repeated until the kept set no longer changes. Readings of weight 0 are never kept.

    Parameters
    ----------
    series : ndarray, shape (N,)
        One baseline series (nT, or degrees for D).
    weights : ndarray, shape (N,)
        The readings' weights.
    threshold : float
        The multiple of the quartile distance.

    Returns
    -------
    ndarray of bool, shape (N,)
    """
    x = np.asarray(series, dtype=float)
    keep = np.asarray(weights, dtype=float) > 0
    if keep.size <= 1:
        return keep
    w = np.asarray(weights, dtype=float)
    while keep.any():
        q25, q50, q75 = (weighted_quantile(x[keep], w[keep], q) for q in (0.25, 0.5, 0.75))
        new = keep & (x >= q50 - threshold * (q50 - q25)) & (x <= q50 + threshold * (q75 - q50))
        if (new == keep).all():
            break
        keep = new
    return keep


def baseline_screen(baselines: np.ndarray, weights: np.ndarray, threshold: float = 3.0) -> np.ndarray:
    """Weights with the readings removed whose H, D or Z baseline fails :func:`quartile_screen`.

    Parameters
    ----------
    baselines : ndarray, shape (N, 3)
        H (nT), D (degrees) and Z (nT) baselines of the readings.
    weights : ndarray, shape (N,)
        Weights before the screen.
    threshold : float
        See :func:`quartile_screen`.

    Returns
    -------
    ndarray, shape (N,)
        ``weights`` with the screened-out readings set to 0.
    """
    b = np.asarray(baselines, dtype=float)
    keep = np.ones(b.shape[0], dtype=bool)
    for k in range(3):
        keep &= quartile_screen(b[:, k], weights, threshold)
    return np.where(keep, weights, 0.0)
