"""DI-flux reduction: absolute D, H, Z and baselines, with sigmas from the redundancy of the positions.

Method (residual method of the DI-flux theodolite, as USGS geomag-algorithms and observatory
practice reduce it; written here from the geometry):

* **Mark.**  The horizontal-circle readings of the mark with the sensor up and down differ by
  180 degrees; their mean, on the sensor-down face, is the circle reading of the mark direction
  (``Up`` readings are turned by 180 degrees onto the down face).
* **Declination.**  In each of the four positions the sensor axis is horizontal and at right
  angles to the horizontal field: pointing magnetic east (``East*``, k = +1) or west (``West*``,
  k = -1), sensor above (``*Up``, u = +1) or below (``*Down``, u = -1) the telescope.  The
  circle reading of the position, on the down face, plus ``k * asin(residual / H)``, minus
  ``90 k``, is the circle reading of magnetic north at that time; with the mark it gives the
  declination ``D_i = azimuth + north_reading - mark_reading`` (degrees east of north).  Each
  ``D_i`` is reduced to the variometer's frame, ``b_i = D_i - atan2(e_i, h_i + H_b)`` (the e
  ordinate against the baseline-corrected h axis, as USGS reduces it), and their mean is USGS's D
  baseline.  The absolute D is that mean plus ``atan2(e, h + H_b)`` at the mean ordinates of the
  four positions.
* **Inclination.**  With the telescope in the magnetic meridian, pointing north (k = +1) or
  south (k = -1), sensor up or down, the vertical-circle reading gives the position estimate
  ``I_i = offset + s * (angle + c * hemisphere * asin(residual / F))`` with (s, offset, c) =
  (+1, -180, +1) SouthDown, (+1, 0, -1) NorthUp, (-1, 180, -1) SouthUp, (-1, 360, +1)
  NorthDown (I positive downward).  Each ``I_i`` is reduced to the mean ordinates of the four
  positions with the variometer (``atan2(z + Z_b, |(h + H_b, e)|)`` at its time and at the
  mean) and I is their mean.  F is the mean scalar ``f`` of the four positions plus the pier
  correction; ``H = F cos I``, ``Z = F sin I`` (nT, Z positive down).
* **Baselines** (contract section 9): ``H_b = H - h``, ``Z_b = Z - z`` at the mean ordinates of
  the inclination positions, ``D_b = D - atan2(e, h)`` at the mean ordinates of the declination
  positions.  USGS's files store for D ``D - atan2(e, h + H_b)`` instead (``baseline_usgs``, also
  written; about 5e-4 degrees apart at Boulder); :func:`compare_with_stored` compares like with like.

Uncertainty
-----------
Four positions are what it takes to cancel the instrument's errors: in declination the
sensor's horizontal misalignment (changes sign with u), its offset (with k) and its vertical
misalignment times Z/H (with u k); in inclination the corresponding three.  Within one set the
three contrasts of the four position estimates (``mean(u x)``, ``mean(k x)``, ``mean(u k x)``)
are therefore these instrument errors, not noise.  They are, however, constants of the
instrument: repeated sets of one session (same day, observer, theodolite, electronics) measure
the same contrasts, and their scatter about the session mean is pure reading and variometer
noise.  Each contrast, like the mean of the four, is ``(1/4) sum(+-x_i)``: its variance is the
variance of the position mean.  So ``sigma(D)`` and ``sigma(I)`` are the root mean square of the
contrasts' deviations from their session means (``3 (n - 1)`` degrees of freedom for n sets);
``sigma(D)`` adds the variance of the mark mean, from the repeated mark readings (First and
Second on the same face).  ``sigma(H) = F sin I sigma(I)``, ``sigma(Z) = F cos I sigma(I)``
(radians).  The sigma of a baseline equals that of its absolute (the ordinate is taken exact).
Not included: the scalar magnetometer's and the pier correction's errors, the mark azimuth's.
A session of one set gives no noise estimate of its own: it takes the estimate pooled over the
file's sessions, or none (``sigma`` null) when no session has two sets.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, replace
from datetime import datetime, timedelta

import numpy as np

from fluxcal.errors import InputError
from fluxcal.observatory.readings import (
    DECLINATION_TYPES,
    INCLINATION_TYPES,
    Absolute,
    Measurement,
    Reading,
)

__all__ = [
    "DECLINATION_SIGNS",
    "INCLINATION_TABLE",
    "ReducedReading",
    "compare_with_stored",
    "field_at",
    "reduce_reading",
    "reduce_readings",
]

#: Declination positions: (k, u) with k = +1 east, -1 west; u = +1 sensor up, -1 down.
DECLINATION_SIGNS = {"WestDown": (-1, -1), "EastDown": (1, -1), "WestUp": (-1, 1), "EastUp": (1, 1)}
#: Inclination positions: (s, offset deg, c, k, u): I_i = offset + s * (angle + c * hemisphere * asin(r/F));
#: k = +1 telescope north, -1 south; u = +1 sensor up, -1 down.
INCLINATION_TABLE = {
    "SouthDown": (1, -180.0, 1, -1, -1),
    "NorthUp": (1, 0.0, -1, 1, 1),
    "SouthUp": (-1, 180.0, -1, -1, 1),
    "NorthDown": (-1, 360.0, 1, 1, -1),
}


def _wrap180(x: float) -> float:
    """An angle in degrees wrapped into [-180, 180)."""
    return (x + 180.0) % 360.0 - 180.0


def _circular_mean(values: Sequence[float]) -> float:
    """Mean of angles (degrees) that lie close together, wrap-safe (unwrapped about the first)."""
    ref = values[0]
    return ref + float(np.mean([_wrap180(v - ref) for v in values]))


@dataclass(frozen=True)
class ReducedReading:
    """The reduction of one reading.

    Attributes
    ----------
    reading : Reading
        The input reading.
    status : {"reduced", "blank"}
        ``"blank"``: the reading has no times or ordinates (a form saved empty): not reduced.
    absolutes : tuple of Absolute
        D (degrees east of north), H, Z (nT, Z down), with baselines and sigmas; for a blank
        reading the values are None and ``valid`` is False.
    inclination : float or None, degrees
        I, positive downward.
    f : float or None, nT
        Total field at the pier (scalar ``f`` plus the pier correction), mean of the I positions.
    declination_positions : tuple of float
        The four D baseline estimates ``b_i`` (degrees) in the order of :data:`DECLINATION_SIGNS`.
    inclination_positions : tuple of float
        The four I estimates reduced to the mean time (degrees), order of :data:`INCLINATION_TABLE`.
    declination_contrasts, inclination_contrasts : tuple of float
        ``(mean(u x), mean(k x), mean(u k x))`` of the position estimates, degrees: the
        instrument errors (sensor misalignments and offset) of the set.
    mark : float or None, degrees
        Circle reading of the mark direction on the sensor-down face.
    mark_variance : float or None, deg^2
        Variance of one mark reading from the First/Second repeats of this reading (None
        without a repeat), and ``mark_dof`` its degrees of freedom.
    sigma_inclination : float or None, degrees
    session : str
        The session key the noise was estimated in.
    sigma_basis : str
        How the sigmas were obtained (``"session: N sets, M dof"``, ``"file-pooled: ..."``, ``"none"``).
    scale_value : float or None
        Residual scale value (nT of field per nT of residual reading) from ``NorthDownScale``
        measurements, else the reading's own ``scale_value``.
    """

    reading: Reading
    status: str
    absolutes: tuple[Absolute, ...]
    inclination: float | None = None
    f: float | None = None
    declination_positions: tuple[float, ...] = ()
    inclination_positions: tuple[float, ...] = ()
    declination_contrasts: tuple[float, ...] = ()
    inclination_contrasts: tuple[float, ...] = ()
    mark: float | None = None
    mark_variance: float | None = None
    mark_dof: int = 0
    mark_count: int = 0
    sigma_inclination: float | None = None
    session: str = ""
    sigma_basis: str = "none"
    scale_value: float | None = None

    def element(self, name: str) -> Absolute:
        """The absolute of ``name`` ("D", "H" or "Z")."""
        return next(a for a in self.absolutes if a.element == name)

    def to_dict(self) -> dict[str, object]:
        """fluxcal's reduction block (written beside ``absolutes`` as ``"reduction"``)."""
        return {
            "status": self.status,
            "inclination": self.inclination,
            "sigma_inclination": self.sigma_inclination,
            "f": self.f,
            "mark": self.mark,
            "declination_positions": dict(zip(DECLINATION_SIGNS, self.declination_positions, strict=False)),
            "inclination_positions": dict(zip(INCLINATION_TABLE, self.inclination_positions, strict=False)),
            "declination_contrasts": dict(zip(("u", "k", "uk"), self.declination_contrasts, strict=False)),
            "inclination_contrasts": dict(zip(("u", "k", "uk"), self.inclination_contrasts, strict=False)),
            "session": self.session,
            "sigma_basis": self.sigma_basis,
            "scale_value": self.scale_value,
        }


