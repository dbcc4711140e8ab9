"""Benchmarks of the telemetry pipeline (baselines measured in the same run).

Rows
----
* ``kernel fused (numba), with sigma`` / ``no sigma``: the correction kernel against a
  plain ``numpy.copyto`` of a buffer as large as every byte the kernel reads plus every
  byte it writes (the memory-bandwidth limit; the copy itself reads and writes that
  buffer, so the ratio is conservative).  ``ratio = copy_seconds / kernel_seconds``
  (throughput as a fraction of the copy's; target >= 0.3).
* ``naive numpy chain``: :func:`fluxcal.pipeline.correct_numpy` (the calibration model's vectorized
  numpy reference, full covariance matrices) against the fused kernel: ``ratio = numpy_seconds / kernel_seconds``.
* ``CDF -> CDF end to end``: ``apply_file`` on an L0 CDF into an L1 CDF (samples/s in the
  note) against reading the same L0 alone: ``ratio = read_seconds / end_to_end_seconds``.
* ``dask directory``: ``apply_directory`` (LocalCluster, one process per core, start-up
  included) against a single-process loop over the same files: ``ratio = single / dask``.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import best_of as _best

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT / "src") not in sys.path:
    sys.path.insert(0, str(ROOT / "src"))




def _inputs(n: int, seed: int = 0):
    from fluxcal.pipeline.chain import make_tables
    from fluxcal.simulate.telemetry import true_calibration

    g = np.random.default_rng(seed)
    cal = true_calibration().model
    tables = make_tables([cal])
    digits = g.integers(-30000, 30000, (n, 3)).astype(np.float64)
    rng = g.integers(0, 4, n).astype(np.int64)
    temp = g.uniform(-30, 30, n)
    q = np.zeros(n, np.uint16)
    set_idx = np.zeros(n, np.int64)
    t = np.arange(n, dtype=np.int64) * 31_250_000
    return cal, tables, digits, np.ones(n), rng, temp, t, q, set_idx


def kernel_rows(n: int) -> list[dict]:
    from fluxcal.pipeline.chain import correct_kernel, correct_numpy

    _cal, t, digits, resc, rng, temp, tt, q, sidx = _inputs(n)

    def kern(with_sigma: bool):
        return correct_kernel(digits, resc, rng, temp, tt, q, sidx, t, with_sigma)

    outs = kern(True)  # compile / load from cache
    in_bytes = digits.nbytes + resc.nbytes + rng.nbytes + temp.nbytes + tt.nbytes + q.nbytes + sidx.nbytes
    rows = []
    for with_sigma in (True, False):
        out_bytes = sum(o.nbytes for o in (outs if with_sigma else outs[:2]))
        src = np.ones((in_bytes + out_bytes) // 8)
        dst = np.empty_like(src)
        np.copyto(dst, src)
        tc = _best(lambda src=src, dst=dst: np.copyto(dst, src), 5)
        tk = _best(lambda ws=with_sigma: kern(ws), 5)
        rows.append({"name": f"kernel fused (numba), {'with' if with_sigma else 'no'} sigma, {n:.0e} samples",
                     "seconds": tk, "baseline": f"numpy copy of {(in_bytes + out_bytes) / 2**20:.0f} MiB",
                     "baseline_seconds": tc, "ratio": tc / tk,
                     "note": f"{n / tk / 1e6:.1f} M samples/s; copy {2 * (in_bytes + out_bytes) / tc / 1e9:.1f} GB/s "
                             f"moved; ratio = copy/kernel time (target >= 0.3); threads {os.cpu_count()}"})
    tn = _best(lambda: correct_numpy(digits, resc, rng, temp, tt, q, sidx, t, True), 2)
    tk = _best(lambda: kern(True), 3)
    rows.append({"name": f"naive numpy chain vs fused kernel, {n:.0e} samples", "seconds": tk,
                 "baseline": "correct_numpy (the model's numpy reference, with sigma)", "baseline_seconds": tn,
                 "ratio": tn / tk, "note": "ratio = numpy/kernel time (speed-up of the fused kernel)"})
    return rows


def calibrate_rows(n_chunks: int) -> list[dict]:
    """``calibrate_arrays`` (flags, set selection, kernel, total sigma: all ``apply`` does per chunk) on
    chunks of ``apply``'s size, with sigma, against a numpy copy of every byte it reads and writes."""
    from fluxcal.pipeline._memory import keep_freed_memory
    from fluxcal.pipeline.chain import calibrate_arrays
    from fluxcal.pipeline.readers import DEFAULT_CHUNK

    keep_freed_memory()  # as ``fluxcal apply`` does
    cal, tables, digits, _resc, rng, temp, t, _q, _sidx = _inputs(DEFAULT_CHUNK, seed=3)
    rng = rng.astype(np.float64)
    out = calibrate_arrays(t, rng, digits, temp, None, [cal], tables, True)
    in_bytes = t.nbytes + rng.nbytes + digits.nbytes + temp.nbytes
    out_bytes = sum(v.nbytes for v in out.values())
    src = np.ones((in_bytes + out_bytes) // 8)
    dst = np.empty_like(src)

    def chunks() -> None:
        for _ in range(n_chunks):
            calibrate_arrays(t, rng, digits, temp, None, [cal], tables, True)

    def copies() -> None:
        for _ in range(n_chunks):
            np.copyto(dst, src)

    tc = _best(copies, 5)
    tk = _best(chunks, 5)
    return [{"name": f"calibrate_arrays, with sigma, {n_chunks} chunks x {DEFAULT_CHUNK}", "seconds": tk,
             "baseline": f"numpy copy of the {(in_bytes + out_bytes) / 2**20:.0f} MiB it reads and writes per chunk",
             "baseline_seconds": tc, "ratio": tc / tk,
             "note": f"{n_chunks * DEFAULT_CHUNK / tk / 1e6:.1f} M samples/s; ratio = copy/calibrate time "
                     "(target >= 0.5)"}]


def end_to_end_rows(n: int, folder: Path) -> list[dict]:
    from fluxcal.pipeline import apply_file, iter_l0
    from fluxcal.simulate.telemetry import simulate_telemetry, true_calibration, write_l0_cdf

    sim = simulate_telemetry(n, seed=1)
    l0 = write_l0_cdf(folder / "l0.cdf", sim)
    cal = true_calibration().model
    apply_file(l0, folder / "warm.cdf", [cal], chunk_size=1 << 18)
    te = _best(lambda: apply_file(l0, folder / "l1.cdf", [cal], chunk_size=1 << 18), 2)
    tr = _best(lambda: [None for _ in iter_l0(l0, 1 << 18)], 2)
    return [{"name": f"CDF -> CDF end to end, {n:.0e} samples", "seconds": te, "baseline": "read the L0 CDF only",
             "baseline_seconds": tr, "ratio": tr / te,
             "note": f"{n / te / 1e6:.2f} M samples/s end to end (read, flag, calibrate with sigma, ISTP CDF write)"}]


def dask_rows(n_files: int, n: int, folder: Path) -> list[dict]:
    from fluxcal.pipeline import apply_directory, apply_file
    from fluxcal.simulate.telemetry import simulate_telemetry, true_calibration, write_l0_cdf

    src = folder / "days"
    src.mkdir()
    out1, out2 = folder / "single", folder / "dask"
    out1.mkdir()
    out2.mkdir()
    for i in range(n_files):
        write_l0_cdf(src / f"day{i:02d}.cdf", simulate_telemetry(n, seed=i))
    cal = true_calibration().model
    files = sorted(src.glob("*.cdf"))
    t0 = time.perf_counter()
    for f in files:
        apply_file(f, out1 / f"{f.stem}_l1.cdf", [cal])
    ts = time.perf_counter() - t0
    t0 = time.perf_counter()
    apply_directory(src, out2, [cal], out_format="cdf", progress=False)
    td = time.perf_counter() - t0
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=os.cpu_count(), threads_per_worker=1, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        apply_directory(src, out2, [cal], out_format="cdf", progress=False, client=client)  # warm the workers
        t0 = time.perf_counter()
        apply_directory(src, out2, [cal], out_format="cdf", progress=False, client=client)
        tw = time.perf_counter() - t0
    return [{"name": f"dask directory, {n_files} files x {n:.0e} samples", "seconds": td,
             "baseline": "single-process loop", "baseline_seconds": ts, "ratio": ts / td,
             "note": f"LocalCluster with {os.cpu_count()} workers, start-up included; ratio = single/dask"},
            {"name": f"dask directory, running cluster, {n_files} files x {n:.0e} samples", "seconds": tw,
             "baseline": "single-process loop", "baseline_seconds": ts, "ratio": ts / tw,
             "note": f"{os.cpu_count()} warm workers (start-up excluded); ratio = single/dask"}]


def run(quick: bool = False) -> list[dict]:
    """All pipeline benchmark rows (``quick``: smaller sizes)."""
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        rows = kernel_rows(500_000 if quick else 4_000_000)
        rows += calibrate_rows(2 if quick else 8)
        rows += end_to_end_rows(100_000 if quick else 1_000_000, folder)
        rows += dask_rows(4 if quick else 8, 50_000 if quick else 300_000, folder)
    return rows


if __name__ == "__main__":
    for r in run(quick="--quick" in sys.argv):
        print(r)
