"""IMAP MAG L1A -> L1B: ``fluxcal apply`` against imap-processing's own ``mag_l1b`` on the same L1A (issue 25).

Usage::

    .venv/bin/python benchmarks/bench_imap.py [--sizes 1e5,1e6] [--reps 3] [--levels] [--archive K]
    .venv/bin/python benchmarks/run.py --only imap

The L1A is written by imap-processing itself (its attribute manager and ``write_cdf``, as its
``mag_l1a`` writes one): ``n`` MAGo normal-rate vectors at 8 Hz from 2024-06-15, counts walking within
16 bits, ranges 0-3 in blocks of 4096, every 7th block compressed at width 18 (the vectors of
``readme_table.write_imap``), and the L1B calibration CDF shipped with imap-processing 1.0.40.  Both
commands are fresh processes doing the same work: import, read the L1A, calibrate every vector, write
the L1B CDF.

* imap-processing: ``load_cdf`` of the L1A, ``MagAncillaryCombiner`` of the calibration (what
  ``mag_l1b`` does without one), ``mag_l1b``, ``write_cdf`` (its default: gzip level 6 per variable);
* fluxcal: ``python -m fluxcal apply L1A --calibration CAL --out L1B.cdf`` with its defaults (the L1B
  layout beside fluxcal's variables, each chunk deflated at ``DEFAULT_COMPRESSION`` on the writer thread,
  fsynced and renamed into place).

The **durable floor** runs beside them (``benchmarks/io_floor.py --durable L1A OUT.cdf``: numpy and cdflib
imported, the L1A read whole, the same L1B variables written once each with the same storage, fsynced and
renamed, nothing of fluxcal; ``readme_table.py``'s IMAP row).  Its speed-up over imap-processing, IMAP /
floor, is the **ceiling**: the speed-up of a program that imports numpy and cdflib, reads this L1A and
writes this L1B and does nothing else, on one thread; fluxcal goes above it only where its reading,
calibrating and writing threads overlap by more than its own work costs (large files).

The three alternate, one untimed round first, then ``--reps`` (>= 3) timed rounds of the wall time and of
the CPU time (user + system, GNU time's ``%U + %S``; on a loaded machine the wall of a two-thread process
says less than its CPU): the medians are shown, and each speed-up is the median over rounds of that
round's ratio (a round's commands run back to back, at one moment of the machine's drifting speed); the
output sizes of both and the load (1-minute average) before and after
each size are printed.  ``--levels``: fluxcal's wall, CPU and output size at ``--compress 0..9`` on the
largest size (the measurement behind the default level).  ``--archive K``: a folder of K L1As of the
smallest size, each side in one process (start-up paid once): ``fluxcal apply FOLDER --calibration CAL`` against
imap-processing's ``mag_l1b`` looping over the files (:func:`archive`), the way a mission archive is
reprocessed.  The L1A is made in a child process too, so
this process stays small.  Bytecode caching is on for the children.  Needs imap-processing (the test
extra).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: TT2000 ns of 2024-06-15T00:00:00 UTC, the L1A's first vector
DAY_TT2000 = 771681669184000000
DAY = "2024-06-15"


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _run(cmd: list[str]) -> tuple[float, float, float]:
    """Wall seconds, CPU seconds (user + system) and peak RSS (MiB) of one child process (GNU time's
    ``%U %S %M`` where ``/usr/bin/time`` exists; else the wall and ``os.wait4``'s CPU, no RSS)."""
    timer = Path("/usr/bin/time")
    with tempfile.NamedTemporaryFile("r", suffix=".time") as fh:
        full = [str(timer), "-f", "%U %S %M", "-o", fh.name, *cmd] if timer.exists() else cmd
        t0 = time.perf_counter()
        p = subprocess.Popen(full, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        err = p.stderr.read().decode() if p.stderr else ""
        _pid, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd[:5])} ... failed ({p.returncode}): {err[-400:]}")
        if timer.exists():
            u, s_, m = fh.read().split()[-3:]
            return wall, float(u) + float(s_), float(m) / 1024
    return wall, ru.ru_utime + ru.ru_stime, float("nan")