# --------------------------------------------------------------------------- one reading


@dataclass(frozen=True)
class _Position:
    """A validated position: the measurements of one type averaged, every ordinate present (nT, UTC)."""

    measurement_type: str
    angle: float
    residual: float
    time: datetime
    h: float
    e: float
    z: float
    f: float  # NaN for a declination position without f


def _mean_position(ms: Sequence[Measurement], source: str, where: str, mtype: str, need_f: bool) -> _Position:
    """The average of the measurements of one type (USGS: several of a type are averaged)."""
    if not ms:
        raise InputError(source, where, f"a {mtype} position", "none")
    times: list[datetime] = []
    vals: list[tuple[float, float, float, float]] = []
    for m in ms:
        missing = [k for k in ("time", "h", "e", "z") + (("f",) if need_f else ()) if getattr(m, k) is None]
        if missing or m.time is None or m.h is None or m.e is None or m.z is None:
            raise InputError(source, f"{where} ({mtype})", "the time and the variometer ordinates h, e, z"
                             + (", f" if need_f else "") + " of the position", "no " + ", ".join(missing))
        times.append(m.time)
        vals.append((m.h, m.e, m.z, math.nan if m.f is None else m.f))
    t0 = min(times)
    mean_t = t0 + sum((t - t0 for t in times), timedelta(0)) / len(times)
    h, e, z, f = (float(np.mean(c)) for c in zip(*vals, strict=True))
    return _Position(mtype, _circular_mean([m.angle for m in ms]), float(np.mean([m.residual for m in ms])),
                     mean_t, h, e, z, f)


