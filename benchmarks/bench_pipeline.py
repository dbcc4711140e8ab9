"""Benchmarks of the telemetry pipeline (baselines measured in the same run).

Rows
----
* ``kernel fused (E), with sigma`` / ``no sigma``, for each engine E (``numba``, and ``compiled``,
  the C kernel ``apply`` runs, where it is built): the correction kernel against a
  plain ``numpy.copyto`` of a buffer as large as every byte the kernel reads plus every
  byte it writes (the memory-bandwidth limit; the copy itself reads and writes that
  buffer, so the ratio is conservative).  ``ratio = copy_seconds / kernel_seconds``
  (throughput as a fraction of the copy's; target >= 0.3).  Freed memory is kept in the process,
  as ``fluxcal apply`` keeps it (``keep_freed_memory``): the kernel's fresh outputs are not
  page-faulted in on every call.  Each row gives the 1-minute load before and after it.
* ``kernel, alignment series / constant``: the C kernel (else numba) on the same samples with an
  alignment series of 24 and of 1,000 slerped events against the constant alignment
  (``ratio = series / constant``, target <= 1.2 for ``apply`` as a whole).
* ``calibrate_arrays`` (per engine): everything ``apply`` does per chunk (flags, set selection,
  kernel, total sigma) against a copy of its bytes.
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


def _engines() -> list[str]:
    """numba, and the C kernel where it is built (what ``fluxcal apply`` runs)."""
    from fluxcal.pipeline.chain import compiled_kernel

    return ["numba"] + (["compiled"] if compiled_kernel()[0] is not None else [])


def _load() -> str:
    return f"{os.getloadavg()[0]:.1f}"


def kernel_rows(n: int) -> list[dict]:
    from fluxcal.pipeline._memory import keep_freed_memory
    from fluxcal.pipeline.chain import correct_kernel, correct_numpy

    keep_freed_memory()  # as ``fluxcal apply`` does
    _cal, t, digits, resc, rng, temp, tt, q, sidx = _inputs(n)
    in_bytes = digits.nbytes + resc.nbytes + rng.nbytes + temp.nbytes + tt.nbytes + q.nbytes + sidx.nbytes
    rows = []
    for engine in _engines():
        def kern(with_sigma: bool, engine: str = engine):
            return correct_kernel(digits, resc, rng, temp, tt, q, sidx, t, with_sigma, engine=engine)

        outs = kern(True)  # compile / load from cache
        for with_sigma in (True, False):
            load0 = _load()
            out_bytes = sum(o.nbytes for o in (outs if with_sigma else outs[:2]))
            src = np.ones((in_bytes + out_bytes) // 8)
            dst = np.empty_like(src)
            np.copyto(dst, src)
            tc = _best(lambda src=src, dst=dst: np.copyto(dst, src), 5)
            tk = _best(lambda ws=with_sigma: kern(ws), 5)
            rows.append({"name": f"kernel fused ({engine}), {'with' if with_sigma else 'no'} sigma, {n:.0e} samples",
                         "seconds": tk, "baseline": f"numpy copy of {(in_bytes + out_bytes) / 2**20:.0f} MiB",
                         "baseline_seconds": tc, "ratio": tc / tk,
                         "note": f"{n / tk / 1e6:.1f} M samples/s; copy {2 * (in_bytes + out_bytes) / tc / 1e9:.1f} "
                                 f"GB/s moved; ratio = copy/kernel time (target >= 0.3); threads {os.cpu_count()}; "
                                 f"load {load0}-{_load()}"})
    tn = _best(lambda: correct_numpy(digits, resc, rng, temp, tt, q, sidx, t, True), 2)
    tk = _best(lambda: correct_kernel(digits, resc, rng, temp, tt, q, sidx, t, True), 3)
    rows.append({"name": f"naive numpy chain vs fused kernel, {n:.0e} samples", "seconds": tk,
                 "baseline": "correct_numpy (the model's numpy reference, with sigma)", "baseline_seconds": tn,
                 "ratio": tn / tk, "note": "ratio = numpy/kernel time (speed-up of the fused numba kernel)"})
    return rows


def _series_calibration(cal, t: np.ndarray, events: int):
    """``cal`` with its alignment as a series of ``events`` keys over ``t`` (angles drifting by 0.1 deg, as
    ``bench_io._series_alignment``), validity open (not restricted)."""
    from dataclasses import replace

    from fluxcal.calibration.model import RotationStage

    sens = cal.sensor(None)
    st = sens.rotations[0]
    j = np.arange(events)
    times = t[0] + (j * ((int(t[-1]) - int(t[0])) // (events - 1))).astype(np.int64)
    ang = st.angles_rad[0] + np.radians(np.stack([0.1 * np.sin(j), 0.05 * j / events, -0.1 * np.cos(j)], 1))
    sig = np.tile(np.radians([0.01, 0.02, 0.01]), (events, 1))
    stage = RotationStage.euler(ang, sig, times, transposed=st.transposed)
    return replace(cal, sensors={k: replace(s, rotations=(stage,)) for k, s in cal.sensors.items()})


def series_kernel_rows(n: int) -> list[dict]:
    """The kernel with a time-varying alignment (24 and 1,000 events) against the constant one, same
    samples, alternated (min of 5)."""
    from fluxcal.pipeline._memory import keep_freed_memory
    from fluxcal.pipeline.chain import correct_kernel, make_tables

    keep_freed_memory()
    cal, tables, digits, resc, rng, temp, tt, q, sidx = _inputs(n)
    engine = _engines()[-1]
    tabs = {"const": tables} | {e: make_tables([_series_calibration(cal, tt, e)]) for e in (24, 1000)}
    best: dict = {}
    for tb in tabs.values():
        correct_kernel(digits, resc, rng, temp, tt, q, sidx, tb, True, engine=engine)
    load0 = _load()
    for _ in range(5):
        for k, tb in tabs.items():
            t0 = time.perf_counter()
            correct_kernel(digits, resc, rng, temp, tt, q, sidx, tb, True, engine=engine)
            best[k] = min(best.get(k, np.inf), time.perf_counter() - t0)
    return [{"name": f"kernel ({engine}), alignment series of {e} events vs constant, {n:.0e} samples",
             "seconds": best[e], "baseline": "the same with the constant alignment", "baseline_seconds": best["const"],
             "ratio": best[e] / best["const"], "note": f"ratio = series/constant kernel time; load {load0}-{_load()}"}
            for e in (24, 1000)]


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

    def copies() -> None:
        for _ in range(n_chunks):
            np.copyto(dst, src)

    rows = []
    for engine in _engines():
        def chunks(engine: str = engine) -> None:
            for _ in range(n_chunks):
                calibrate_arrays(t, rng, digits, temp, None, [cal], tables, True, engine=engine)

        chunks()
        load0 = _load()
        tc = _best(copies, 5)
        tk = _best(chunks, 5)
        rows.append({"name": f"calibrate_arrays ({engine}), with sigma, {n_chunks} chunks x {DEFAULT_CHUNK}",
                     "seconds": tk, "baseline_seconds": tc, "ratio": tc / tk,
                     "baseline": f"numpy copy of the {(in_bytes + out_bytes) / 2**20:.0f} MiB it reads and writes per "
                                 "chunk",
                     "note": f"{n_chunks * DEFAULT_CHUNK / tk / 1e6:.1f} M samples/s; ratio = copy/calibrate time "
                             f"(target >= 0.5); load {load0}-{_load()}"})
    return rows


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
        rows += series_kernel_rows(500_000 if quick else 2_000_000)
        rows += calibrate_rows(2 if quick else 8)
        rows += end_to_end_rows(100_000 if quick else 1_000_000, folder)
        rows += dask_rows(4 if quick else 8, 50_000 if quick else 300_000, folder)
    return rows


if __name__ == "__main__":
    for r in run(quick="--quick" in sys.argv):
        print(r)