def _alternate(cmds: list[list[str]], reps: int) -> tuple[list[list[float]], list[list[float]], list[float]]:
    """Every timed wall and CPU time of each command over ``reps`` alternating rounds, after one untimed
    round (bytecode written, files in the page cache), and each command's largest peak RSS."""
    for c in cmds:
        _run(c)
    wall: list[list[float]] = [[] for _ in cmds]
    cpu: list[list[float]] = [[] for _ in cmds]
    rss = [0.0] * len(cmds)
    for _ in range(reps):
        for i, c in enumerate(cmds):
            w, u, r = _run(c)
            wall[i].append(w)
            cpu[i].append(u)
            rss[i] = max(rss[i], r)
    return wall, cpu, rss


def _paired(a: list[float], b: list[float]) -> float:
    """The median over rounds of ``a[j] / b[j]`` (a round's commands run back to back, at one moment of the
    machine's drifting speed)."""
    return float(np.median(np.asarray(a) / np.asarray(b)))


def _imap_data_dir(work: Path) -> None:
    """imap-processing's data folder (its ``write_cdf`` and ancillary combiner use it) set to ``work``."""
    os.environ["IMAP_DATA_DIR"] = str(work)
    import imap_data_access

    imap_data_access.config["DATA_DIR"] = work


def l1a_arrays(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``epoch`` (TT2000, 8 Hz), ``vectors`` (n, 4) int64 counts and range, ``compression_flags`` (n, 2)."""
    rng = np.random.default_rng(3)
    counts = np.clip(np.cumsum(rng.integers(-40, 41, size=(n, 3)), axis=0), -32000, 32000)
    block = np.arange(n) // 4096
    vectors = np.concatenate([counts, (block % 4)[:, None]], axis=1).astype(np.int64)
    flags = np.zeros((n, 2), np.int8)
    flags[block % 7 == 3] = (1, 18)
    return DAY_TT2000 + np.arange(n, dtype=np.int64) * 125_000_000, vectors, flags


def write_imap_l1a(path: Path, n: int) -> Path:
    """An IMAP MAG L1A CDF of ``n`` MAGo vectors written by imap-processing (the dataset of its
    ``mag_l1a.generate_dataset``, its attribute manager, its ``write_cdf``)."""
    import warnings

    work = path.parent / f".{path.name}.imap-data"
    _imap_data_dir(work)
    import xarray as xr
    from imap_processing.cdf.imap_cdf_manager import ImapCdfAttributes
    from imap_processing.cdf.utils import write_cdf

    epoch, vectors, flags = l1a_arrays(n)
    am = ImapCdfAttributes()
    am.add_instrument_global_attrs("mag")
    am.add_instrument_variable_attrs("mag", "l1a")
    am.add_global_attribute("Generation_date", "2024-06-16T00:00:00")
    ga = am.get_global_attributes("imap_mag_l1a_norm-mago")
    ga.update(is_mago="True", is_active="True", all_vectors_primary=True, vectors_per_second=f"{epoch[0]}:8",
              missing_sequences="None")

    def var(name: str, values, dims, attrs_name: str, schema: bool = False):
        return xr.DataArray(values, name=name, dims=dims,
                            attrs=am.get_variable_attributes(attrs_name, check_schema=schema))

    comp = var("compression", np.arange(2), ["compression"], "compression_attrs")
    dire = var("direction", np.arange(4), ["direction"], "direction_attrs")
    ds = xr.Dataset(coords={"epoch": var("epoch", epoch, ["epoch"], "epoch"), "direction": dire,
                            "compression": comp}, attrs=ga)
    ds["direction_label"] = var("direction_label", dire.values.astype(str), ["direction_label"], "direction_label")
    ds["compression_label"] = var("compression_label", comp.values.astype(str), ["compression_label"],
                                  "compression_label")
    ds["vectors"] = var("vectors", vectors, ["epoch", "direction"], "vector_attrs", True)
    ds["compression_flags"] = var("compression_flags", flags, ["epoch", "compression"], "compression_flags_attrs",
                                  True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        written = write_cdf(ds)
    path.unlink(missing_ok=True)
    shutil.move(str(written), path)
    shutil.rmtree(work, ignore_errors=True)
    return path


def calibration_path() -> Path:
    """The L1B calibration CDF that comes with imap-processing (fluxcal's copy of it)."""
    from fluxcal.calibration.imap import builtin_calibration_path

    return Path(builtin_calibration_path())


def imap_l1b(l1a: Path, cal: Path, out: Path) -> None:
    """imap-processing's L1B of ``l1a``: ``load_cdf``, the ancillary combiner, ``mag_l1b``, ``write_cdf``."""
    import warnings

    work = out.parent / f".{out.name}.imap-data"
    _imap_data_dir(work)
    from imap_processing.ancillary.ancillary_dataset_combiner import MagAncillaryCombiner
    from imap_processing.cdf.utils import load_cdf, write_cdf
    from imap_processing.mag.l1b.mag_l1b import mag_l1b

    anc = work / "imap" / "ancillary" / "mag"  # where imap-processing's combiner looks
    anc.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(cal, anc / cal.name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = load_cdf(l1a)
        day = np.datetime64(DAY)
        combined = MagAncillaryCombiner([Path(cal.name)], day + 3).combined_dataset
        written = write_cdf(mag_l1b(ds, day, combined))
    out.unlink(missing_ok=True)
    shutil.move(str(written), out)
    shutil.rmtree(work, ignore_errors=True)


def _floor_command(l1a: Path, d: Path) -> list[str]:
    """The durable I/O floor of the same L1A -> L1B (``io_floor.py --durable``)."""
    return [sys.executable, str(HERE / "io_floor.py"), "--durable", str(l1a), str(d / "floor_l1b.cdf")]


def _commands(l1a: Path, cal: Path, d: Path, level: int | None = None) -> tuple[list[str], list[str]]:
    lv = [] if level is None else ["--compress", str(level)]
    fx = [sys.executable, "-m", "fluxcal", "apply", str(l1a), "--calibration", str(cal), "--out",
          str(d / "fluxcal_l1b.cdf"), "--no-progress", "--overwrite", *lv]
    im = [sys.executable, str(Path(__file__).resolve()), "--imap-run", str(l1a), str(cal), str(d / "imap_l1b.cdf")]
    return fx, im


def _load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def _l1a(d: Path, n: int) -> Path:
    """The L1A of ``n`` vectors in ``d``, made once by a child process (:func:`write_imap_l1a`)."""
    path = d / f"l1a_{n}.cdf"
    if not path.exists():
        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--make-l1a", str(n), str(path)], check=True,
                       env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return path


def compare(n: int, d: Path, reps: int = 3) -> dict:
    """fluxcal, imap-processing and the durable floor on one L1A of ``n`` vectors: min walls and CPU, peak
    RSS, sizes, load; ``ceiling``: imap-processing's wall / the floor's (the most any program reading this
    L1A and writing this L1B with numpy and cdflib could be faster), ``of_ceiling``: speedup / ceiling."""
    l1a, cal = _l1a(d, n), calibration_path()
    fx, im = _commands(l1a, cal, d)
    load0 = _load()
    (fxw, imw, flw), (fxc, imc, flc), (fx_m, im_m, _) = _alternate([fx, im, _floor_command(l1a, d)], reps=reps)
    med = {k: float(np.median(v)) for k, v in (("fx", fxw), ("im", imw), ("fl", flw), ("fxc", fxc), ("imc", imc),
                                              ("flc", flc))}
    return {"records": n, "rounds": reps, "fluxcal_s": med["fx"], "imap_s": med["im"], "speedup": _paired(imw, fxw),
            "fluxcal_cpu_s": med["fxc"], "imap_cpu_s": med["imc"], "cpu_speedup": _paired(imc, fxc),
            "fluxcal_rss_mib": fx_m, "imap_rss_mib": im_m, "floor_s": med["fl"], "floor_cpu_s": med["flc"],
            "ceiling": _paired(imw, flw), "of_ceiling": _paired(flw, fxw),
            "fluxcal_min_s": min(fxw), "imap_min_s": min(imw), "floor_min_s": min(flw),
            "fluxcal_bytes": (d / "fluxcal_l1b.cdf").stat().st_size, "imap_bytes": (d / "imap_l1b.cdf").stat().st_size,
            "l1a_bytes": l1a.stat().st_size, "load": (load0, _load())}


def imap_l1b_many(folder: Path, cal: Path, out_dir: Path) -> None:
    """imap-processing's L1B of every L1A of ``folder``, one after the other in this process (its imports paid
    once, as ``fluxcal apply FOLDER`` pays its own once): :func:`imap_l1b` per file, into ``out_dir``."""
    out_dir.mkdir(exist_ok=True)
    for l1a in sorted(folder.glob("*.cdf")):
        imap_l1b(l1a, cal, out_dir / f"{l1a.stem}_l1b.cdf")


def archive(n: int, k: int, d: Path, reps: int = 3) -> dict:
    """A folder of ``k`` L1As of ``n`` vectors each, start-up paid once on both sides: ``fluxcal apply FOLDER
    --calibration CAL --out DIR`` (one process) against :func:`imap_l1b_many` (one process): median walls and
    CPU, the median of the per-round speed-ups, and both per file."""
    src, cal = _l1a(d, n), calibration_path()
    folder = d / f"archive_{n}_{k}"
    folder.mkdir(exist_ok=True)
    for i in range(k):  # distinct names, one per day (the same vectors: the work per file is the same)
        dst = folder / f"imap_mag_l1a_norm-mago_2024{6 + i // 28:02d}{1 + i % 28:02d}_v001.cdf"
        if not dst.exists():
            shutil.copyfile(src, dst)
    out_fx, out_im = d / "archive_fluxcal", d / "archive_imap"
    out_fx.mkdir(exist_ok=True)
    fx = [sys.executable, "-m", "fluxcal", "apply", str(folder), "--calibration", str(cal), "--out", str(out_fx),
          "--no-progress", "--overwrite"]
    im = [sys.executable, str(Path(__file__).resolve()), "--imap-run-many", str(folder), str(cal), str(out_im)]
    load0 = _load()
    (fxw, imw), (fxc, imc), _ = _alternate([fx, im], reps=reps)
    return {"files": k, "records": n, "rounds": reps, "fluxcal_s": float(np.median(fxw)),
            "imap_s": float(np.median(imw)), "speedup": _paired(imw, fxw), "fluxcal_cpu_s": float(np.median(fxc)),
            "imap_cpu_s": float(np.median(imc)), "cpu_speedup": _paired(imc, fxc),
            "fluxcal_per_file_s": float(np.median(fxw)) / k, "imap_per_file_s": float(np.median(imw)) / k,
            "load": (load0, _load())}


def levels(n: int, d: Path, reps: int = 3) -> list[dict]:
    """fluxcal's wall and CPU (median of ``reps``, the levels alternating) and L1B size at ``--compress 0..9``."""
    l1a, cal = _l1a(d, n), calibration_path()
    cmds = []
    for level in range(10):
        fx, _ = _commands(l1a, cal, d, level)
        fx[fx.index("--out") + 1] = str(d / f"fluxcal_l{level}.cdf")
        cmds.append(fx)
    load0 = _load()
    walls, cpus, _rss = _alternate(cmds, reps=reps)
    return [{"level": lv, "seconds": w, "cpu_s": c, "bytes": (d / f"fluxcal_l{lv}.cdf").stat().st_size,
             "load": (load0, _load())} for lv, (w, c) in enumerate(zip(map(np.median, walls), map(np.median, cpus)))]


def run(quick: bool = False) -> list[dict]:
    """``benchmarks/run.py`` rows: one per size (quick: 2e4 vectors, 2 rounds; else 1e5 and 1e6, 3 rounds)."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="fluxcal-bench-imap-") as tmp:
        for n in ((20_000,) if quick else (100_000, 1_000_000)):
            r = compare(n, Path(tmp), reps=2 if quick else 3)
            rows.append({"name": f"IMAP L1A->L1B CDF, {n:.0e} vectors", "seconds": r["fluxcal_s"],
                         "baseline": "imap-processing mag_l1b (load_cdf, mag_l1b, write_cdf)",
                         "baseline_seconds": r["imap_s"], "ratio": r["fluxcal_s"] / r["imap_s"],
                         "note": f"ratio = fluxcal / imap-processing wall ({r['speedup']:.1f}x faster, CPU "
                                 f"{r['cpu_speedup']:.1f}x; target >= 10x; the durable floor {r['ceiling']:.1f}x, the "
                                 f"ceiling); L1B {r['fluxcal_bytes'] / 1e6:.1f} MB vs "
                                 f"{r['imap_bytes'] / 1e6:.1f} MB; load {r['load'][0]:.1f}-{r['load'][1]:.1f}"})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1e5,1e6", help="vector counts, comma-separated (default 1e5,1e6)")
    ap.add_argument("--reps", type=int, default=3, help="timed rounds, min taken (default 3)")
    ap.add_argument("--levels", action="store_true", help="also fluxcal at --compress 0..9 on the largest size")
    ap.add_argument("--archive", type=int, default=0, metavar="K",
                    help="also a folder of K L1As of the smallest size: apply FOLDER against imap-processing looping "
                         "in one process")
    ap.add_argument("--imap-run", nargs=3, metavar=("L1A", "CAL", "OUT"), help=argparse.SUPPRESS)
    ap.add_argument("--imap-run-many", nargs=3, metavar=("FOLDER", "CAL", "OUT_DIR"), help=argparse.SUPPRESS)
    ap.add_argument("--make-l1a", nargs=2, metavar=("N", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.imap_run:  # the child process of the imap-processing side
        imap_l1b(*(Path(p) for p in args.imap_run))
        return 0
    if args.imap_run_many:  # the same, a folder in one process (--archive)
        imap_l1b_many(*(Path(p) for p in args.imap_run_many))
        return 0
    if args.make_l1a:
        write_imap_l1a(Path(args.make_l1a[1]), int(args.make_l1a[0]))
        return 0
    sizes = [int(float(s)) for s in args.sizes.split(",")]
    with tempfile.TemporaryDirectory(prefix="fluxcal-bench-imap-") as tmp:
        d = Path(tmp)
        print("| vectors | fluxcal wall (s) | IMAP wall (s) | faster (wall) | durable floor (s) "
              "| ceiling: IMAP / floor | fluxcal CPU (s) | IMAP CPU (s) | faster (CPU) | fluxcal L1B (MB) "
              "| IMAP L1B (MB) | L1A (MB) | peak RSS fluxcal / IMAP (MiB) | load |")
        print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
        for n in sizes:
            r = compare(n, d, args.reps)
            print(f"| {n:.0e} | {r['fluxcal_s']:.3f} | {r['imap_s']:.2f} | {r['speedup']:.1f}x | {r['floor_s']:.3f} | "
                  f"{r['ceiling']:.1f}x | "
                  f"{r['fluxcal_cpu_s']:.2f} | {r['imap_cpu_s']:.2f} | {r['cpu_speedup']:.1f}x | "
                  f"{r['fluxcal_bytes'] / 1e6:.2f} | {r['imap_bytes'] / 1e6:.2f} | {r['l1a_bytes'] / 1e6:.2f} | "
                  f"{r['fluxcal_rss_mib']:.0f} / {r['imap_rss_mib']:.0f} | {r['load'][0]:.1f}-{r['load'][1]:.1f} |",
                  flush=True)
        if args.archive:
            r = archive(min(sizes), args.archive, d, args.reps)
            print(f"\n| folder of {r['files']} L1As × {r['records']:.0e} vectors, one process each | fluxcal wall (s) "
                  "| IMAP wall (s) | faster (wall) | fluxcal CPU (s) | IMAP CPU (s) | faster (CPU) "
                  "| per file fluxcal / IMAP (s) | load |\n|---|---:|---:|---:|---:|---:|---:|---:|---|")
            print(f"| `apply FOLDER` / imap-processing looping | {r['fluxcal_s']:.3f} | {r['imap_s']:.2f} | "
                  f"{r['speedup']:.1f}x | {r['fluxcal_cpu_s']:.2f} | {r['imap_cpu_s']:.2f} | {r['cpu_speedup']:.1f}x | "
                  f"{r['fluxcal_per_file_s']:.3f} / {r['imap_per_file_s']:.3f} | "
                  f"{r['load'][0]:.1f}-{r['load'][1]:.1f} |", flush=True)
        if args.levels:
            print("\n| --compress | fluxcal wall (s) | fluxcal CPU (s) | L1B (MB) | B/vector | load |\n"
                  "|---:|---:|---:|---:|---:|---|")
            for r in levels(max(sizes), d, args.reps):
                print(f"| {r['level']} | {r['seconds']:.2f} | {r['cpu_s']:.2f} | {r['bytes'] / 1e6:.2f} | "
                      f"{r['bytes'] / max(sizes):.1f} | {r['load'][0]:.1f}-{r['load'][1]:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