def _asin_deg(residual: float, field: float, source: str, where: str) -> float:
    ratio = residual / field
    if not -1.0 < ratio < 1.0:
        raise InputError(source, where, f"a residual smaller than the field ({field:.1f} nT)", residual)
    return math.degrees(math.asin(ratio))


def _contrasts(values: Sequence[float], u: Sequence[int], k: Sequence[int]) -> tuple[float, float, float]:
    x = np.asarray(values) - np.mean(values)
    uu, kk = np.asarray(u, float), np.asarray(k, float)
    return float(np.mean(uu * x)), float(np.mean(kk * x)), float(np.mean(uu * kk * x))


def _session_key(r: Reading) -> str:
    md = r.metadata
    t = r.time
    day = t.strftime("%Y-%m-%d") if t is not None else "?"
    parts = [str(md.get(k, "")) for k in ("station", "observer", "theodolite", "electronics")]
    return "/".join([day, *parts])


def _scale_value(r: Reading, inclination: float, f: float, source: str, where: str) -> float | None:
    """Scale value from ``NorthDownScale`` positions (first and last), else the reading's own.

    The telescope is tilted by a known angle off the NorthDown null; the field along the sensor
    axis changes by ``F sin(dtheta)`` plus the variometer change along the axis,
    ``-sin I dh + cos I dz``; the scale value is that change over the change of the residual.
    """
    ms = [m for m in r.of_type("NorthDownScale")]
    if len(ms) < 2:
        return r.scale_value
    m1, m2 = ms[0], ms[-1]
    if m1.h is None or m1.z is None or m2.h is None or m2.z is None:
        raise InputError(source, f"{where} (NorthDownScale)", "the variometer ordinates h and z", "null")
    d_res = m2.residual - m1.residual
    if d_res == 0.0:
        raise InputError(source, f"{where} (NorthDownScale)", "two residuals that differ", "equal residuals")
    ir = math.radians(inclination)
    change = (f * math.sin(math.radians(m2.angle - m1.angle))
              - math.sin(ir) * (m2.h - m1.h) + math.cos(ir) * (m2.z - m1.z))
    return abs(change / d_res)


