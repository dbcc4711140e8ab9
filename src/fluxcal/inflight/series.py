"""The alignment as a time series: per-event estimates, validity intervals, smoothed trend, ALIGNMENT.json.

Validity: each event's alignment applies from the midpoint to the previous event to the
midpoint to the next; the first and last intervals extend by the same half-spacing before the
first and after the last event (a documented margin, so every bound is an ISO 8601 time that
the telemetry pipeline can parse; outside them it uses the nearest event and flags the
samples).  A single event is open-ended (``valid_from``/``valid_to`` null).  Times are the
events' mid-times (``utc`` column when present, else null; ``time_s`` always, as ``*_s`` keys).

Trend: a Gaussian-kernel, inverse-variance weighted local-linear smoother of each angle
over ``time_s`` (bandwidth default: twice the median event spacing), with its propagated
standard deviation plus the variation of the events about the trend beyond their own sigmas
(:func:`unresolved_variance`: a drift the kernel cannot follow, such as the mast's orbital
thermal cycle when the events are a quarter orbit apart; without it the trend's sigma was
noise propagation only and its pulls over 200 simulated days had rms 1.17 / 1.24 / 1.11).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from fluxcal.inflight.fit import AlignmentFit

__all__ = ["alignment_document", "default_bandwidth", "smooth_series", "unresolved_variance", "validity_intervals"]


def validity_intervals(t: NDArray[np.float64], margin: bool = True) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Midpoint validity intervals of sorted times ``t``.

    Each event is valid from the midpoint to the previous event to the midpoint to the next.
    The first and last intervals extend by the same half-spacing beyond their event (``margin``,
    the default; so every bound is a finite time), or are open (±inf) with ``margin=False`` or
    when there is a single event.
    """
    t = np.asarray(t, dtype=float)
    mid = 0.5 * (t[1:] + t[:-1])
    lo, hi = np.r_[-np.inf, mid], np.r_[mid, np.inf]
    if margin and t.size >= 2:
        lo[0] = t[0] - (mid[0] - t[0])
        hi[-1] = t[-1] + (t[-1] - mid[-1])
    return lo, hi


def default_bandwidth(t: NDArray[np.float64]) -> float:
    """Default trend bandwidth: twice the median spacing of the event times ``t`` (s)."""
    d = np.diff(np.sort(np.asarray(t, float)))
    return 2.0 * float(np.median(d[d > 0])) if np.any(d > 0) else 1.0


