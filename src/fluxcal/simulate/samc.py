"""Simulator of SAM-C in-flight calibration events (seed paper, section 3.1), with known truth.

Each event is one run of coil A and then one of coil B.  The commanded current is the
paper's waveform: a 1 Hz triangle wave at full amplitude for 10 s that then decays linearly to
zero over 8 s, sampled at 32 Hz (576 samples per run), amplitude up to 2.6 A.  The magnetometer
reads, in its own (sensor-mirror) frame,

    b(t) = R_true · B_coil(r_true) · I(t) / I_ref + b_natural(t) + noise,   quantized

with ``B_coil`` from :mod:`fluxcal.coils`, the natural (lunar + solar-wind) field of 5-10 nT
with slow sinusoidal variations and a random walk, Gaussian sensor noise, and quantization to
the range-0 resolution.  The true alignment drifts with a first-order thermal response to the
day/night (sunlit/eclipse) cycle of the orbit and may jump by a small random amount after each
eclipse.  Everything is drawn from one seeded :class:`numpy.random.Generator`.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fluxcal.errors import InputError
from fluxcal.inflight.model import coil_fields, resolve_profile
from fluxcal.io import atomic_write
from fluxcal.simulate._truth import rotation_truth

__all__ = ["SamcSimulation", "SamcTruth", "samc_waveform", "simulate_samc", "thermal_response"]


def samc_waveform(amplitude_A: float = 2.6, rate_Hz: float = 32.0, frequency_Hz: float = 1.0, flat_s: float = 10.0,
                  decay_s: float = 8.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The SAM-C current waveform (section 3.1).

    Returns
    -------
    t : ndarray, shape (n,), s
        Sample times from 0 (``n = rate × (flat + decay)``, 576 by default).
    current : ndarray, shape (n,), A
        ``amplitude × envelope(t) × tri(t)`` with ``tri`` a unit 1 Hz triangle starting at 0
        and rising, and ``envelope`` 1 for ``t < flat_s`` then falling linearly to 0.
    """
    n = round(rate_Hz * (flat_s + decay_s))
    t = np.arange(n) / rate_Hz
    tri = (2.0 / np.pi) * np.arcsin(np.sin(2.0 * np.pi * frequency_Hz * t))
    env = np.clip(1.0 - (t - flat_s) / decay_s, 0.0, 1.0)
    return t, amplitude_A * env * tri


def thermal_response(t_s: NDArray[np.float64], period_s: float, eclipse_fraction: float, tau_s: float,
                     ) -> NDArray[np.float64]:
    """Normalized mast temperature in [-1, 1]: first-order response to sunlit (+1) / eclipse (−1).

    The orbit is sunlit for phases ``[0, 1 − eclipse_fraction)`` and in eclipse for the rest;
    the periodic steady state is used and scaled so its extremes are exactly ±1.
    """
    f = 1.0 - eclipse_fraction
    t1, t2 = f * period_s, eclipse_fraction * period_s
    e1, e2 = np.exp(-t1 / tau_s), np.exp(-t2 / tau_s)
    # steady state: T(0) = T_min (eclipse exit), T(t1) = T_max (eclipse entry)
    tmin = (-(1 - e2) + e2 * (1 - e1)) / (1 - e1 * e2)
    tmax = 1 + (tmin - 1) * e1
    ph = np.mod(np.asarray(t_s, dtype=float), period_s)
    day = ph < t1
    temp = np.where(day, 1 + (tmin - 1) * np.exp(-ph / tau_s), -1 + (tmax + 1) * np.exp(-(ph - t1) / tau_s))
    mid, half = 0.5 * (tmax + tmin), 0.5 * (tmax - tmin)
    return (temp - mid) / half