def reduce_reading(r: Reading, source: str = "readings", single: bool = False) -> ReducedReading:
    """Reduce one DI-flux reading to absolute D, H, Z and baselines (sigmas not yet set).

    Parameters
    ----------
    r : Reading
    source : str
        File name for error messages.
    single : bool
        The file holds one reading object (errors then say no ``reading N``).

    Returns
    -------
    ReducedReading
        With ``sigma`` None in the absolutes; :func:`reduce_readings` sets them from the session.

    Raises
    ------
    InputError
        No mark reading on either face, a missing position, a position without time or
        ordinates, a residual not smaller than the field.
    """
    where = "reading" if single else f"reading {r.index}"
    stored = {a.element: a.valid for a in r.absolutes}
    if r.is_blank:
        blank = tuple(Absolute(element=e, absolute=None, baseline=None, valid=False) for e in ("D", "H", "Z"))
        return ReducedReading(reading=r, status="blank", absolutes=blank, session=_session_key(r))
    # -- mark: sensor-down face direction
    downs = [m.angle for m in r.measurements if m.measurement_type in ("FirstMarkDown", "SecondMarkDown")]
    ups = [m.angle for m in r.measurements if m.measurement_type in ("FirstMarkUp", "SecondMarkUp")]
    if not downs or not ups:
        raise InputError(source, where, "mark positions with the sensor up and down (FirstMarkUp, FirstMarkDown)",
                         "no " + ("mark positions" if not downs and not ups else
                                  ("FirstMarkDown/SecondMarkDown" if not downs else "FirstMarkUp/SecondMarkUp")))
    marks = downs + [u + 180.0 for u in ups]
    mark = _circular_mean(marks) % 360.0
    mark_ss, mark_dof = 0.0, 0
    for pair in (("FirstMarkDown", "SecondMarkDown"), ("FirstMarkUp", "SecondMarkUp")):
        a, b = r.of_type(pair[0]), r.of_type(pair[1])
        if a and b:
            mark_ss += _wrap180(a[0].angle - b[0].angle) ** 2 / 2.0
            mark_dof += 1
    # -- positions
    dpos = [_mean_position(r.of_type(t), source, where, t, need_f=False) for t in DECLINATION_TYPES]
    ipos = [_mean_position(r.of_type(t), source, where, t, need_f=True) for t in INCLINATION_TYPES]
    f_mean = float(np.mean([m.f for m in ipos])) + r.pier_correction
    if f_mean <= 0.0:
        raise InputError(source, f"{where}, pier_correction", "a total field f + pier_correction above 0",
                         f_mean)
    h_i = float(np.mean([m.h for m in ipos]))
    e_i = float(np.mean([m.e for m in ipos]))
    z_i = float(np.mean([m.z for m in ipos]))
    raw_i = []
    for m in ipos:
        s, off, c, _, _ = INCLINATION_TABLE[m.measurement_type]
        fi = m.f + r.pier_correction
        rho = _asin_deg(m.residual, fi, source, f"{where} ({m.measurement_type}).residual")
        raw_i.append(_wrap180(off + s * (m.angle + c * r.hemisphere * rho)))
    hb = zb = 0.0
    incl = float(np.mean(raw_i))
    red_i = list(raw_i)
    for _ in range(3):  # reduce to the mean ordinates with the baselines of the previous pass
        ref = math.degrees(math.atan2(z_i + zb, math.hypot(h_i + hb, e_i)))
        red_i = [x - (math.degrees(math.atan2(m.z + zb, math.hypot(m.h + hb, m.e))) - ref)
                 for x, m in zip(raw_i, ipos, strict=True)]
        incl = _circular_mean(red_i)
        h_abs = f_mean * math.cos(math.radians(incl))
        z_abs = f_mean * math.sin(math.radians(incl))
        hb, zb = h_abs - h_i, z_abs - z_i
    if h_abs <= 0.0:
        raise InputError(source, where, "inclination positions that give |I| < 90 degrees", f"I = {incl:.4f}")
    # -- declination
    bvals = []
    for m in dpos:
        k, u = DECLINATION_SIGNS[m.measurement_type]
        hh = math.hypot(m.h + hb, m.e)
        rho = _asin_deg(m.residual, hh, source, f"{where} ({m.measurement_type}).residual")
        direction = m.angle + (180.0 if u > 0 else 0.0) + k * rho
        d_i = _wrap180(r.azimuth + direction - 90.0 * k - mark)
        bvals.append(_wrap180(d_i - math.degrees(math.atan2(m.e, m.h + hb))))
    d_base = _wrap180(_circular_mean(bvals))
    h_d = float(np.mean([m.h for m in dpos]))
    e_d = float(np.mean([m.e for m in dpos]))
    d_abs = _wrap180(d_base + math.degrees(math.atan2(e_d, h_d + hb)))
    d_base_contract = _wrap180(d_abs - math.degrees(math.atan2(e_d, h_d)))
    dk = [DECLINATION_SIGNS[m.measurement_type] for m in dpos]
    ik = [INCLINATION_TABLE[m.measurement_type][3:] for m in ipos]
    d_con = _contrasts([d_base + _wrap180(b - d_base) for b in bvals], [u for _, u in dk], [k for k, _ in dk])
    i_con = _contrasts(red_i, [u for _, u in ik], [k for k, _ in ik])
    d_times = [m.time for m in dpos]
    i_times = [m.time for m in ipos]
    absolutes = (
        Absolute("D", d_abs, d_base_contract, None, min(d_times), max(d_times), stored.get("D", True),
                 baseline_usgs=d_base),
        Absolute("H", h_abs, hb, None, min(i_times), max(i_times), stored.get("H", True)),
        Absolute("Z", z_abs, zb, None, min(i_times), max(i_times), stored.get("Z", True)),
    )
    return ReducedReading(
        reading=r, status="reduced", absolutes=absolutes, inclination=incl, f=f_mean,
        declination_positions=tuple(bvals), inclination_positions=tuple(red_i),
        declination_contrasts=d_con, inclination_contrasts=i_con, mark=mark,
        mark_variance=(mark_ss / mark_dof) if mark_dof else None, mark_dof=mark_dof, mark_count=len(marks),
        session=_session_key(r), scale_value=_scale_value(r, incl, f_mean, source, where))


