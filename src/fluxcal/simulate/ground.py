"""Simulator of the coil-facility ground campaign of section 2.1 (eqs. 1-6, Table 2).

The world: a sensor with true sensitivities A, sensor-mirror matrix Cε and zero offsets; a
3-axis calibration coil with its own misalignment Cδ and a per-level field error (0.05 nT
accuracy); the facility's residual field (up to 2.5 nT, a new one for every setup) plus a slowly
varying ambient disturbance (an AR(1) vector process with correlation time ``disturbance_tau_s``);
white sensor noise; the 16-bit ADC of each range with rounding and saturation.

For every range, setup and coil axis the applied field steps through the levels of Table 2 in
the order 0, +b1, −b1, +b2, −b2, ..., each held for ``samples_per_level`` samples at 32 Hz.
The default truth is the paper's: Tables 3-4 rows for ranges 1-3, the averages for range-0
(whose printed row is a degraded measurement, not a different sensor), Table 6 sensitivities
and Table 7 offsets.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fluxcal.errors import FluxcalWarning, InputError
from fluxcal.ground.campaign import Campaign, make_campaign
from fluxcal.ground.model import PARAM_NAMES, matrices
from fluxcal.ground.paper import EQ6_SETUPS, TABLE3_SENSOR_DEG, TABLE4_COIL_DEG
from fluxcal.io import write_json, write_text
from fluxcal.profile import InstrumentProfile, load_profile, profile_reference

__all__ = ["PAPER_INSTRUMENT", "SimulatedGroundCampaign", "ground_design", "paper_truth", "simulate_ground"]


#: The instrument whose per-range angles are the seed paper's Tables 3-4 (its default truth).
PAPER_INSTRUMENT = "selene-lmag"


def paper_truth(profile: InstrumentProfile) -> dict[int, np.ndarray]:
    """The default truth: parameter vectors (nT/digit, rad; order of :data:`PARAM_NAMES`) per range.

    SELENE LMAG (:data:`PAPER_INSTRUMENT`): the paper's Tables 3-4 rows for ranges 1-3 and their
    averages for the others.  Any other instrument: its profile's nominal ``[alignment]`` angles for
    every range (a profile without them is refused: the simulator never gives one instrument another's
    angles) and its Table-6-like sensitivities.

    Raises
    ------
    InputError
        A profile other than SELENE's without an ``[alignment]`` table.
    """
    out = {}
    if profile.name != PAPER_INSTRUMENT:
        profile.require("alignment", command="simulate ground (the true sensor and coil angles)")
        for r, spec in profile.ranges.items():
            out[r] = np.concatenate([spec.sensitivity, profile.sensor_angles_rad, profile.coil_angles_rad])
        return out
    for r, spec in profile.ranges.items():
        key = r if r in (1, 2, 3) else "avg"
        sens = np.radians(TABLE3_SENSOR_DEG[key])
        coil = np.radians(TABLE4_COIL_DEG[key])
        out[r] = np.concatenate([spec.sensitivity, sens, coil])
    return out


def _ground_section(profile: InstrumentProfile) -> dict:
    return profile.section("ground")


def _finite_number(value: object, src: str, where: str, what: str) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(float(value)) \
        and float(value) >= 0
    if not ok:
        raise InputError(src, f"key {where!r}", what, repr(value))
    return float(value)


def ground_design(profile: InstrumentProfile, ranges: list[int], setups: dict[str, object] | None = None,
                  levels: dict[int, list[float]] | None = None, residual_nT: float | None = None,
                  coil_accuracy_nT: float | None = None
                  ) -> tuple[dict[str, np.ndarray], dict[int, list[float]], float, float, list[str]]:
    """The campaign design of ``profile``: what was given, else its ``[ground]`` table, never invented.

    The applied field levels are the instrument's own test fields: they must come from ``levels`` or
    the profile's ``[ground] applied_field_nT`` (one list per simulated range, finite, non-negative,
    at least one non-zero; a profile's none beyond the range's ``dynamic_range_nT``), or the simulation
    is refused.
    The generic parts of the design fall back to documented defaults, each named in the returned list
    (and by the caller on the terminal and in ``truth.json``): the setups of eq. 6 (K1-K3), a facility
    residual of 2.5 nT and a coil accuracy of 0.05 nT.

    Returns
    -------
    setups : dict of str to ndarray (3, 3)
        K of each setup (coil-mirror -> sensor-mirror frame).
    levels : dict of int to list of float, nT
    residual_nT, coil_accuracy_nT : float, nT
    defaults_used : list of str
        One sentence per default taken (empty when the profile defines everything).

    Raises
    ------
    InputError
        No applied field levels for a simulated range, or a malformed ``[ground]`` key.
    """
    sec = _ground_section(profile)
    src = profile.source or profile.name
    used: list[str] = []
    if setups is None and sec.get("setups"):
        setups = sec["setups"]
        if not isinstance(setups, dict):
            raise InputError(src, "key 'ground.setups'", "a table of 3x3 matrices, one per setup", repr(setups))
    if setups is None:
        setups = EQ6_SETUPS
        used.append("the setups K1-K3 of the seed paper's eq. 6 (the profile has no [ground] setups)")
    ks: dict[str, np.ndarray] = {}
    for k, v in setups.items():
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            a = np.empty(0)
        if a.shape != (3, 3) or not np.isfinite(a).all():
            raise InputError(src, f"key 'ground.setups.{k}'", "a 3x3 matrix of finite numbers", repr(v))
        ks[str(k)] = a
    if levels is not None:
        lev_src: dict[int, object] = {int(k): v for k, v in levels.items()}
        where = "levels"
    else:
        tab = sec.get("applied_field_nT")
        if not isinstance(tab, dict) or not tab:
            raise InputError(src, "key 'ground.applied_field_nT'",
                             "the instrument's applied field levels (nT) per range, e.g. "
                             "applied_field_nT = { 0 = [0, 10, 20] }", "it is missing",
                             "add it to the profile's [ground] table: the simulator does not invent another "
                             "instrument's test fields")
        try:
            lev_src = {int(k): v for k, v in tab.items()}
        except ValueError:
            raise InputError(src, "key 'ground.applied_field_nT'", "range numbers as keys",
                             repr(sorted(tab))) from None
        where = "ground.applied_field_nT"
    lev: dict[int, list[float]] = {}
    for r in ranges:
        if r not in profile.ranges:
            raise InputError(src, "ranges", f"ranges of the profile {sorted(profile.ranges)}", repr(r))
        v = lev_src.get(r)
        if v is None:
            raise InputError(src, f"key '{where}.{r}'", f"the applied field levels (nT) of range {r}",
                             "it is missing", "add them to the profile's [ground] table (no other instrument's "
                             "levels are used)")
        if not isinstance(v, list) or not v:
            raise InputError(src, f"key '{where}.{r}'", "a list of field magnitudes in nT", repr(v))
        vals = [_finite_number(x, src, f"{where}.{r}", "finite non-negative field magnitudes in nT") for x in v]
        top = profile.ranges[r].dynamic_range_nT  # given levels may exceed it (a saturation study), a profile's not
        if max(vals) == 0 or (levels is None and max(vals) > top):
            raise InputError(src, f"key '{where}.{r}'",
                             f"at least one non-zero level and none beyond the range's +/-{top:g} nT", repr(v))
        lev[r] = vals
    values = []
    for given, key, default, what in ((residual_nT, "facility_residual_nT", 2.5, "a facility residual field of up to"),
                                      (coil_accuracy_nT, "coil_accuracy_nT", 0.05, "a coil accuracy per level of")):
        if given is not None:
            values.append(float(given))
        elif key in sec:
            values.append(_finite_number(sec[key], src, f"ground.{key}", "a finite non-negative field in nT"))
        else:
            values.append(default)
            used.append(f"{what} {default:g} nT (the profile has no [ground] {key})")
    res_max, acc = values
    return ks, lev, res_max, acc, used


@dataclass(frozen=True)
class SimulatedGroundCampaign:
    """A simulated campaign and its truth.

    Attributes
    ----------
    profile : InstrumentProfile
    setups : dict of str to ndarray (3, 3)
    table : dict of str to ndarray
        The alignment.csv columns (``setup``, ``range``, ``coil_axis``, ``applied_nT``, ``mx``, ``my``,
        ``mz``, plus ``time_s``).
    truth : dict of int to ndarray, shape (15,)
        True parameters per range (nT/digit, rad).
    offsets_nT : dict of int to ndarray, shape (3,)
    residual_nT : ndarray, shape (S, 3)
        The facility's static residual field of each setup (sensor-mirror frame), nT.
    settings : dict
        The simulation settings.
    """

    profile: InstrumentProfile
    setups: dict[str, np.ndarray]
    table: dict[str, np.ndarray]
    truth: dict[int, np.ndarray]
    offsets_nT: dict[int, np.ndarray]
    residual_nT: np.ndarray
    settings: dict = field(default_factory=dict)

    def campaign(self) -> Campaign:
        """The checked :class:`~fluxcal.ground.campaign.Campaign` (raises on saturated readings)."""
        return make_campaign(self.profile, self.setups, self.table, source="<simulated>",
                             data_source="<simulated>")

    def truth_dict(self) -> dict:
        """The truth in file units (nT/digit, degrees)."""
        out = {}
        for r, p in self.truth.items():
            q = np.array(p, dtype=float)
            q[3:] = np.degrees(q[3:])
            out[str(r)] = {"parameters": dict(zip(PARAM_NAMES, q.tolist())),
                           "offset_nT": self.offsets_nT[r].tolist()}
        return {"instrument": self.profile.name, "ranges": out, "residual_nT": self.residual_nT.tolist(),
                "settings": self.settings}

    def write(self, folder: str | os.PathLike[str], campaign_name: str = "CAMPAIGN.toml",
              data_name: str = "alignment.csv") -> Path:
        """Write CAMPAIGN.toml, alignment.csv and truth.json (atomically) into ``folder``; returns the campaign path."""
        d = Path(folder)
        d.mkdir(parents=True, exist_ok=True)
        lines = [f"# simulated; default used: {d}" for d in self.settings.get("defaults_used", [])]
        inst = profile_reference(self.profile.source or self.profile.name, d)  # a profile file: relative to d
        lines += [f"instrument = {json.dumps(inst)}", f'data = "{data_name}"', "", "[setups]"]
        for name, k in self.setups.items():
            rows = ", ".join("[" + ", ".join(f"{v:.12g}" for v in row) + "]" for row in np.asarray(k))
            lines.append(f'"{name}" = [{rows}]')
        write_text(d / campaign_name, "\n".join(lines) + "\n")
        t = self.table
        cols = ("setup", "range", "coil_axis", "applied_nT", "mx", "my", "mz", "time_s")
        body = [",".join(cols)]
        ap = [f"{v:.10g}" for v in t["applied_nT"]]
        ts = [f"{v:.5f}" for v in t["time_s"]]
        for i in range(len(ap)):
            body.append(f"{t['setup'][i]},{t['range'][i]},{t['coil_axis'][i]},{ap[i]},"
                        f"{t['mx'][i]},{t['my'][i]},{t['mz'][i]},{ts[i]}")
        write_text(d / data_name, "\n".join(body) + "\n")
        write_json(d / "truth.json", self.truth_dict())
        return d / campaign_name


def simulate_ground(profile: str | InstrumentProfile = "selene-lmag", seed: int | None = 0,
                    ranges: list[int] | None = None, setups: dict[str, object] | None = None,
                    levels: dict[int, list[float]] | None = None, samples_per_level: int = 64,
                    noise_nT: float = 0.02, disturbance_nT: float = 0.5, disturbance_tau_s: float = 1.0,
                    residual_nT: float | None = None, coil_accuracy_nT: float | None = None,
                    settle_s: float = 5.0, nonlinearity: float = 0.0, truth: dict[int, np.ndarray] | None = None,
                    offsets_nT: dict[int, np.ndarray] | None = None) -> SimulatedGroundCampaign:
    """Simulate a ground campaign (seeded).

    Parameters
    ----------
    profile : str or InstrumentProfile
        The instrument: its ``[ground]`` table gives the applied field levels (required: no other
        instrument's are used), the setups, coil accuracy and residual field (documented defaults,
        each said, :func:`ground_design`); the true angles are :func:`paper_truth`'s.
    seed : int or None
        Seed of the numpy Generator.
    ranges : list of int, optional
        Ranges to simulate (default all of the profile).
    setups : dict of str to 3x3, optional
        K of each setup (default eq. 6, K1-K3).
    levels : dict of int to list of float, optional
        Non-negative field magnitudes per range, nT (default the profile's ``[ground] applied_field_nT``;
        SELENE's is Table 2); each non-zero one is also applied with the opposite sign.
    samples_per_level : int
        Samples at each level (32 Hz).
    noise_nT : float
        White sensor noise, one sigma per axis, nT.
    disturbance_nT : float
        Standard deviation (per component) of the slowly varying ambient field, nT; its peaks
        reach about 3-4 times this.
    disturbance_tau_s : float
        Correlation time of the disturbance, s.
    settle_s : float
        Time between two field levels (coil current change and settling; no samples), s.  With
        the default the disturbance decorrelates between levels, which the fit's noise model assumes.
    residual_nT : float, optional
        Largest magnitude of the static residual field of a setup (default the profile's 2.5 nT).
    coil_accuracy_nT : float, optional
        One-sigma error of each applied level per coil component (default the profile's 0.05 nT).
    nonlinearity : float
        Cubic non-linearity of every axis: the reading is ``v (1 + nonlinearity (v / v_fs)²)`` with
        ``v_fs`` the largest applied field of the range (so ``nonlinearity`` is the relative error at
        full applied field; Table 1 specifies below 1e-3).
    truth : dict of int to ndarray (15,), optional
        True parameters per range (nT/digit, rad); default :func:`paper_truth`.
    offsets_nT : dict of int to ndarray (3,), optional
        True zero offsets per range (default the profile's, Table 7).

    Returns
    -------
    SimulatedGroundCampaign
    """
    from scipy.signal import lfilter

    prof = profile if isinstance(profile, InstrumentProfile) else load_profile(profile)
    rng = np.random.default_rng(seed)
    rlist = sorted(prof.ranges) if ranges is None else [int(r) for r in ranges]
    ks, lev_src, res_max, acc, defaults_used = ground_design(prof, rlist, setups, levels, residual_nT,
                                                             coil_accuracy_nT)
    if defaults_used:  # said on the terminal (a FluxcalWarning line) and written in truth.json's settings
        warnings.warn(f"simulate ground: the profile {prof.name!r} does not define every part of the campaign "
                      f"design; used {'; '.join(defaults_used)}", FluxcalWarning, stacklevel=2)
    tru = paper_truth(prof) if truth is None else {int(k): np.asarray(v, dtype=float) for k, v in truth.items()}
    offs = ({r: prof.ranges[r].offset_nT for r in prof.ranges} if offsets_nT is None
            else {int(k): np.asarray(v, dtype=float) for k, v in offsets_nT.items()})
    names = list(ks)
    # static residual field of each setup: random direction, magnitude uniform up to res_max
    u = rng.normal(size=(len(names), 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    resid = u * rng.uniform(0, res_max, size=(len(names), 1))
    dt = 1.0 / prof.sampling_rate_Hz
    cols: dict[str, list] = {k: [] for k in ("setup", "range", "coil_axis", "applied_nT")}
    fields, rows_r = [], []
    for r in rlist:
        mags = [float(v) for v in lev_src[r]]
        seq = []
        for m in mags:
            seq += [m] if m == 0 else [m, -m]
        _a, ce, cd = matrices(tru[r])
        for si, name in enumerate(names):
            k = ks[name]
            for j in range(3):
                for b in seq:
                    err = rng.normal(0.0, acc, size=3)
                    bcoil = cd[:, j] * b + err                       # coil-mirror frame
                    bs = k @ bcoil + resid[si]                         # sensor-mirror frame
                    fields.append(np.broadcast_to(bs, (samples_per_level, 3)))
                    rows_r.append(np.full(samples_per_level, r))
                    cols["setup"] += [name] * samples_per_level
                    cols["range"] += [r] * samples_per_level
                    cols["coil_axis"] += ["xyz"[j]] * samples_per_level
                    cols["applied_nT"] += [b] * samples_per_level
    bfield = np.concatenate(fields, axis=0)
    n = bfield.shape[0]
    gap = round(settle_s / dt)
    # sample times on a timeline with a settling gap after every level
    tidx = np.arange(n) + (np.arange(n) // max(samples_per_level, 1)) * gap
    a_coef = float(np.exp(-dt / disturbance_tau_s)) if disturbance_tau_s > 0 else 0.0
    ntl = int(tidx[-1]) + 1 if n else 0
    w = rng.normal(size=(ntl, 3)) * disturbance_nT * np.sqrt(1 - a_coef ** 2)
    if ntl:
        w[0] = rng.normal(size=3) * disturbance_nT
    dist = lfilter([1.0], [1.0, -a_coef], w, axis=0)[tidx]
    bfield = bfield + dist
    rr = np.concatenate(rows_r)
    digits = np.empty((n, 3), dtype=np.int64)
    noise = rng.normal(size=(n, 3)) * noise_nT
    for r in rlist:
        sel = rr == r
        a, ce, _cd = matrices(tru[r])
        bs = bfield[sel] @ ce.T
        if nonlinearity:
            fs = max(abs(float(x)) for x in lev_src[r]) or 1.0
            bs = bs * (1.0 + nonlinearity * (bs / fs) ** 2)
        v = (bs + offs[r] + noise[sel]) / a
        digits[sel] = np.clip(np.rint(v), prof.digit_min, prof.digit_max).astype(np.int64)
    table = {"setup": np.array(cols["setup"], dtype=object), "range": np.array(cols["range"], dtype=np.int64),
             "coil_axis": np.array(cols["coil_axis"], dtype=object),
             "applied_nT": np.array(cols["applied_nT"], dtype=float),
             "mx": digits[:, 0], "my": digits[:, 1], "mz": digits[:, 2], "time_s": tidx * dt}
    settings = {"seed": seed, "ranges": rlist, "samples_per_level": samples_per_level, "noise_nT": noise_nT,
                "disturbance_nT": disturbance_nT, "disturbance_tau_s": disturbance_tau_s, "settle_s": settle_s,
                "nonlinearity": nonlinearity,
                "residual_max_nT": res_max, "coil_accuracy_nT": acc,
                "levels_nT": {str(r): [float(v) for v in lev_src[r]] for r in rlist},
                "defaults_used": list(defaults_used)}
    return SimulatedGroundCampaign(profile=prof, setups=ks, table=table, truth={r: tru[r] for r in rlist},
                                   offsets_nT={r: np.asarray(offs[r], dtype=float) for r in rlist},
                                   residual_nT=resid, settings=settings)