@dataclass(frozen=True)
class SamcTruth:
    """The truth of a simulation.

    Attributes
    ----------
    labels : ndarray of int, shape (E,)
    time_s : ndarray, shape (E,), s
        Mid-time of each event.
    angles_deg : ndarray, shape (E, 3), deg
        True (Δα, Δβ, Δγ) deviation from the nominal attitude, per event.
    offset_m : ndarray, shape (E, 3), m
        True (Δx, Δy, Δz) deviation from the nominal position.
    natural_nT : ndarray, shape (E, 3), nT
        The natural field at the start of each event (magnetometer frame).
    thermal : ndarray, shape (E,)
        Normalized mast temperature in [-1, 1].
    jumps_deg : ndarray, shape (E, 3)
        Accumulated post-eclipse jumps included in ``angles_deg``.
    """

    labels: NDArray[np.int64]
    time_s: NDArray[np.float64]
    angles_deg: NDArray[np.float64]
    offset_m: NDArray[np.float64]
    natural_nT: NDArray[np.float64]
    thermal: NDArray[np.float64]
    jumps_deg: NDArray[np.float64]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready truth."""
        return {"event": self.labels.tolist(), "time_s": self.time_s.tolist(),
                "alpha_deg": self.angles_deg[:, 0].tolist(), "beta_deg": self.angles_deg[:, 1].tolist(),
                "gamma_deg": self.angles_deg[:, 2].tolist(), "dx_m": self.offset_m[:, 0].tolist(),
                "dy_m": self.offset_m[:, 1].tolist(), "dz_m": self.offset_m[:, 2].tolist(),
                "thermal": self.thermal.tolist()}


@dataclass(frozen=True)
class SamcSimulation:
    """Simulated SAM-C events: the EVENTS.csv columns and the truth.

    Attributes
    ----------
    columns : dict of str to ndarray
        ``event, coil, time_s, current_A, bx, by, bz`` and ``utc`` (datetime64[ns]); empty for a
        simulation made with ``simulate_samc(..., lazy=True)``, whose samples are generated block
        by block (:meth:`iter_blocks`) when written.
    truth : SamcTruth
    config : dict
        The simulation settings (seed included).
    """

    columns: dict[str, NDArray[Any]] = field(repr=False)
    truth: SamcTruth
    config: dict[str, Any]
    _blocks: Any = field(default=None, repr=False, compare=False)

    @property
    def b(self) -> NDArray[np.float64]:
        """Readings, shape (N, 3), nT."""
        c = self.columns
        return np.stack([c["bx"], c["by"], c["bz"]], axis=1)

    @property
    def n_samples(self) -> int:
        """Number of samples (rows of EVENTS.csv)."""
        if self._blocks is not None:
            return int(self._blocks.n_samples)
        return int(np.asarray(self.columns["time_s"]).shape[0])

    def iter_blocks(self, block: int = 1 << 16) -> Iterator[dict[str, NDArray[Any]]]:
        """The columns in consecutive blocks (of about ``block`` samples; whole events when lazy)."""
        if self._blocks is not None:
            yield from self._blocks(block)
            return
        c = self.columns
        n = self.n_samples
        for lo in range(0, n, block):
            sl = slice(lo, min(lo + block, n))
            yield {k: v[sl] for k, v in c.items()}

    def write_csv(self, path: str | os.PathLike[str], utc: bool = True, block: int = 1 << 16,
                  on_block: Callable[[int], object] | None = None) -> None:
        """Write EVENTS.csv (CONTRACT section 4; with the optional ``utc`` column), atomically.

        Rows are formatted and written a block at a time, so neither the text nor (for a lazy
        simulation) the samples ever exist whole in memory.  ``on_block(n)`` is called after each
        block with its number of samples (a progress bar's update; the total is :attr:`n_samples`).
        """
        names = ["event", "coil", "time_s", "current_A", "bx", "by", "bz"] + (["utc"] if utc else [])
        with atomic_write(path) as fh:
            csv.writer(fh, lineterminator="\n").writerow(names)
            for c in self.iter_blocks(block):
                cols = [c["event"].astype(str), c["coil"].astype(str), np.char.mod("%.5f", c["time_s"]),
                        np.char.mod("%.6f", c["current_A"]), np.char.mod("%.4f", c["bx"]),
                        np.char.mod("%.4f", c["by"]), np.char.mod("%.4f", c["bz"])]
                if utc:
                    cols.append(np.char.add(np.datetime_as_string(c["utc"], unit="ms"), "Z"))
                fh.write("\n".join(map(",".join, zip(*(col.tolist() for col in cols)))))
                fh.write("\n")
                if on_block is not None:
                    on_block(len(cols[0]))


def _waveform_key(prof: Any, wf: dict, key: str) -> float:
    """``[samc_waveform] key`` of the profile: a positive finite number, refused when missing (no default)."""
    v = wf.get(key)
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(float(v)) and float(v) > 0
    if not ok:
        raise InputError(prof.source or prof.name, f"key 'samc_waveform.{key}'",
                         "a positive number (the instrument's own coil waveform: none is assumed)",
                         "it is missing" if v is None else repr(v))
    return float(v)


def simulate_samc(n_events: int = 60, seed: int = 0, profile: Any = "selene-lmag", current_A: float | None = None,
                  noise_nT: float | None = None, spacing_s: float = 600.0, orbit_period_s: float = 7080.0,
                  eclipse_fraction: float = 0.35, thermal_tau_s: float = 900.0,
                  offset_deg: tuple[float, float, float] = (0.05, -0.1, 0.08),
                  drift_pp_deg: tuple[float, float, float] = (0.1, 0.3, 0.1),
                  offset_m: tuple[float, float, float] = (0.01, 0.0, -0.02),
                  jump_probability: float = 0.3, jump_sigma_deg: float = 0.02,
                  natural_range_nT: tuple[float, float] = (5.0, 10.0), natural_variation_nT: float = 0.3,
                  natural_walk_nT_per_sqrt_s: float = 0.005, quantization_nT: float | None = None,
                  coils: tuple[str, ...] = ("A", "B"), gap_s: float = 2.0,
                  start_utc: str = "2008-01-01T00:00:00", lazy: bool = False) -> SamcSimulation:
    """Simulate ``n_events`` SAM-C calibration events.

    Parameters
    ----------
    n_events : int
        Number of events (each one run per coil).
    seed : int
        Seed of the random generator (all randomness).
    profile : str, path or InstrumentProfile
        Instrument: coils, nominal position and attitude, waveform, range-0 resolution.
    current_A : float, optional
        Waveform amplitude (default the profile's ``samc_waveform.flight_current_A``, 2.6 A);
        must not exceed the coils' limit.
    noise_nT : float, optional
        Sensor noise, one standard deviation per component (default the profile's
        ``noise_level_nT``, 0.1 nT of Table 1).
    spacing_s : float
        Time between event starts, s.
    orbit_period_s, eclipse_fraction, thermal_tau_s : float
        Orbit (about 118 min at 100 km), eclipse fraction, mast thermal time constant.
    offset_deg : tuple of 3 floats
        Mean true angle deviation (Δα, Δβ, Δγ), deg.
    drift_pp_deg : tuple of 3 floats
        Peak-to-peak thermal drift of each angle over an orbit, deg.
    offset_m : tuple of 3 floats
        True position deviation (Δx, Δy, Δz), m.
    jump_probability, jump_sigma_deg : float
        Chance of a jump at each eclipse exit and its size (per angle, deg).
    natural_range_nT : (float, float)
        Range of the natural field magnitude, nT (random direction per event).
    natural_variation_nT : float
        Amplitude of each of three slow sinusoids (periods 30-600 s) per component, nT.
    natural_walk_nT_per_sqrt_s : float
        Random-walk (red-noise) strength of the natural field, nT/√s.
    quantization_nT : float, optional
        Quantization step (default the profile's range-0 resolution, 0.002 nT); 0 = none.
    coils : tuple of str
        Coils run in each event, in order.
    gap_s : float
        Gap between the runs of one event, s.
    start_utc : str
        ISO 8601 UTC of ``time_s = 0``.
    lazy : bool
        Generate the samples only when written (:meth:`SamcSimulation.write_csv`), a few events
        at a time, in bounded memory; the same draws, so the same file.  ``columns`` is then empty.

    Returns
    -------
    SamcSimulation
    """
    prof = resolve_profile(profile).require("coils", "mounting", "samc_waveform", command="simulate samc")
    wf = prof.section("samc_waveform")
    lim = min(s.max_current_A for s in prof.coils.values())
    amp = float(wf.get("flight_current_A", lim)) if current_A is None else float(current_A)
    for c in coils:
        if c not in prof.coils:
            raise InputError("--coils", None, f"coils among {', '.join(sorted(prof.coils))}", repr(c))
        if abs(amp) > prof.coils[c].max_current_A * (1 + 1e-12):
            raise InputError("--current", None, f"at most coil {c}'s limit of {prof.coils[c].max_current_A:g} A",
                             f"{amp:g} A")
    if n_events < 1:
        raise InputError("--events", None, "at least 1 event", repr(n_events))
    if noise_nT is None and prof.noise_level_nT is None:
        raise InputError("--noise-nT", None, f"a noise level (the profile {prof.name!r} has no noise_level_nT)",
                         "none given")
    sigma = float(prof.noise_level_nT if noise_nT is None else noise_nT)
    q = float(prof.ranges[min(prof.ranges)].resolution_nT) if quantization_nT is None else float(quantization_nT)
    rng = np.random.default_rng(seed)
    shape = [_waveform_key(prof, wf, k) for k in ("frequency_Hz", "flat_s", "decay_s")]  # the profile's, never SELENE's
    tw, iw = samc_waveform(amp, prof.sampling_rate_Hz, *shape)
    run_len = tw[-1] + 1.0 / prof.sampling_rate_Hz
    nc = len(coils)
    t0 = np.arange(n_events) * float(spacing_s)
    tmid = t0 + 0.5 * (nc * run_len + (nc - 1) * gap_s)
    # true alignment per event
    therm = thermal_response(tmid, orbit_period_s, eclipse_fraction, thermal_tau_s)
    exits = np.floor(tmid / orbit_period_s).astype(np.int64)        # eclipse exits passed (one per orbit)
    n_orbits = int(exits.max()) + 1
    jumps = rng.normal(0.0, jump_sigma_deg, (n_orbits, 3)) * (rng.random((n_orbits, 1)) < jump_probability)
    jumps[0] = 0.0
    cum = np.cumsum(jumps, axis=0)[exits]
    angles = np.asarray(offset_deg, float) + 0.5 * np.asarray(drift_pp_deg, float) * therm[:, None] + cum
    offs = np.broadcast_to(np.asarray(offset_m, float), (n_events, 3)).copy()
    r = rotation_truth(np.radians(angles + np.asarray(prof.attitude_deg, float)))  # independent of inflight.model
    fns = coil_fields(prof, coils)
    pts = np.asarray(prof.position_m, float) + offs
    # natural field: random direction, magnitude in range, slow sinusoids + random walk
    u = rng.normal(size=(n_events, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    b0 = u * rng.uniform(*natural_range_nT, (n_events, 1))
    per = rng.uniform(30.0, 600.0, (n_events, 3, 3))                  # (event, component, sinusoid)
    pha = rng.uniform(0, 2 * np.pi, (n_events, 3, 3))
    gen = _SamcBlocks(n_events=n_events, nc=nc, tw=tw, iw=iw, gap=run_len + gap_s, t0=t0, coils=tuple(coils),
                      bm=[np.einsum("eij,ej->ei", r, fns[c](pts)[0]) for c in coils],   # per ampere, mag frame
                      b0=b0, per=per, pha=pha, variation=natural_variation_nT,
                      walk=natural_walk_nT_per_sqrt_s / np.sqrt(prof.sampling_rate_Hz)
                      if natural_walk_nT_per_sqrt_s > 0 else 0.0,
                      sigma=sigma, q=q, utc0=np.datetime64(start_utc.rstrip("Z"), "ns"),
                      state=rng.bit_generator.state)
    cols = {} if lazy else gen.samples(0, n_events, rng, rng, None)[0]
    truth = SamcTruth(labels=np.arange(n_events), time_s=tmid, angles_deg=angles, offset_m=offs, natural_nT=b0,
                      thermal=therm, jumps_deg=cum)
    config = {"n_events": n_events, "seed": seed, "instrument": prof.name, "current_A": amp, "noise_nT": sigma,
              "spacing_s": spacing_s, "orbit_period_s": orbit_period_s, "eclipse_fraction": eclipse_fraction,
              "thermal_tau_s": thermal_tau_s, "offset_deg": list(offset_deg), "drift_pp_deg": list(drift_pp_deg),
              "offset_m": list(offset_m), "jump_probability": jump_probability, "jump_sigma_deg": jump_sigma_deg,
              "natural_range_nT": list(natural_range_nT), "natural_variation_nT": natural_variation_nT,
              "natural_walk_nT_per_sqrt_s": natural_walk_nT_per_sqrt_s, "quantization_nT": q,
              "coils": list(coils), "gap_s": gap_s, "start_utc": start_utc}
    return SamcSimulation(columns=cols, truth=truth, config=config, _blocks=gen if lazy else None)



@dataclass(frozen=True)
class _SamcBlocks:
    """The samples of :func:`simulate_samc` for a range of events, with the draws of one pass.

    ``state`` is the generator's state where the random walk's steps begin; all steps are drawn
    before all the sensor noise, so a block-wise pass runs one generator for the steps and a
    second one, advanced past every step, for the noise.  The walk's cumulative sum carries
    from block to block; every other term is elementwise.
    """

    n_events: int
    nc: int
    tw: NDArray[np.float64]
    iw: NDArray[np.float64]
    gap: float
    t0: NDArray[np.float64]
    coils: tuple[str, ...]
    bm: list[NDArray[np.float64]]
    b0: NDArray[np.float64]
    per: NDArray[np.float64]
    pha: NDArray[np.float64]
    variation: float
    walk: float
    sigma: float
    q: float
    utc0: Any
    state: dict[str, Any]

    @property
    def n_samples(self) -> int:
        return self.n_events * self.nc * self.tw.size

    def samples(self, e0: int, e1: int, steps_rng: np.random.Generator, noise_rng: np.random.Generator,
                carry: NDArray[np.float64] | None) -> tuple[dict[str, NDArray[Any]], NDArray[np.float64] | None]:
        """Columns of events ``e0 .. e1 - 1`` and the walk's cumulative sum at their last sample."""
        nw, nc, ne = self.tw.size, self.nc, e1 - e0
        ns = ne * nc * nw
        ev = np.repeat(np.arange(e0, e1), nc * nw)
        coil_idx = np.tile(np.repeat(np.arange(nc), nw), ne)
        t_local = np.tile(self.tw, ne * nc) + coil_idx * self.gap
        t_abs = self.t0[ev] + t_local
        cur = np.tile(self.iw, ne * nc)
        b = np.empty((ns, 3))
        for ci in range(nc):
            sel = coil_idx == ci
            b[sel] = self.bm[ci][ev[sel]] * cur[sel, None]
        for comp in range(3):
            var = np.zeros(ns)
            for k in range(3):
                var += np.sin(2 * np.pi * t_local / self.per[ev, comp, k] + self.pha[ev, comp, k])
            b[:, comp] += self.b0[ev, comp] + self.variation * var
        if self.walk > 0:
            steps = steps_rng.normal(0.0, self.walk, (ns, 3))
            cum = np.cumsum(steps if carry is None else np.concatenate([carry[None], steps]), axis=0)
            cum = cum if carry is None else cum[1:]
            first = np.flatnonzero(np.r_[True, np.diff(ev) != 0])
            b += cum - np.repeat(cum[first] - steps[first], np.diff(np.r_[first, ns]), axis=0)
            carry = cum[-1].copy()
        b += noise_rng.normal(0.0, self.sigma, (ns, 3))
        if self.q > 0:
            b = np.round(b / self.q) * self.q
        utc = self.utc0 + np.round(t_abs * 1e9).astype("timedelta64[ns]")
        cols = {"event": ev.astype(np.int64), "coil": np.array(self.coils, dtype=object)[coil_idx], "time_s": t_abs,
                "current_A": cur, "bx": b[:, 0], "by": b[:, 1], "bz": b[:, 2], "utc": utc}
        return cols, carry

    def __call__(self, block: int = 1 << 16) -> Iterator[dict[str, NDArray[Any]]]:
        """All columns, whole events at a time (about ``block`` samples per block)."""
        steps_rng = np.random.Generator(np.random.PCG64())
        steps_rng.bit_generator.state = self.state
        noise_rng = np.random.Generator(np.random.PCG64())
        noise_rng.bit_generator.state = self.state
        per_event = self.nc * self.tw.size
        step = max(1, block // per_event)
        if self.walk > 0:  # advance the noise generator past every step of the walk
            for e in range(0, self.n_events, step):
                noise_rng.normal(0.0, self.walk, ((min(e + step, self.n_events) - e) * per_event, 3))
        carry = None
        for e0 in range(0, self.n_events, step):
            cols, carry = self.samples(e0, min(e0 + step, self.n_events), steps_rng, noise_rng, carry)
            yield cols