# --------------------------------------------------------------------------- a file of readings


@dataclass(frozen=True)
class _Noise:
    var_d: float  # deg^2, variance of the D position mean
    var_i: float  # deg^2
    var_mark: float | None  # deg^2, one mark reading
    sets: int
    dof: int


def _session_noise(group: Sequence[ReducedReading]) -> _Noise | None:
    if len(group) < 2:
        return None
    dc = np.array([g.declination_contrasts for g in group])
    ic = np.array([g.inclination_contrasts for g in group])
    dof = 3 * (len(group) - 1)
    var_d = float(((dc - dc.mean(axis=0)) ** 2).sum() / dof)
    var_i = float(((ic - ic.mean(axis=0)) ** 2).sum() / dof)
    mdof = sum(g.mark_dof for g in group)
    var_m = sum((g.mark_variance or 0.0) * g.mark_dof for g in group) / mdof if mdof else None
    return _Noise(var_d, var_i, var_m, len(group), dof)


def _with_sigma(rr: ReducedReading, noise: _Noise | None, basis: str) -> ReducedReading:
    if noise is None:
        return replace(rr, sigma_basis=basis)
    var_mark = rr.mark_variance if noise.var_mark is None else noise.var_mark
    sd = math.sqrt(noise.var_d + (var_mark or 0.0) / max(rr.mark_count, 1))
    si = math.sqrt(noise.var_i)
    if rr.inclination is None or rr.f is None:
        return replace(rr, sigma_basis=basis)
    ir = math.radians(rr.inclination)
    sig = {"D": sd, "H": rr.f * abs(math.sin(ir)) * math.radians(si),
           "Z": rr.f * abs(math.cos(ir)) * math.radians(si)}
    absolutes = tuple(replace(a, sigma=sig[a.element]) for a in rr.absolutes)
    return replace(rr, absolutes=absolutes, sigma_inclination=si, sigma_basis=basis)


