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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["DemoSigmaRun", "DemoSigmaTable", "demo_sigma_run", "demo_sigma_table", "rms_interval"]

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
    per_range = BLOCKS_PER_RANGE if per_range is None else per_range
    m = round(block_s * rate_Hz)
    nb = err.shape[0] // m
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
    idx = np.asarray(sel, int)
    e = err[: nb * m].reshape(nb, m, 3)[idx]
    s = sigma[: nb * m].reshape(nb, m, 3)[idx]
    var = np.mean(s ** 2, axis=1)
    white = e.var(axis=1)
    sys = np.sqrt(np.maximum(var - white, 0.01 * var))
    return (np.asarray(rng, int), idx * m / rate_Hz, e.mean(axis=1) / sys, e[:, m // 2] / s[:, m // 2],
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
    import os
    import tempfile
    from pathlib import Path

    from fluxcal.demo import STEPS, _Ctx
    from fluxcal.profile import load_profile

    cwd = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="fluxcal-demo-sigma-") as tmp:
        try:
            os.chdir(tmp)  # as run_demo: the documents name their files relative to the demo folder
            ctx = _Ctx(Path("."), seed, quick, load_profile("selene-lmag"))
            for _, step in STEPS:
                step(ctx)
            with np.load(ctx.inputs("telemetry") / "truth.npz") as f:
                seen = np.asarray(f["b_sc_seen_nT"], float)
        finally:
            os.chdir(cwd)
    l1 = ctx.parts["l1"]
    err = l1.b_sc - seen
    good = l1.good & np.isfinite(err).all(axis=1) & np.isfinite(l1.sigma_sc).all(axis=1)
    within = np.std(err[good] / l1.sigma_sc[good], axis=0)
    rng, start, z, zs, sig, white = block_pulls(err, l1.sigma_sc, good, l1.range_index,
                                                ctx.profile.sampling_rate_Hz)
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


_FIELDS = ("block_range", "block_start_s", "z", "z_sample", "sigma_nT", "within_run_std", "white_nT")


def _cpu(t: Any) -> float:
    return float(t.user + t.system + t.children_user + t.children_system)


def _one(args: tuple[int, bool]) -> DemoSigmaRun:
    return demo_sigma_run(*args)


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
    a = ap.parse_args()
    quick = not a.full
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
