"""Coverage of the demo's calibration-only sigma over demo seeds (issue 24, item 7).

One demo run shares ONE draw of the calibration errors (sensitivities, angles, offsets, the
in-flight alignment) over its whole telemetry day, so the report's within-run statistic, the
standard deviation over the samples of ``(L1 − seen) / σ_calibration`` (``seen`` the true field
plus the simulated sensor noise, ``σ_calibration`` the L1's ``B_sc_sigma``), is not a coverage
test: it measures how the error's pattern varies over the day against the sigma's, and it
subtracts the error's mean.  The coverage test repeats the demo over seeds (each seed a new
calibration draw) and standardizes, per run, the calibration-only error of a few well-separated
60-s blocks: ``z = mean(L1 − seen) / mean(σ_calibration)`` over the block (the calibration error
is constant over a minute to far better than its sigma; the mean also removes the
quantization's white part).  Across runs ``z`` has standard deviation 1 and ``|z| < 1`` in
68.3 % of them when the sigma is honest.

:func:`demo_sigma_run` runs the demo's steps (no report, no figures) for one seed in a
temporary folder; :func:`demo_sigma_table` aggregates runs.  Run
``python -m fluxcal.demo_sigma --seeds 30 [--full] [--workers 2]`` for the table
(a quick run costs about 25 s of CPU).

:func:`demo_sigma_terms_run` splits one run's calibration-only error by term (:data:`TERMS`: each term
swapped for the simulators' truth, each term's own sigma from the chain) and
:func:`demo_sigma_terms_lines` tabulates the per-term pulls over runs
(``python -m fluxcal.demo_sigma --terms --seeds 120 [--save runs.jsonl]``; with ``--save`` the same
runs' coverage statistics go to ``runs_coverage.jsonl``, which ``--save`` without ``--terms`` reads).
The split found the quick demo's range-1 z shortfall in the in-flight alignment trend's sigma
(:func:`fluxcal.inflight.series.unresolved_variance`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["TERMS", "DemoSigmaRun", "DemoSigmaTable", "DemoSigmaTerms", "demo_sigma_run", "demo_sigma_table",
           "demo_sigma_terms_lines", "demo_sigma_terms_run", "rms_interval", "select_blocks"]

BLOCK_S = 60.0
BLOCKS_PER_RANGE = {0: 8, 1: 2}


@dataclass(frozen=True)
class DemoSigmaRun:
    """The calibration-only error of one demo run against its calibration-only sigma.

    Attributes
    ----------
    seed : int
        The demo's seed.
    quick : bool
        Quick demo (3 h of telemetry) or full (24 h).
    block_range : ndarray, shape (K,), int
        Measurement range of each standardized block.
    block_start_s : ndarray, shape (K,), s
        Start of each block from the start of the telemetry day.
    z : ndarray, shape (K, 3)
        Per block and spacecraft-frame component, the block's mean calibration-only error
        ``mean(L1 − seen)`` over its sigma: ``sqrt(mean(B_sc_sigma²) − var(L1 − seen))``, the
        reported variance less the error's white variance within the block (which the block mean
        averages away; quantization, which ``B_sc_sigma`` includes); dimensionless, sign L1 minus
        truth.
    z_sample : ndarray, shape (K, 3)
        ``(L1 − seen) / B_sc_sigma`` at the block's middle sample: the per-sample claim itself.
    sigma_nT : ndarray, shape (K, 3), nT
        Mean calibration-only sigma (``B_sc_sigma``) of each block.
    within_run_std : ndarray, shape (3,)
        The report's statistic: std over all good samples of ``(L1 − seen) / B_sc_sigma``.
    white_nT : ndarray, shape (3,), nT
        RMS over the blocks of the within-block std of ``L1 − seen`` (quantization and whatever
        else is white: the part the block means remove).
    """

    seed: int
    quick: bool
    block_range: np.ndarray
    block_start_s: np.ndarray
    z: np.ndarray
    z_sample: np.ndarray
    sigma_nT: np.ndarray
    within_run_std: np.ndarray
    white_nT: np.ndarray


def select_blocks(good: np.ndarray, range_index: np.ndarray, m: int, per_range: dict[int, int] | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The well-separated blocks of :func:`block_pulls`: block numbers and their ranges.

    Parameters
    ----------
    good : ndarray, shape (N,), bool
        Good samples.
    range_index : ndarray, shape (N,), int
        Measurement range per sample.
    m : int
        Samples per block (blocks are ``[k m, (k + 1) m)``; they qualify when every sample is good and
        in one range).
    per_range : dict of int to int, optional
        Blocks per range, spread evenly over that range's qualifying blocks (default
        :data:`BLOCKS_PER_RANGE`).

    Returns
    -------
    idx : ndarray, shape (K,), int
        Block numbers (sample ``k m`` starts block ``k``), by range then time.
    rng : ndarray, shape (K,), int
        Range of each block.
    """
    per_range = BLOCKS_PER_RANGE if per_range is None else per_range
    nb = good.shape[0] // m
    g = good[: nb * m].reshape(nb, m)
    r = range_index[: nb * m].reshape(nb, m)
    ok = g.all(axis=1) & (r == r[:, :1]).all(axis=1)
    sel: list[int] = []
    rng: list[int] = []
    for rr, k in sorted(per_range.items()):
        q = np.flatnonzero(ok & (r[:, 0] == rr))
        if q.size == 0:
            continue
        pick = np.unique(q[np.round(np.linspace(0, q.size - 1, min(k, q.size))).astype(int)])
        sel += pick.tolist()
        rng += [rr] * pick.size
    return np.asarray(sel, int), np.asarray(rng, int)