def smooth_series(t: NDArray[np.float64], y: NDArray[np.float64], sigma: NDArray[np.float64],
                  bandwidth_s: float | None = None, unresolved: bool = False
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverse-variance weighted Gaussian-kernel local-linear smoother.

    Parameters
    ----------
    t : ndarray, shape (E,), s
    y, sigma : ndarray, shape (E, ...)
        Values and their standard deviations.
    bandwidth_s : float, optional
        Kernel standard deviation (default twice the median spacing).
    unresolved : bool
        Add to ``trend_sigma`` the variation of the truth that the kernel cannot follow (see
        :func:`unresolved_variance`): the trend then stands for the value *at* each time, not for a
        smooth part of it.  False: noise propagation only.

    Returns
    -------
    trend, trend_sigma : ndarray, shape (E, ...)
        The smoothed values at ``t`` and their standard deviations (noise propagation, plus the
        unresolved variation with ``unresolved``).
    """
    trend, tsig, _ = _smooth(t, y, sigma, bandwidth_s, unresolved)
    return trend, tsig


def unresolved_variance(r: NDArray[np.float64], sigma: NDArray[np.float64], noise_sigma: NDArray[np.float64],
                        lii: NDArray[np.float64], qi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Variance of the truth about the smoother's trend, by moments from the scatter of the data about it.

    Model: ``y_i = f(t_i) + η_i + ε_i`` with ``f`` what the kernel follows, ``ε_i`` the noise (variance
    ``σ_i²``) and ``η_i`` the rest (independent, variance ``s²``: a drift faster than the bandwidth, or
    one whose shape the local line misses).  The residuals ``r = (I − L) y`` of the smoother matrix
    ``L`` then have ``E Σ w_i r_i² = Σ w_i (σ_i² (1 − 2 L_ii) + Σ_k L_ik² σ_k²) + s² Σ w_i (1 − 2 L_ii +
    Σ_k L_ik²)`` (``w = 1/σ²``); ``s²`` is solved from it and truncated at 0 (a method-of-moments
    random-effects variance, as DerSimonian and Laird's).  The trend's error at ``t_j`` then has the
    added variance ``s² (1 − 2 L_jj + Σ_k L_jk²)``.

    Parameters
    ----------
    r : ndarray, shape (E, C)
        Residuals ``y − trend`` per column.
    sigma : ndarray, shape (E, C)
        The data's standard deviations.
    noise_sigma : ndarray, shape (E, C)
        The trend's noise-only standard deviations ``sqrt(Σ_k L_ik² σ_k²)``.
    lii, qi : ndarray, shape (E, C)
        ``L_ii`` and ``Σ_k L_ik²`` of each row.

    Returns
    -------
    ndarray, shape (C,)
        ``s²`` per column (units of ``y`` squared).
    """
    w = 1.0 / np.maximum(sigma, 1e-300) ** 2
    num = np.sum(w * r ** 2, axis=0) - np.sum(w * (sigma ** 2 * (1.0 - 2.0 * lii) + noise_sigma ** 2), axis=0)
    den = np.sum(w * (1.0 - 2.0 * lii + qi), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        s2 = np.where(den > 0, num / den, 0.0)
    return np.maximum(s2, 0.0)


def _smooth(t: NDArray[np.float64], y: NDArray[np.float64], sigma: NDArray[np.float64],
            bandwidth_s: float | None, unresolved: bool
            ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`smooth_series`, also returning ``s²`` of :func:`unresolved_variance` (shape ``y.shape[1:]``;
    zeros without ``unresolved``)."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    s = np.asarray(sigma, float)
    if t.size < 2:
        return y.copy(), s.copy(), np.zeros(y.shape[1:])
    if bandwidth_s is None:
        bandwidth_s = default_bandwidth(t)
    order = np.argsort(t, kind="stable")
    ts = t[order]
    yy = y.reshape(t.size, -1)[order]
    ww = 1.0 / np.maximum(s.reshape(t.size, -1)[order], 1e-300) ** 2
    out = np.empty_like(yy)
    osig = np.empty_like(yy)
    lii = np.empty_like(yy)                              # L_ii and sum_k L_ik^2 of each row (unresolved)
    qi = np.empty_like(yy)
    block = 256                                          # target rows per block
    reach = 8.0 * bandwidth_s                            # kernel weights beyond 8 sigma are < 1e-14
    for b0 in range(0, ts.size, block):
        b1 = min(b0 + block, ts.size)
        lo = int(np.searchsorted(ts, ts[b0] - reach, side="left"))
        hi = int(np.searchsorted(ts, ts[b1 - 1] + reach, side="right"))
        dt = ts[None, lo:hi] - ts[b0:b1, None]           # (target, source)
        k = np.exp(-0.5 * (dt / bandwidth_s) ** 2)
        for j in range(yy.shape[1]):
            w = k * ww[None, lo:hi, j]
            s0, s1, s2 = w.sum(1), (w * dt).sum(1), (w * dt**2).sum(1)
            det = s0 * s2 - s1**2
            ok = det > 1e-12 * np.maximum(s0 * s2, 1e-300)
            # local-linear weights l_i = w_i (s2 - s1 dt_i) / det; fall back to local-constant
            lw = np.where(ok[:, None], w * (s2[:, None] - s1[:, None] * dt) / np.where(ok, det, 1.0)[:, None],
                          w / s0[:, None])
            out[b0:b1, j] = lw @ yy[lo:hi, j]
            osig[b0:b1, j] = np.sqrt((lw**2) @ (1.0 / ww[lo:hi, j]))
            if unresolved:
                rows = np.arange(b1 - b0)
                lii[b0:b1, j] = lw[rows, rows + (b0 - lo)]
                qi[b0:b1, j] = (lw**2).sum(1)
    s2 = np.zeros(yy.shape[1])
    if unresolved:
        s2 = unresolved_variance(yy - out, 1.0 / np.sqrt(ww), osig, lii, qi)
        osig = np.sqrt(osig**2 + s2[None, :] * np.maximum(1.0 - 2.0 * lii + qi, 0.0))
    inv = np.empty_like(order)
    inv[order] = np.arange(order.size)
    out, osig = out[inv], osig[inv]
    return out.reshape(y.shape), osig.reshape(y.shape), s2.reshape(y.shape[1:])


def _iso(t: Any) -> str | None:
    if t is None or np.isnat(t):
        return None
    return str(np.datetime_as_string(np.datetime64(t, "ms"), unit="ms")) + "Z"


def _isos(t: NDArray[Any]) -> list[str | None]:
    """:func:`_iso` of each element of a datetime64 array, in one numpy call."""
    t = np.asarray(t).astype("datetime64[ms]")
    text = np.datetime_as_string(t, unit="ms").tolist()
    return [None if bad else x + "Z" for x, bad in zip(text, np.isnat(t).tolist())]


def alignment_document(fit: AlignmentFit, instrument: str, version: str, bandwidth_s: float | None = None,
                       trend: bool = True) -> dict[str, Any]:
    """The ALIGNMENT.json document (CONTRACT section 4, plus the telemetry pipeline's extras).

    Keys: the joint estimate (free parameters, deg and m), ``sigma``, ``chi2_reduced``,
    ``events`` (each event alone); extras ``instrument``, ``fluxcal_version``, ``free``,
    ``covariance`` (``parameters`` and ``matrix`` in deg and m), ``condition_number``,
    ``chi2``, ``dof``, ``converged``, ``series`` (per event, sorted by time, with validity
    intervals) and ``trend``.
    """
    keys = fit.keys()
    est = fit.in_file_units(fit.estimate)
    sig = fit.in_file_units(fit.sigma)
    scale = np.array([np.degrees(1.0) if p in ("alpha", "beta", "gamma") else 1.0 for p in fit.parameters])
    cov = fit.covariance * np.outer(scale, scale)
    ee = fit.in_file_units(fit.event_estimates)
    es = fit.in_file_units(fit.event_sigmas)
    ev = fit.events
    doc: dict[str, Any] = {"instrument": instrument, "fluxcal_version": version}
    for k, v in zip(keys, est):
        doc[k] = float(v)
    doc["sigma"] = {k: float(v) for k, v in zip(keys, sig)}
    doc["chi2_reduced"] = fit.chi2_reduced
    doc["chi2"] = fit.chi2
    doc["dof"] = fit.dof
    doc["free"] = keys
    doc["condition_number"] = fit.condition_number
    doc["converged"] = fit.converged
    doc["n_events"] = ev.n_events
    doc["covariance"] = {"parameters": keys, "matrix": cov.tolist(), "units": "deg and m"}
    # per event: the values as Python floats/ints first (tolist), the same numbers as float(x) one by one
    ee_l, es_l, res_l = ee.tolist(), es.tolist(), np.asarray(fit.residuals, dtype=float).tolist()
    chi_l = np.asarray(fit.event_chi2, dtype=float).tolist()
    dof_l = [int(x) for x in np.asarray(fit.event_dof).tolist()]
    time_l, tsec_l, present_l = _isos(ev.utc), np.asarray(ev.time_s, dtype=float).tolist(), ev.present.tolist()
    events = []
    for i, lab in enumerate(ev.labels):
        e: dict[str, Any] = {"event": lab}
        e.update(zip(keys, ee_l[i]))
        e["sigma"] = dict(zip(keys, es_l[i]))
        e["chi2"] = chi_l[i]
        e["dof"] = dof_l[i]
        e["time"] = time_l[i]
        e["time_s"] = tsec_l[i]
        e["coils"] = [c for c, h in zip(ev.coils, present_l[i]) if h]
        e["joint_residual_nT_per_A"] = {c: res_l[i][j] for j, c in enumerate(ev.coils) if present_l[i][j]}
        events.append(e)
    doc["events"] = events
    # time series, sorted by time (utc when every event has one, else time_s)
    have_utc = not np.any(np.isnat(ev.utc))
    tsort = ev.utc.astype(np.int64) / 1e9 if have_utc else ev.time_s
    order = np.argsort(tsort, kind="stable")
    ts = ev.time_s[order]
    vf, vt = validity_intervals(ts)
    if have_utc:
        us = ev.utc[order].astype(np.int64).astype(float)
        uf, ut = validity_intervals(us)
    ang = [k for k in ("alpha_deg", "beta_deg", "gamma_deg") if k in keys]
    ai = [keys.index(k) for k in ang]
    order_l = order.tolist()
    ts_l = ts.tolist()
    if have_utc:
        def bound(v: NDArray[np.float64]) -> list[str | None]:   # ns (float) -> ISO, null where infinite
            fin = np.isfinite(v)
            iso = _isos(np.where(fin, v, 0.0).astype(np.int64).view("datetime64[ns]"))
            return [x if f else None for x, f in zip(iso, fin.tolist())]
        uf_l, ut_l = bound(uf), bound(ut)
    else:
        uf_l = ut_l = [None] * len(order_l)
    vf_l = [x if np.isfinite(x) else None for x in vf.tolist()]
    vt_l = [x if np.isfinite(x) else None for x in vt.tolist()]
    eul = [(k, keys.index(k) if k in keys else None) for k in ("alpha_deg", "beta_deg", "gamma_deg")]
    series = []
    for j, i in enumerate(order_l):
        row: dict[str, Any] = {"event": ev.labels[i], "time": time_l[i], "valid_from": uf_l[j], "valid_to": ut_l[j],
                               "time_s": ts_l[j], "valid_from_s": vf_l[j], "valid_to_s": vt_l[j]}
        for k, m in eul:
            row[k] = ee_l[i][m] if m is not None else 0.0
        row["sigma"] = {k: es_l[i][m] for k, m in zip(ang, ai)}
        series.append(row)
    doc["series"] = series
    doc["validity"] = ("each event from the midpoint to the previous event to the midpoint to the next; the first "
                       "and last extended by the same half-spacing (a single event: open-ended, null)")
    if trend and ai:
        bw = default_bandwidth(ts) if bandwidth_s is None else float(bandwidth_s)
        tr, trs, s2 = _smooth(ts, ee[order][:, ai], es[order][:, ai], bw, True)
        tr_l, trs_l = tr.tolist(), trs.tolist()
        doc["trend"] = {"method": "inverse-variance weighted Gaussian-kernel local-linear smoother",
                        "bandwidth_s": bw,
                        "sigma_method": "noise propagation plus the events' variation about the trend beyond "
                                        "their sigmas (method of moments, fluxcal.inflight.series."
                                        "unresolved_variance)",
                        "unresolved_sigma": dict(zip(ang, np.sqrt(s2).tolist())), "points": [
                            {"event": ev.labels[i], "time": time_l[i], "time_s": ts_l[j],
                             **dict(zip(ang, tr_l[j])), "sigma": dict(zip(ang, trs_l[j]))}
                            for j, i in enumerate(order_l)]}
    return doc