def reduce_readings(readings: Sequence[Reading], source: str = "readings") -> tuple[ReducedReading, ...]:
    """Reduce every reading of a file and give each its sigmas from its session.

    Parameters
    ----------
    readings : sequence of Reading
    source : str
        File name for error messages.

    Returns
    -------
    tuple of ReducedReading
        In input order.  Blank readings (no times, no ordinates) come back with
        ``status == "blank"`` and null values.

    Raises
    ------
    InputError
        Any reading :func:`reduce_reading` refuses, or a file with no reading to reduce.
    """
    single = len(readings) == 1
    reduced = [reduce_reading(r, source, single) for r in readings]
    if all(rr.status == "blank" for rr in reduced):
        raise InputError(source, None, "at least one reading with times and variometer ordinates",
                         "only blank readings")
    groups: OrderedDict[str, list[int]] = OrderedDict()
    for i, rr in enumerate(reduced):
        if rr.status == "reduced":
            groups.setdefault(rr.session, []).append(i)
    noise = {key: _session_noise([reduced[i] for i in idx]) for key, idx in groups.items()}
    usable = [n for n in noise.values() if n is not None]
    pooled = None
    if usable:
        dof = sum(n.dof for n in usable)
        mdofs = [(n.var_mark, n.sets) for n in usable if n.var_mark is not None]
        pooled = _Noise(sum(n.var_d * n.dof for n in usable) / dof, sum(n.var_i * n.dof for n in usable) / dof,
                        (sum(v * s for v, s in mdofs) / sum(s for _, s in mdofs)) if mdofs else None,
                        sum(n.sets for n in usable), dof)
    out = list(reduced)
    for key, idx in groups.items():
        n = noise[key]
        if n is not None:
            basis = f"session: {n.sets} sets, {n.dof} dof"
        elif pooled is not None:
            n, basis = pooled, f"file-pooled: {pooled.sets} sets in sessions of two or more, {pooled.dof} dof"
        else:
            basis = "none: one set per session, the noise is not determined"
        for i in idx:
            out[i] = _with_sigma(reduced[i], n, basis)
    return tuple(out)


def compare_with_stored(reduced: Sequence[ReducedReading]) -> list[dict[str, object]]:
    """fluxcal's absolutes and baselines against those stored in the readings (e.g. USGS's own).

    Returns
    -------
    list of dict
        One row per element: ``element``, ``unit``, ``readings`` (how many have both), the largest
        ``max_abs_diff_absolute`` and ``max_abs_diff_baseline`` (|ours - stored|), and the median and
        largest reported ``sigma``.  Empty when no reading stores absolutes.

    Like is compared with like: a stored D baseline without ``baseline_usgs`` beside it (USGS's own
    files) is in USGS's convention and is compared with ours in that convention (``baseline_usgs``);
    a file of fluxcal's (both given) is compared in the contract's.
    """
    rows: list[dict[str, object]] = []
    for e, unit in (("D", "deg"), ("H", "nT"), ("Z", "nT")):
        da, db, sig = [], [], []
        for rr in reduced:
            stored = rr.reading.absolute(e)
            ours = rr.element(e)
            if (rr.status != "reduced" or stored is None or stored.absolute is None or stored.baseline is None
                    or ours.absolute is None or ours.baseline is None):
                continue
            da.append(abs(ours.absolute - stored.absolute))
            mine = ours.baseline
            if stored.baseline_usgs is None and ours.baseline_usgs is not None:
                mine = ours.baseline_usgs
            db.append(abs(mine - stored.baseline))
            if ours.sigma is not None:
                sig.append(ours.sigma)
        if da:
            rows.append({"element": e, "unit": unit, "readings": len(da), "max_abs_diff_absolute": max(da),
                         "max_abs_diff_baseline": max(db),
                         "median_sigma": float(np.median(sig)) if sig else None,
                         "max_sigma": max(sig) if sig else None})
    return rows


def field_at(rr: ReducedReading, h: float, e: float, z: float) -> dict[str, float]:
    """The absolute field at variometer ordinates ``h, e, z`` (nT) from the baselines of ``rr``.

    With the contract's baselines (absolute - ordinate): H = h + H_b, D = D_b + atan2(e, h),
    Z = z + Z_b (or, with USGS's D baseline where known, D = D_b,usgs + atan2(e, h + H_b)); at the
    reading's own mean ordinates this gives back its absolutes.  It carries a
    reading's absolutes to another time (e.g. MagPy reports them at the first position's time).

    Returns
    -------
    dict
        ``D``, ``I`` (degrees; D east of north, I positive down), ``H``, ``Z``, ``F`` (nT).
    """
    hb, zb, db = (rr.element(k).baseline for k in ("H", "Z", "D"))
    if hb is None or zb is None or db is None:
        raise ValueError("a blank reading has no baselines")
    horizontal = h + hb
    vertical = z + zb
    d_usgs = rr.element("D").baseline_usgs
    d = db + math.degrees(math.atan2(e, h)) if d_usgs is None else d_usgs + math.degrees(math.atan2(e, h + hb))
    return {"D": _wrap180(d),
            "I": math.degrees(math.atan2(vertical, horizontal)), "H": horizontal, "Z": vertical,
            "F": math.hypot(horizontal, vertical)}