def block_pulls(err: np.ndarray, sigma: np.ndarray, good: np.ndarray, range_index: np.ndarray, rate_Hz: float,
                block_s: float = BLOCK_S, per_range: dict[int, int] | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Standardized block-mean errors of well-separated blocks.

    Parameters
    ----------
    err : ndarray, shape (N, 3), nT
        Calibration-only error ``L1 − seen`` per sample, spacecraft frame.
    sigma : ndarray, shape (N, 3), nT
        Calibration-only one-sigma (``B_sc_sigma``) per sample.
    good : ndarray, shape (N,), bool
        Good samples (quality 0).
    range_index : ndarray, shape (N,), int
        Measurement range per sample.
    rate_Hz : float
        Sampling rate.
    block_s : float
        Block length (s); blocks lie on the grid ``k * block_s`` and qualify when every sample is
        good and in one range.
    per_range : dict of int to int, optional
        Number of blocks per range, spread evenly over that range's qualifying blocks
        (default :data:`BLOCKS_PER_RANGE`).

    Returns
    -------
    rng : ndarray, shape (K,), int
        Range of each block.
    start_s : ndarray, shape (K,), s
        Block starts.
    z : ndarray, shape (K, 3)
        ``mean(err) / sqrt(mean(sigma²) − var(err))`` per block (the variance within the block
        removed from the reported one, as the mean removes it from the error).
    z_sample : ndarray, shape (K, 3)
        ``err / sigma`` at the middle sample of each block.
    sig : ndarray, shape (K, 3), nT
        ``sqrt(mean(sigma²))`` per block.
    white : ndarray, shape (K, 3), nT
        Within-block std of ``err``.
    """
    m = round(block_s * rate_Hz)
    nb = err.shape[0] // m
    idx, rng_arr = select_blocks(good, range_index, m, per_range)
    e = err[: nb * m].reshape(nb, m, 3)[idx]
    s = sigma[: nb * m].reshape(nb, m, 3)[idx]
    var = np.mean(s ** 2, axis=1)
    white = e.var(axis=1)
    sys = np.sqrt(np.maximum(var - white, 0.01 * var))
    return (rng_arr, idx * m / rate_Hz, e.mean(axis=1) / sys, e[:, m // 2] / s[:, m // 2],
            np.sqrt(var), np.sqrt(white))


def demo_sigma_run(seed: int, quick: bool = True) -> DemoSigmaRun:
    """Run the demo's experiments for one seed (no report) and standardize its calibration-only error.

    Parameters
    ----------
    seed : int
        The demo's seed (``fluxcal demo --seed``).
    quick : bool
        The quick demo (``--quick``: 3 h of telemetry) or the full one (24 h).

    Returns
    -------
    DemoSigmaRun
    """
    ctx, got = _run_steps(seed, quick)
    return _coverage_run(seed, quick, ctx.parts["l1"], got["seen"], ctx.profile.sampling_rate_Hz)


def _coverage_run(seed: int, quick: bool, l1: Any, seen: np.ndarray, rate_Hz: float) -> DemoSigmaRun:
    """:class:`DemoSigmaRun` of an L1 (:class:`fluxcal.pipeline.l1.L1Data`) against the field seen (N, 3), nT."""
    err = l1.b_sc - seen
    good = l1.good & np.isfinite(err).all(axis=1) & np.isfinite(l1.sigma_sc).all(axis=1)
    within = np.std(err[good] / l1.sigma_sc[good], axis=0)
    rng, start, z, zs, sig, white = block_pulls(err, l1.sigma_sc, good, l1.range_index, rate_Hz)
    return DemoSigmaRun(seed, quick, rng, start, z, zs, sig, within, np.sqrt(np.mean(white ** 2, axis=0)))


def rms_interval(n: int, level: float = 0.95) -> tuple[float, float]:
    """Central interval of the rms of ``n`` independent standard normal values.

    ``sqrt(chi2_n / n)`` at ``(1 ± level) / 2``: where the rms over ``n`` runs of an honest pull lies.
    """
    from scipy.stats import chi2

    a = (1.0 - level) / 2.0
    return float(np.sqrt(chi2.ppf(a, n) / n)), float(np.sqrt(chi2.ppf(1.0 - a, n) / n))


@dataclass(frozen=True)
class DemoSigmaTable:
    """Coverage of the calibration-only sigma over runs, per range and spacecraft-frame component.

    Attributes
    ----------
    runs : int
        Number of demo runs (seeds).
    ranges : tuple of int
        The ranges with blocks.
    rms : ndarray, shape (R, 3)
        RMS over runs and blocks of ``z`` (1 when the sigma is honest).
    mean : ndarray, shape (R, 3)
        Mean of ``z`` (0 when the calibration is unbiased).
    coverage : ndarray, shape (R, 3)
        Fraction of ``|z| < 1`` over runs and blocks (0.683 when honest).
    rms_sample : ndarray, shape (R, 3)
        RMS over runs and blocks of ``z_sample`` (the per-sample pull at each block's middle).
    coverage_sample : ndarray, shape (R, 3)
        Fraction of ``|z_sample| < 1``.
    rms_one_block : ndarray, shape (R, 3)
        RMS over runs of the first block of the range only (independent runs: its 95 % interval
        is :func:`rms_interval` of ``runs``; the pooled rms is tighter by at most the number of
        blocks, as the blocks of one run share the calibration draw).
    within_run_std : ndarray, shape (runs, 3)
        The report's within-run statistic of every run.
    sigma_nT : ndarray, shape (R, 3), nT
        Mean calibration-only sigma of the blocks.
    white_nT : ndarray, shape (3,), nT
        Mean within-block white part of the error.
    """

    runs: int
    ranges: tuple[int, ...]
    rms: np.ndarray
    mean: np.ndarray
    coverage: np.ndarray
    rms_sample: np.ndarray
    coverage_sample: np.ndarray
    rms_one_block: np.ndarray
    within_run_std: np.ndarray
    sigma_nT: np.ndarray
    white_nT: np.ndarray

    def lines(self, quote: float = 1.30) -> list[str]:
        """The table as text: one row per range and component, then the within-run statistic."""
        lo, hi = rms_interval(self.runs)
        c = 0.6827
        half = 1.96 * np.sqrt(c * (1 - c) / self.runs)
        out = [f"# {self.runs} runs; 95 % interval for one block's rms over runs {lo:.2f}-{hi:.2f}; "
               f"coverage of independent runs 0.683 +- {half:.2f} (blocks of one run are correlated)",
               "range  axis  rms(z)  rms(z, block 1)  mean(z)  coverage  rms(z_sample)  coverage_sample  "
               "sigma_cal (nT)"]
        for i, r in enumerate(self.ranges):
            for a, ax in enumerate("xyz"):
                out.append(f"{r:5d}  {ax:>4}  {self.rms[i, a]:6.2f}  {self.rms_one_block[i, a]:15.2f}  "
                           f"{self.mean[i, a]:7.2f}  {self.coverage[i, a]:8.2f}  {self.rms_sample[i, a]:13.2f}  "
                           f"{self.coverage_sample[i, a]:15.2f}  {self.sigma_nT[i, a]:14.4f}")
        out.append("within-run std of (L1 - seen)/B_sc_sigma over the runs (the report's row): "
                   "axis  median  10%  90%  min  max  fraction >= " + f"{quote:.2f} (rounded to 2 decimals)")
        w = self.within_run_std
        for a, ax in enumerate("xyz"):
            p = np.percentile(w[:, a], [50, 10, 90])
            out.append(f"  {ax}  {p[0]:.2f}  {p[1]:.2f}  {p[2]:.2f}  {w[:, a].min():.2f}  {w[:, a].max():.2f}  "
                       f"{np.mean(np.round(w[:, a], 2) >= quote):.2f}")
        out.append("white part of L1 - seen within 60-s blocks (nT): "
                   + " ".join(f"{v:.4f}" for v in self.white_nT))
        return out


def demo_sigma_table(runs: list[DemoSigmaRun]) -> DemoSigmaTable:
    """Aggregate demo runs into the coverage table (:class:`DemoSigmaTable`)."""
    ranges = tuple(sorted({int(r) for run in runs for r in run.block_range}))
    shape = (len(ranges), 3)
    rms, mean, cov, rms_s, cov_s, one, sig = (np.full(shape, np.nan) for _ in range(7))
    for i, r in enumerate(ranges):
        z = np.concatenate([run.z[run.block_range == r] for run in runs])
        first = np.array([run.z[run.block_range == r][0] for run in runs if np.any(run.block_range == r)])
        rms[i] = np.sqrt(np.mean(z ** 2, axis=0))
        mean[i] = z.mean(axis=0)
        cov[i] = np.mean(np.abs(z) < 1.0, axis=0)
        zs = np.concatenate([run.z_sample[run.block_range == r] for run in runs])
        rms_s[i] = np.sqrt(np.mean(zs ** 2, axis=0))
        cov_s[i] = np.mean(np.abs(zs) < 1.0, axis=0)
        one[i] = np.sqrt(np.mean(first ** 2, axis=0))
        sig[i] = np.concatenate([run.sigma_nT[run.block_range == r] for run in runs]).mean(axis=0)
    return DemoSigmaTable(len(runs), ranges, rms, mean, cov, rms_s, cov_s, one,
                          np.array([run.within_run_std for run in runs]), sig,
                          np.mean([run.white_nT for run in runs], axis=0))


# ------------------------------------------------------------------------------ per-term decomposition
TERMS: tuple[str, ...] = ("offset", "temperature", "sensitivity", "matrix", "alignment", "quantization")
"""The calibration terms of the SELENE chain ``B_sc = R(t)ᵀ Mx (A d − B_offset(T))``, in the order of
:attr:`DemoSigmaTerms.error_nT`: the zero offset at the reference temperature, its temperature model
(offset and sensitivity slopes), the sensitivities ``A``, the matrix ``Mx = Cε⁻¹`` (sensor angles), the
in-flight alignment ``R(t)``, and the 16-bit quantization (with the sensor noise's part that a block
mean leaves)."""


@dataclass(frozen=True)
class DemoSigmaTerms:
    """One demo run's calibration-only error split into its terms, each against its own sigma.

    Each term's error is the change of the calibrated field when that term alone is replaced by the
    simulators' truth (the chain is linear in each term to far better than the sigmas, so the terms add
    up to the total error; :attr:`closure_nT` is what is left).

    Attributes
    ----------
    seed : int
    quick : bool
    block_range : ndarray, shape (K,), int
        The blocks of :func:`select_blocks` (the same as :class:`DemoSigmaRun`'s).
    block_start_s : ndarray, shape (K,), s
    error_nT : ndarray, shape (T, K, 3), nT
        Per term of :data:`TERMS`, the block-mean spacecraft-frame error that term causes (sign:
        L1 minus truth); ``quantization`` is the fully true chain's block mean minus ``seen``.
    sigma_nT : ndarray, shape (T, K, 3), nT
        Per term, the block's rms of the one-sigma that the pipeline gives that term alone
        (``temperature`` has none: the chain carries no covariance of the temperature model).
    total_error_nT : ndarray, shape (K, 3), nT
        Block mean of ``L1 − seen`` (the L1 file's ``B_sc``).
    total_sigma_nT : ndarray, shape (K, 3), nT
        ``sqrt(mean(B_sc_sigma²))`` over the block (the L1 file's).
    closure_nT : ndarray, shape (K, 3), nT
        ``total_error_nT`` minus the sum of the terms' errors.
    param_names : tuple of str
        Names of the scalar calibration parameters in :attr:`param_pull`.
    param_pull : ndarray, shape (P,)
        ``(estimate − truth) / sigma`` of each parameter as written in the calibration documents:
        ``A{r}{axis}`` (RESULT.json's sensitivity of range r), ``phi_x`` .. ``theta_z`` (its average
        sensor angles), ``off{r}{axis}`` (OFFSETS.json's offset and total ``offset_sigma_nT``),
        ``slope{r}{axis}`` (its full fit's temperature slope against its sigma; the truth is 0).
    slope_used : ndarray, shape (R, 3), bool
        Whether OFFSETS.json's temperature model carries a non-zero offset slope (range r, axis).
    align_pull : ndarray, shape (K, 3)
        ``(estimate − truth) / sigma`` of the alignment angles (α, β, γ) at each block's middle (the
        interpolated trend against the simulated mast).
    coverage : DemoSigmaRun or None
        The same run's coverage statistics (:func:`demo_sigma_run`'s, from the same L1).
    """

    seed: int
    quick: bool
    block_range: np.ndarray
    block_start_s: np.ndarray
    error_nT: np.ndarray
    sigma_nT: np.ndarray
    total_error_nT: np.ndarray
    total_sigma_nT: np.ndarray
    closure_nT: np.ndarray
    param_names: tuple[str, ...]
    param_pull: np.ndarray
    slope_used: np.ndarray
    align_pull: np.ndarray
    coverage: DemoSigmaRun | None = None


def _run_steps(seed: int, quick: bool, skip: tuple[str, ...] = ()) -> tuple[Any, dict[str, Any]]:
    """Run the demo's steps for one seed in a temporary folder; return the context and what the
    caller needs from the folder before it goes (the truth arrays, the L0, the documents)."""
    import json
    import os
    import tempfile
    from pathlib import Path

    from fluxcal.calibration.selene import load_calibration
    from fluxcal.demo import STEPS, _Ctx
    from fluxcal.pipeline.readers import iter_l0
    from fluxcal.profile import load_profile

    cwd = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="fluxcal-demo-sigma-") as tmp:
        try:
            os.chdir(tmp)  # as run_demo: the documents name their files relative to the demo folder
            ctx = _Ctx(Path("."), seed, quick, load_profile("selene-lmag"))
            for name, step in STEPS:
                if name not in skip:
                    step(ctx)
            got: dict[str, Any] = {}
            with np.load(ctx.inputs("telemetry") / "truth.npz") as f:
                got["seen"] = np.asarray(f["b_sc_seen_nT"], float)
            if skip:
                chunks = list(iter_l0(ctx.inputs("telemetry") / "selene_lmag_l0_day.cdf"))
                got["digits"] = np.concatenate([c.digits for c in chunks])
                got["range"] = np.concatenate([c.range for c in chunks])
                got["time_ns"] = np.concatenate([c.time_ns for c in chunks])
                got["temperature_C"] = np.concatenate([np.asarray(c.temperature_C, float) for c in chunks])
                got["cal"] = load_calibration(ctx.files["ground"], ctx.files["offsets"], ctx.files["alignment"],
                                              None, alignment_source="trend")
                got["ground"] = json.loads(Path(ctx.files["ground"]).read_text())
                got["offsets"] = json.loads(Path(ctx.files["offsets"]).read_text())
        finally:
            os.chdir(cwd)
    return ctx, got


def demo_sigma_terms_run(seed: int, quick: bool = True) -> DemoSigmaTerms:
    """Run the demo's experiments for one seed and split its calibration-only error by term.

    The SAM-C coil-model step is left out (nothing downstream of it enters the telemetry day; the
    other steps and their seeds are the demo's).  Parameters as :func:`demo_sigma_run`.

    Returns
    -------
    DemoSigmaTerms
    """
    from dataclasses import replace

    from fluxcal.profile import SENSOR_ANGLE_KEYS
    from fluxcal.simulate import c_epsilon_truth, rotation_truth
    from fluxcal.simulate.telemetry import NEVER, Alignment

    ctx, got = _run_steps(seed, quick, skip=("SAM-C coil models",))
    prof = ctx.profile
    l1 = ctx.parts["l1"]
    seen = got["seen"]
    err = l1.b_sc - seen
    good = l1.good & np.isfinite(err).all(axis=1) & np.isfinite(l1.sigma_sc).all(axis=1)
    m = round(BLOCK_S * prof.sampling_rate_Hz)
    idx, rng = select_blocks(good, l1.range_index, m)
    k = idx.size
    si = (idx[:, None] * m + np.arange(m)[None, :]).ravel()            # the blocks' samples, block by block
    counts, rr = got["digits"][si], got["range"][si]
    t_ns, temp = got["time_ns"][si], got["temperature_C"][si]

    sensor = got["cal"].sensor()
    stage = sensor.rotations[0]
    bare = replace(sensor, rotations=())
    # the truth: one physical sensor (Table 6 A, the average angles, Table 7 offsets, no temperature terms)
    a_t = {r: np.asarray(prof.ranges[r].sensitivity, float) for r in prof.ranges}
    o_t = {r: np.asarray(prof.ranges[r].offset_nT, float) for r in prof.ranges}
    ang_t = np.radians([prof.sensor_angles_deg[key] for key in SENSOR_ANGLE_KEYS])
    mx_t = np.linalg.inv(c_epsilon_truth(ang_t))
    samc = ctx.truth["samc"]
    t0 = np.datetime64(ctx.truth["start_utc"], "ns").astype(np.int64)
    ev = t0 + np.round(samc.time_s * 1e9).astype(np.int64) + ctx.truth["samc_shift_ns"]
    truth_align = Alignment(np.radians(prof.attitude_deg), ev, np.radians(samc.angles_deg), np.zeros((ev.size, 3)),
                            np.full(ev.size, NEVER[0]), np.full(ev.size, NEVER[1]), False)
    ang_align_t, _ = truth_align.angles_at(t_ns)
    to_sc_t = np.swapaxes(rotation_truth(ang_align_t), 1, 2)          # true mirror -> spacecraft
    to_sc, _, align_sig = stage.interpolate(t_ns + bare.time_shift_ns)

    swaps = {"offset": lambda r, rc: {"offset_before": o_t[r]},
             "temperature": lambda r, rc: {"offset_before_slope_per_C": np.zeros(3), "gain_slope_per_C": np.zeros(3)},
             "sensitivity": lambda r, rc: {"gain": a_t[r]},
             "matrix": lambda r, rc: {"matrix": mx_t}}

    def mirror(changes: list[str]) -> np.ndarray:
        ranges = {r: replace(rc, **{key: v for c in changes for key, v in swaps[c](r, rc).items()})
                  for r, rc in bare.ranges.items()}
        return np.asarray(replace(bare, ranges=ranges).apply(counts, rr, t_ns, temp, with_sigma=False)["b_sensor"])

    def sc(b: np.ndarray, rot: np.ndarray) -> np.ndarray:
        return np.einsum("nij,nj->ni", rot, b)

    b_est = mirror([])
    parts = {c: sc(b_est - mirror([c]), to_sc_t) for c in swaps}
    parts["alignment"] = sc(b_est, to_sc) - sc(b_est, to_sc_t)
    parts["quantization"] = sc(mirror(list(swaps)), to_sc_t) - seen[si]

    def block_mean(x: np.ndarray) -> np.ndarray:
        return x.reshape(k, m, 3).mean(axis=1)

    error = np.stack([block_mean(parts[c]) for c in TERMS])
    total = block_mean(err[si])
    # each term's sigma alone: the chain's covariance with every other source switched off
    off = {"gain_cov": None, "offset_before_cov": None, "matrix_cov": None, "quantization_counts": 0.0}
    keep = {"offset": "offset_before_cov", "sensitivity": "gain_cov", "matrix": "matrix_cov",
            "quantization": "quantization_counts"}
    still = replace(stage, angle_sigma_rad=np.zeros_like(stage.angle_sigma_rad))
    sig = np.zeros((len(TERMS), k, 3))
    for i, c in enumerate(TERMS):
        if c == "temperature":
            continue
        ranges = {r: replace(rc, **{key: (getattr(rc, key) if keep.get(c) == key else v) for key, v in off.items()})
                  for r, rc in bare.ranges.items()}
        one = replace(bare, ranges=ranges, rotations=(stage if c == "alignment" else still,))
        s_out = np.asarray(one.apply(counts, rr, t_ns, temp)["sigma_out"])
        sig[i] = np.sqrt(block_mean(s_out ** 2))
    # the parameters as the documents write them
    names: list[str] = []
    pulls: list[float] = []
    g, o = got["ground"], got["offsets"]
    nr = max(prof.ranges) + 1

    def per_axis(name: str, est: dict, sigma: dict, truth) -> None:
        # one pull per sensor axis: (estimate - truth) / sigma, named e.g. A0x
        for j, ax in enumerate("xyz"):
            names.append(f"{name}{ax}")
            pulls.append((est[ax] - truth[j]) / sigma[ax])

    for r in range(nr):
        gr = g["ranges"].get(str(r))
        if gr is None:
            continue
        per_axis(f"A{r}", gr["sensitivity_nT_per_digit"], gr["sensitivity_sigma"], a_t[r])
    av = g["average"]
    for j, key in enumerate(SENSOR_ANGLE_KEYS):
        names.append(key)
        pulls.append((np.radians(av["sensor_angles_deg"][key]) - ang_t[j])
                     / np.radians(av["sensor_angles_sigma_deg"][key]))
    slope_used = np.zeros((nr, 3), bool)
    for r in range(nr):
        orng = o["ranges"].get(str(r))
        if orng is None:
            continue
        per_axis(f"off{r}", orng["offset_nT"], orng["offset_sigma_nT"], o_t[r])
        per_axis(f"slope{r}", orng["temperature_slope_nT_per_C"], orng["temperature_slope_sigma"], (0.0, 0.0, 0.0))
        for j, ax in enumerate("xyz"):
            slope_used[r, j] = orng["temperature_model"]["offset_slope_nT_per_C"][ax] != 0.0
    from fluxcal.geometry import rotation_angles_batch

    mid = np.arange(k) * m + m // 2
    ang_est = rotation_angles_batch(np.swapaxes(to_sc[mid], 1, 2))
    d_ang = (ang_est - ang_align_t[mid] + np.pi) % (2 * np.pi) - np.pi
    align_pull = d_ang / align_sig[mid]
    return DemoSigmaTerms(seed, quick, rng, idx * m / prof.sampling_rate_Hz, error, sig, total,
                          np.sqrt(block_mean(l1.sigma_sc[si] ** 2)), total - error.sum(axis=0), tuple(names),
                          np.asarray(pulls, float), slope_used, align_pull,
                          _coverage_run(seed, quick, l1, seen, prof.sampling_rate_Hz))


def demo_sigma_terms_lines(runs: list[DemoSigmaTerms]) -> list[str]:
    """The per-term table over runs, as text.

    Per range and spacecraft-frame axis and per term: the rms over runs and blocks of the term's
    block-mean error (nT), of its sigma (nT), and of their ratio (the term's pull: 1 when that term's
    sigma is honest); then the rms total pull, the correlations between the terms' errors (a missing
    covariance shows as a correlation the quadrature sum ignores), and the rms of each document
    parameter's pull.
    """
    out = [f"# {len(runs)} runs; 95 % interval of an rms over {len(runs)} independent pulls: "
           + "{:.2f}-{:.2f}".format(*rms_interval(len(runs)))]
    rngs = sorted({int(r) for run in runs for r in run.block_range})
    for r in rngs:
        e = np.concatenate([run.error_nT[:, run.block_range == r] for run in runs], axis=1)     # (T, B, 3)
        s = np.concatenate([run.sigma_nT[:, run.block_range == r] for run in runs], axis=1)
        tot = np.concatenate([run.total_error_nT[run.block_range == r] for run in runs])
        tsig = np.concatenate([run.total_sigma_nT[run.block_range == r] for run in runs])
        clo = np.concatenate([run.closure_nT[run.block_range == r] for run in runs])
        out.append(f"range {r}: {tot.shape[0]} blocks; per axis x / y / z")
        out.append("  term          rms error (nT)              rms sigma (nT)              rms pull")
        for i, c in enumerate(TERMS):
            re_ = np.sqrt(np.mean(e[i] ** 2, axis=0))
            rs = np.sqrt(np.mean(s[i] ** 2, axis=0))
            with np.errstate(divide="ignore", invalid="ignore"):
                rp = np.sqrt(np.mean((e[i] / s[i]) ** 2, axis=0))
            out.append(f"  {c:<12}  " + " ".join(f"{v:8.5f}" for v in re_) + "    "
                       + " ".join(f"{v:8.5f}" for v in rs) + "    " + " ".join(f"{v:6.2f}" for v in rp))
        out.append("  total         " + " ".join(f"{v:8.5f}" for v in np.sqrt(np.mean(tot ** 2, axis=0))) + "    "
                   + " ".join(f"{v:8.5f}" for v in np.sqrt(np.mean(tsig ** 2, axis=0))) + "    "
                   + " ".join(f"{v:6.2f}" for v in np.sqrt(np.mean((tot / tsig) ** 2, axis=0))))
        out.append("  closure (total - sum of terms), rms nT: " + " ".join(f"{v:.1e}" for v in
                                                                          np.sqrt(np.mean(clo ** 2, axis=0))))
        for a, ax in enumerate("xyz"):
            live = [i for i in range(len(TERMS)) if np.any(e[i, :, a] != 0)]
            c = np.corrcoef(e[live, :, a])
            pairs = [f"{TERMS[i]}/{TERMS[j]} {c[p, q]:+.2f}" for p, i in enumerate(live) for q, j in enumerate(live)
                     if q > p and abs(c[p, q]) > 0.2]
            out.append(f"  {ax}: correlations |r| > 0.2 between the terms' errors: " + (", ".join(pairs) or "none"))
    names = runs[0].param_names
    pp = np.array([run.param_pull for run in runs])
    out.append("document parameters, rms of (estimate - truth)/sigma over runs:")
    out.append("  " + ", ".join(f"{n} {v:.2f}" for n, v in zip(names, np.sqrt(np.mean(pp ** 2, axis=0)))))
    su = np.array([run.slope_used for run in runs])
    out.append("fraction of runs whose OFFSETS temperature model carries an offset slope (range x axis): "
               + "; ".join(f"r{r} " + "/".join(f"{v:.2f}" for v in su[:, r].mean(axis=0)) for r in range(su.shape[1])))
    for r in rngs:
        ap = np.concatenate([run.align_pull[run.block_range == r] for run in runs])
        out.append(f"alignment angles at range-{r} block middles, rms pull (alpha/beta/gamma): "
                   + " / ".join(f"{v:.2f}" for v in np.sqrt(np.mean(ap ** 2, axis=0))))
    return out


_TERM_FIELDS = ("block_range", "block_start_s", "error_nT", "sigma_nT", "total_error_nT", "total_sigma_nT",
                "closure_nT", "param_pull", "slope_used", "align_pull")


_FIELDS = ("block_range", "block_start_s", "z", "z_sample", "sigma_nT", "within_run_std", "white_nT")


def _cpu(t: Any) -> float:
    return float(t.user + t.system + t.children_user + t.children_system)


def _one(args: tuple[int, bool]) -> DemoSigmaRun:
    return demo_sigma_run(*args)


def _one_terms(args: tuple[int, bool]) -> DemoSigmaTerms:
    return demo_sigma_terms_run(*args)


def _terms_main(seeds: list[int], quick: bool, workers: int, save: Any) -> None:
    """``--terms``: the per-term table (:func:`demo_sigma_terms_lines`) over ``seeds``."""
    import json
    import os

    done: dict[int, DemoSigmaTerms] = {}
    if save is not None and save.exists():
        for line in save.read_text().splitlines():
            d = json.loads(line)
            if d["quick"] == quick:
                a = {k: np.asarray(d[k]) for k in _TERM_FIELDS}
                done[d["seed"]] = DemoSigmaTerms(
                    d["seed"], d["quick"], a["block_range"], a["block_start_s"], a["error_nT"], a["sigma_nT"],
                    a["total_error_nT"], a["total_sigma_nT"], a["closure_nT"], tuple(d["param_names"]),
                    a["param_pull"], a["slope_used"], a["align_pull"])
    todo = [(s, quick) for s in seeds if s not in done]
    t0 = os.times()

    def keep(run: DemoSigmaTerms) -> None:
        done[run.seed] = run
        if save is not None:
            with save.open("a") as fh:
                fh.write(json.dumps({"seed": run.seed, "quick": run.quick, "param_names": list(run.param_names),
                                     **{k: getattr(run, k).tolist() for k in _TERM_FIELDS}}) + "\n")
            if run.coverage is not None:   # the coverage table's runs too (read back by --save without --terms)
                c = run.coverage
                with save.with_name(save.stem + "_coverage.jsonl").open("a") as fh:
                    fh.write(json.dumps({"seed": c.seed, "quick": c.quick, **{
                        k: getattr(c, k).tolist() for k in _FIELDS}}) + "\n")

    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as ex:
            for run in ex.map(_one_terms, todo):
                keep(run)
    else:
        for args in todo:
            keep(_one_terms(args))
    print(f"# {'quick' if quick else 'full'} demo, seeds {seeds[0]}-{seeds[-1]}; CPU "
          f"{_cpu(os.times()) - _cpu(t0):.0f} s for the {len(todo)} new runs", flush=True)
    print("\n".join(demo_sigma_terms_lines([done[s] for s in seeds])))


def _main() -> None:
    import argparse
    import json
    import os
    from pathlib import Path

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=30, help="number of demo runs (seeds seed0 .. seed0+N-1)")
    ap.add_argument("--seed0", type=int, default=2007)
    ap.add_argument("--full", action="store_true", help="the full demo (24 h of telemetry), not --quick")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--save", type=Path, default=None, help="JSON lines of the runs (appended; reused)")
    ap.add_argument("--terms", action="store_true",
                    help="split the calibration-only error by term against each term's sigma (DemoSigmaTerms)")
    a = ap.parse_args()
    quick = not a.full
    if a.terms:
        _terms_main(list(range(a.seed0, a.seed0 + a.seeds)), quick, a.workers, a.save)
        return
    done: dict[int, DemoSigmaRun] = {}
    if a.save is not None and a.save.exists():
        for line in a.save.read_text().splitlines():
            d = json.loads(line)
            if d["quick"] == quick:
                done[d["seed"]] = DemoSigmaRun(d["seed"], d["quick"], *(np.asarray(d[k]) for k in _FIELDS))
    todo = [(s, quick) for s in range(a.seed0, a.seed0 + a.seeds) if s not in done]
    t0 = os.times()

    def keep(run: DemoSigmaRun) -> None:
        done[run.seed] = run
        if a.save is not None:
            with a.save.open("a") as fh:
                fh.write(json.dumps({"seed": run.seed, "quick": run.quick, **{
                    k: getattr(run, k).tolist() for k in _FIELDS}}) + "\n")
        print(f"# seed {run.seed}: within-run std {np.round(run.within_run_std, 2).tolist()}", flush=True)

    if a.workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(a.workers) as ex:
            for run in ex.map(_one, todo):
                keep(run)
    else:
        for args in todo:
            keep(_one(args))
    runs = [done[s] for s in range(a.seed0, a.seed0 + a.seeds)]
    print(f"# {'quick' if quick else 'full'} demo, seeds {a.seed0}-{a.seed0 + a.seeds - 1}; "
          f"CPU {_cpu(os.times()) - _cpu(t0):.0f} s for the {len(todo)} new runs (this process and its workers)",
          flush=True)
    print("\n".join(demo_sigma_table(runs).lines()))


if __name__ == "__main__":
    _main()
