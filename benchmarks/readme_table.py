"""Regenerate the README's benchmark table: ``fluxcal apply`` against its two I/O floors at every size.

Usage::

    .venv/bin/python benchmarks/readme_table.py [--sizes 1e3,2e4,2e5,2e6,2e7] [--reps 5] [--json OUT.json]
                                                [--kinds cdf,csv,nc,imap,iaga,imagcdf] [--no-alignment]
                                                [--rss-sizes SIZES]

For each input kind and size, three commands run as fresh processes, alternately, after one untimed
warm-up round: ``--reps`` timed rounds up to 2e5 records, at most 3 up to 2e6, one above without the
warm-up (a 2e7-record IAGA-2002 ``apply`` takes half a minute; :func:`rounds`).  The table shows the median wall of each
command and, as the ratios, the median over rounds of each round's ratio (:func:`paired_ratio`: the
commands of a round run back to back, at one moment of the machine's speed; the JSON also keeps the
minimum walls):

* ``fluxcal apply`` (the default options: uncompressed CDF, sigmas, progress off);
* the durable floor, ``benchmarks/io_floor.py --durable``: read the same input whole, write the same
  output variables once each, fsync the file, rename it into place and fsync the folder, as ``apply``
  publishes its output;
* the page-cache floor, ``benchmarks/io_floor.py``: the same without the fsync (the output may still
  be in the page cache when it exits).

Kinds: ``cdf`` (L0 CDF -> L1 CDF), ``csv`` (L0 CSV -> L1 CDF), ``nc`` (L0 CDF -> L1 NetCDF), ``imap``
(IMAP MAG L1A -> L1B CDF, with an IMAP L1B calibration CDF), ``iaga`` and ``imagcdf``
(observatory data: a synthetic 1-second HEZF variometer file, IAGA-2002 or ImagCDF, through USGS's
adjusted matrix for Boulder, ``apply VARIO --calibration adjbou_state_.json --out ADJ`` in the same
format; table sizes up to :data:`OBS_MAX`, 2e7: an IAGA-2002 second file is one day, 86,400 records,
so the larger sizes serve the ratio and the memory only; ``apply`` reads and writes an observatory
file in blocks, so its peak RSS stays flat).
Each row is printed as soon as it is measured, with the 1-minute load average before and after it
(``os.getloadavg``) and the peak RSS of ``apply`` (GNU time's ``%M``, the largest over the timed runs).  Then, unless
``--no-alignment``: ``apply`` CDF->CDF at the largest size up to 2e6 with an alignment series of 24 and
of 1,000 slerped events against the same with a constant alignment.  ``--rss-sizes``: sizes at which
``apply`` runs once per kind (no floor, no ratio: a 2e7-record file takes minutes) for its peak RSS
and wall, beside the peak RSS of the table's sizes (every kind, IMAP and the observatory ones up to
:data:`RSS_MAX`, 2e7).

Inputs are simulated telemetry (all four ranges, switches, saturation) tiled in time at 32 Hz, written
block by block (bounded memory at any size); the observatory kinds' are :func:`geomag_block`'s series
(IAGA-2002 written in blocks; the ImagCDF built whole for fluxcal's writer, 80 MB at 2e6 records).
They live in a temporary folder that is removed at the end.  Walls depend on the machine and its load;
the ratios are taken side by side in one run.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "src"))

import bench_io  # noqa: E402  (the child-process runner and the alignment series builder)

KINDS = {"cdf": ("cdf", "cdf", "L0 CDF → L1 CDF"), "csv": ("csv", "cdf", "L0 CSV → L1 CDF"),
         "nc": ("cdf", "nc", "L0 CDF → L1 NetCDF"), "imap": ("imap", "cdf", "IMAP MAG L1A → L1B CDF"),
         "iaga": ("iaga", "sec", "IAGA-2002 1-s HEZF → adjusted IAGA-2002"),
         "imagcdf": ("imagcdf", "cdf", "ImagCDF 1-s HEZF → adjusted ImagCDF")}
IMAP_MAX = 20_000_000
PIECE = 1 << 16


def write_l0(path: Path, n: int) -> Path:
    """``n`` records of simulated L0 (CSV or CDF by suffix), written block by block."""
    from fluxcal.simulate.telemetry import TelemetrySim, simulate_telemetry, write_l0_stream

    piece = simulate_telemetry(PIECE, seed=5)
    step = np.int64(31_250_000)

    def blocks():
        for lo in range(0, n, PIECE):
            m = min(PIECE, n - lo)
            t = piece.time_ns[0] + (np.arange(m, dtype=np.int64) + lo) * step
            z = np.zeros((m, 3))
            yield TelemetrySim(t, piece.range[:m], piece.digits[:m], piece.temperature_C[:m], z, z,
                               np.zeros(m, bool), piece.calibration)

    write_l0_stream(path, blocks())
    return path


#: The observatory kinds' largest size (IAGA-2002 second files are daily, 86,400 records, minute files
#: monthly, 44,640; ImagCDF files daily to monthly): larger sizes are measured only for the ratio.
OBS_MAX = 20_000_000
#: The adjusted matrix of the observatory kinds: USGS's state for Boulder (4x4 HEZ -> XYZ, pier correction
#: -22 nT, no time interval: it applies at the synthetic dates).
OBS_CALIBRATION = ROOT / "tests" / "data" / "observatory" / "usgs-bou" / "adjbou_state_.json"
#: First sample of the synthetic variometer files (UTC).
OBS_START = np.datetime64("2020-05-20T00:00:00", "ns")
_OBS_HEADER = (("Format", "IAGA-2002"), ("Source of Data", "fluxcal benchmark (synthetic, BOU-like values)"),
               ("Station Name", "Boulder"), ("IAGA CODE", "BOU"), ("Geodetic Latitude", "40.137"),
               ("Geodetic Longitude", "254.763"), ("Elevation", "1682"), ("Reported", "HEZF"),
               ("Sensor Orientation", "HDZF"), ("Digital Sampling", "0.01 second"),
               ("Data Interval Type", "{interval}"), ("Data Type", "variation"))


def geomag_block(lo: int, m: int, n: int, cadence_s: float = 1.0) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Records ``lo .. lo+m-1`` of an ``n``-record synthetic variometer series (deterministic: the noise is
    seeded by ``lo``, and both files are built from the same blocks of :data:`PIECE` records).

    Returns
    -------
    ndarray, shape (m,), int64
        UTC ns from :data:`OBS_START`, every ``cadence_s`` seconds.
    dict of str to ndarray, shape (m,), float64
        H, E, Z, F in nT (Boulder-like levels: H 20,800, E -80, Z 47,600, F their norm plus a -0.7 nT
        instrument difference), with a 30 nT daily variation, a 12-minute 2 nT pulsation and 0.05 nT of
        seeded noise; NaN (written 99999.00 / fill) in three gaps: every element of 5 records at n/4, F
        of 3 records at n/2, Z of 2 records at 3n/4.
    """
    i = np.arange(lo, lo + m, dtype=np.int64)
    step = round(cadence_s * 1e9)
    t_ns = OBS_START.astype(np.int64) + i * step
    day = 2 * np.pi * (i * cadence_s) / 86400.0
    pul = 2 * np.pi * (i * cadence_s) / 720.0
    noise = np.random.default_rng([7, lo]).normal(0.0, 0.05, (4, m))
    h = 20800.0 + 30.0 * np.sin(day) + 2.0 * np.sin(pul) + noise[0]
    e = -80.0 + 12.0 * np.cos(day) + 1.0 * np.cos(pul) + noise[1]
    z = 47600.0 - 10.0 * np.sin(day + 0.5) + noise[2]
    f = np.sqrt(h ** 2 + e ** 2 + z ** 2) - 0.7 + noise[3]
    for start, count, els in ((n // 4, 5, (h, e, z, f)), (n // 2, 3, (f,)), (3 * n // 4, 2, (z,))):
        sel = (i >= start) & (i < start + count)
        for a in els:
            a[sel] = np.nan
    return t_ns, {"H": h, "E": e, "Z": z, "F": f}


def _iaga_header(cadence_s: float) -> bytes:
    interval = {1.0: "1-second", 60.0: "1-minute"}.get(cadence_s, f"{cadence_s:g}-second")
    lines = [f" {k:<23}{v.format(interval=interval):<45}|" for k, v in _OBS_HEADER]
    lines.append(" # Synthetic variometer data for fluxcal's benchmarks (not BOU's). |")
    lines.append("DATE       TIME         DOY     BOUH      BOUE      BOUZ      BOUF   |")
    return ("\n".join(lines) + "\n").encode("ascii")


def write_iaga(path: Path, n: int, cadence_s: float = 1.0) -> Path:
    """An IAGA-2002 variometer file (HEZF) of ``n`` records of :func:`geomag_block`, written in blocks of
    :data:`PIECE` rows (bounded memory at any size): the fixed 71-byte rows of the format."""
    from io_floor import IAGA_ROW, format_fixed

    with open(path, "wb") as fh:
        fh.write(_iaga_header(cadence_s))
        for lo in range(0, n, PIECE):
            m = min(PIECE, n - lo)
            t_ns, el = geomag_block(lo, m, n, cadence_s)
            t = t_ns.astype("datetime64[ns]")
            rows = np.empty((m, IAGA_ROW), np.uint8)
            stamp = np.datetime_as_string(t, unit="ms").astype("S23")
            rows[:, :23] = np.frombuffer(stamp.tobytes(), np.uint8).reshape(m, 23)
            rows[:, 10] = 32  # the ISO 'T'
            doy = (t.astype("datetime64[D]") - t.astype("datetime64[Y]").astype("datetime64[D]")).astype(np.int64) + 1
            rows[:, 23:30] = 32
            for j, div in enumerate((100, 10, 1)):
                rows[:, 24 + j] = 48 + (doy // div) % 10
            for j, code in enumerate("HEZF"):
                rows[:, 30 + 10 * j:40 + 10 * j] = format_fixed(el[code])
            rows[:, 70] = 10
            fh.write(rows.tobytes())
    return path


def write_imagcdf_input(path: Path, n: int, cadence_s: float = 1.0) -> Path:
    """The same series as :func:`write_iaga` as an ImagCDF (HEZF, level 1), through fluxcal's own writer.

    The series is built whole in memory for the writer (five float64/int64 arrays: 80 MB at 2e6 records,
    :data:`OBS_MAX`)."""
    from fluxcal.io.geomag import GeomagSeries, write_geomag

    blocks = [geomag_block(lo, min(PIECE, n - lo), n, cadence_s) for lo in range(0, n, PIECE)]
    t = np.concatenate([b[0] for b in blocks])
    el = {k: np.concatenate([b[1][k] for b in blocks]) for k in "HEZF"}
    del blocks
    interval = {1.0: "1-second", 60.0: "1-minute"}.get(cadence_s, f"{cadence_s:g}-second")
    header = {k: v.format(interval=interval) for k, v in _OBS_HEADER}
    series = GeomagSeries(time=t.astype("datetime64[ns]"), elements=el, header=header, layout=("H", "E", "Z", "F"),
                          format="IAGA-2002")
    write_geomag(path, series)
    return path


def observatory_input(folder: Path, kind: str, n: int) -> Path:
    """The ``n``-record variometer file of an observatory kind (``"iaga"``: ``.sec``; ``"imagcdf"``: ``.cdf``)."""
    if kind == "iaga":
        return write_iaga(folder / f"vario_{n}.sec", n)
    return write_imagcdf_input(folder / f"vario_{n}.cdf", n)


def _imap_fixtures():
    spec = importlib.util.spec_from_file_location("imap_fixtures", ROOT / "tests" / "imap_fixtures.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def write_imap(folder: Path, n: int) -> tuple[Path, Path]:
    """An IMAP MAG L1A CDF of ``n`` MAGo vectors (8 Hz from 2024-06-15; counts walking within 16 bits,
    ranges 0-3 in blocks, every 7th block compressed at width 18) and the L1B calibration CDF that comes
    with imap-processing (fluxcal's copy of it)."""
    import bench_imap  # (its L1A vectors and flags: the same input in both benchmarks)
    from fluxcal.calibration.imap import builtin_calibration_path

    _, vectors, flags = bench_imap.l1a_arrays(n)
    return _imap_fixtures().write_imap_l1a(folder / f"imap_l1a_{n}.cdf", vectors, flags), builtin_calibration_path()


def _load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def rounds(n: int, reps: int) -> int:
    """Timed rounds at ``n`` records: ``reps`` up to 2e5, at most 3 up to 2e6, one above (after the warm-up:
    the larger runs are long enough that the machine's moment-to-moment speed averages out within one)."""
    return reps if n <= 200_000 else min(reps, 3) if n <= 2_000_000 else 1


def _alternate(cmds: list[list[str]], reps: int, warm: bool = True) -> tuple[list[list[float]], list[float]]:
    """Every timed wall of each command over ``reps`` alternating rounds after a warm-up (round ``j`` is
    element ``j`` of each list), and each command's largest peak RSS (MiB).  ``warm=False`` skips the
    warm-up (the table's sizes above 2e6: the imports are cached by the smaller sizes' runs, the input by
    its writing, and a warm-up would double rows of half a minute)."""
    for c in cmds if warm else ():
        bench_io._run(c)
    walls: list[list[float]] = [[] for _ in cmds]
    rss = [0.0] * len(cmds)
    for _ in range(reps):
        for i, c in enumerate(cmds):
            w, r = bench_io._run(c)
            walls[i].append(w)
            rss[i] = max(rss[i], r)
    return walls, rss


def paired_ratio(a: list[float], b: list[float]) -> float:
    """The median over rounds of ``a[j] / b[j]``: each round runs the commands one after the other, so its
    ratio is taken at one moment of the machine's speed (which drifts here by tens of per cent from one
    minute to the next, and a minimum over rounds catches one command's fast moment but not the other's)."""
    return float(np.median(np.asarray(a) / np.asarray(b)))


def _apply_cmd(inp: Path, out: Path, cal: list[str]) -> list[str]:
    return [sys.executable, "-m", "fluxcal", "apply", str(inp), *cal, "--out", str(out), "--no-progress",
            "--overwrite"]


def _row(kind: str, n: int, walls: list[list[float]], rss: float, load: tuple) -> dict:
    """One table row from the rounds' walls of apply, the durable floor and the page-cache floor: median walls,
    minimum walls, and the median per-round ratios (:func:`paired_ratio`)."""
    fx, fd, fc = walls
    return {"kind": kind, "what": KINDS[kind][2], "records": n, "rounds": len(fx),
            "apply_s": float(np.median(fx)), "durable_floor_s": float(np.median(fd)),
            "cache_floor_s": float(np.median(fc)), "apply_min_s": min(fx), "durable_floor_min_s": min(fd),
            "cache_floor_min_s": min(fc), "ratio_durable": paired_ratio(fx, fd), "ratio_cache": paired_ratio(fx, fc),
            "apply_peak_rss_mib": rss, "load": load}


def _md(r: dict) -> str:
    if "kind" in r:
        return (f"| {r['what']}, {r['records']:.0e} records | {r['apply_s']:.3f} s | {r['durable_floor_s']:.3f} s "
                f"| {r['cache_floor_s']:.3f} s | **{r['ratio_durable']:.2f}** | {r['ratio_cache']:.2f} "
                f"| {r['apply_peak_rss_mib']:.0f} MiB | {r['load'][0]:.1f}–{r['load'][1]:.1f} |")
    return (f"| {r['what']} | {r['seconds']:.3f} s | {r['baseline']} {r['baseline_seconds']:.3f} s "
            f"| | **{r['ratio']:.2f}** | | | {r['load'][0]:.1f}–{r['load'][1]:.1f} |")


def run(sizes: list[int], kinds: list[str], reps: int, alignment: bool) -> list[dict]:
    from fluxcal.simulate.telemetry import true_calibration, write_calibration_files

    rows: list[dict] = []
    floor = [sys.executable, str(HERE / "io_floor.py")]
    print("| input → output, size | apply | durable floor | page-cache floor | apply / durable | "
          "apply / page-cache | apply peak RSS | load |")
    print("|---|---|---|---|---|---|---|---|", flush=True)
    with tempfile.TemporaryDirectory(prefix="fluxcal-readme-table-") as tmp:
        d = Path(tmp)
        files = write_calibration_files(d, true_calibration())
        tel_cal = ["--ground", str(files["ground"]), "--offsets", str(files["offsets"]), "--alignment",
                   str(files["alignment"])]
        for n in sizes:
            inputs: dict[str, tuple[Path, list[str]]] = {}
            for kind in kinds:
                src, outfmt, _ = KINDS[kind]
                if src == "imap":
                    if n > IMAP_MAX:
                        continue
                    l1a, ical = write_imap(d, n)
                    inputs[kind] = (l1a, ["--calibration", str(ical)])
                elif src in ("iaga", "imagcdf"):
                    if n > OBS_MAX:
                        continue
                    inputs[kind] = (observatory_input(d, src, n), ["--calibration", str(OBS_CALIBRATION)])
                else:
                    p = d / f"l0_{n}.{src}"
                    if not p.exists():
                        write_l0(p, n)
                    inputs[kind] = (p, tel_cal)
                inp, cal = inputs[kind]
                out = d / f"out_{kind}.{outfmt}"
                l0 = _load()
                walls, (rx, _, _) = _alternate(
                    [_apply_cmd(inp, out, cal), [*floor, "--durable", str(inp), str(d / f"floor.{outfmt}")],
                     [*floor, str(inp), str(d / f"floor_cache.{outfmt}")]], rounds(n, reps), warm=n <= 2_000_000)
                rows.append(_row(kind, n, walls, rx, (l0, _load())))
                print(_md(rows[-1]), flush=True)
                for p in (out, d / f"floor.{outfmt}", d / f"floor_cache.{outfmt}"):
                    p.unlink(missing_ok=True)
            if alignment and "cdf" in inputs and n == max(s for s in sizes if s <= 2_000_000):
                rows += _alignment_rows(d, inputs["cdf"][0], files, n, reps)
            for p, _ in inputs.values():
                p.unlink(missing_ok=True)
    return rows


def _alignment_rows(d: Path, l0: Path, files: dict, n: int, reps: int) -> list[dict]:
    """``apply`` with an alignment series (24 and 1,000 slerped events) / with the constant alignment."""
    rows = []
    series24 = bench_io._series_alignment(d, l0)
    series1000 = _series(d, series24, 1000)
    base = ["--ground", str(files["ground"]), "--offsets", str(files["offsets"])]
    const = _apply_cmd(l0, d / "const.cdf", [*base, "--alignment", str(files["alignment"])])
    for events, path in ((24, series24), (1000, series1000)):
        l0ad = _load()
        (fs, fc), _ = _alternate([_apply_cmd(l0, d / "series.cdf", [*base, "--alignment", str(path)]), const], reps)
        rows.append({"what": f"time-varying alignment ({events} slerped events), L0 CDF → L1 CDF, {n:.0e} records",
                     "seconds": float(np.median(fs)), "baseline": "constant alignment",
                     "baseline_seconds": float(np.median(fc)), "ratio": paired_ratio(fs, fc), "rounds": len(fs),
                     "load": (l0ad, _load())})
        print(_md(rows[-1]), flush=True)
    return rows


def _series(d: Path, series24: Path, events: int) -> Path:
    """The 24-event series resampled to ``events`` events over the same span (angles interpolated, plus a
    0.05° wobble so that consecutive rotations differ)."""
    doc = json.loads(series24.read_text())
    s = doc["series"]
    t = np.array([np.datetime64(e["time"].rstrip("Z"), "ns").astype(np.int64) for e in s], np.float64)
    tt = np.linspace(t[0], t[-1], events)
    out = []
    for k, ti in enumerate(tt):
        e = {"event": f"r{k}", "time": f"{np.datetime_as_string(np.datetime64(int(ti), 'ns'), unit='ms')}Z",
             "sigma": s[0]["sigma"]}
        for a in ("alpha_deg", "beta_deg", "gamma_deg"):
            e[a] = float(np.interp(ti, t, [x[a] for x in s]) + 0.05 * np.sin(0.37 * k))
        out.append(e)
    doc["series"] = out
    path = d / f"ALIGNMENT_series{events}.json"
    path.write_text(json.dumps(doc, indent=1))
    return path


#: The largest size of the one-run RSS rows for IMAP and the observatory kinds (their inputs are made up
#: to it; the ratio table stops at :data:`IMAP_MAX` / :data:`OBS_MAX`).
RSS_MAX = 20_000_000


def rss_rows(sizes: list[int], kinds: list[str]) -> list[dict]:
    """Peak RSS and wall of one ``apply`` per kind at each size (IMAP and the observatory kinds: up to
    :data:`RSS_MAX`, 2e7)."""
    from fluxcal.simulate.telemetry import true_calibration, write_calibration_files

    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="fluxcal-readme-rss-") as tmp:
        d = Path(tmp)
        files = write_calibration_files(d, true_calibration())
        tel_cal = ["--ground", str(files["ground"]), "--offsets", str(files["offsets"]), "--alignment",
                   str(files["alignment"])]
        for n in sizes:
            for kind in kinds:
                src, outfmt, what = KINDS[kind]
                if src == "imap":
                    if n > RSS_MAX:
                        continue
                    inp, ical = write_imap(d, n)
                    cal = ["--calibration", str(ical)]
                elif src in ("iaga", "imagcdf"):
                    if n > RSS_MAX:
                        continue
                    inp, cal = observatory_input(d, src, n), ["--calibration", str(OBS_CALIBRATION)]
                else:
                    inp, cal = d / f"l0_{n}.{src}", tel_cal
                    if not inp.exists():
                        write_l0(inp, n)
                l0 = _load()
                wall, rss = bench_io._run(_apply_cmd(inp, d / f"out.{outfmt}", cal))
                rows.append({"what": what, "records": n, "apply_s": wall, "apply_peak_rss_mib": rss,
                             "load": (l0, _load())})
                print(f"| {what}, {n:.0e} records, one run | {wall:.2f} s | peak RSS **{rss:.0f} MiB** "
                      f"| load {l0:.1f}–{_load():.1f} |", flush=True)
                (d / f"out.{outfmt}").unlink(missing_ok=True)
                if src in ("imap", "iaga", "imagcdf"):
                    inp.unlink()
            for p in d.glob(f"l0_{n}.*"):
                p.unlink()
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1e3,2e4,2e5,2e6,2e7",
                    help="records, comma-separated (default 1e3,2e4,2e5,2e6,2e7)")
    ap.add_argument("--kinds", default="cdf,csv,nc,imap,iaga,imagcdf",
                    help="input kinds: cdf, csv, nc, imap, iaga (IAGA-2002 observatory data), imagcdf (ImagCDF)")
    ap.add_argument("--reps", type=int, default=5, help="timed rounds up to 2e5 records (min kept; at most 3 up "
                    "to 2e6, one above), after one warm-up round")
    ap.add_argument("--no-alignment", action="store_true", help="skip the time-varying alignment rows")
    ap.add_argument("--rss-sizes", default="", help="sizes run once per kind for the peak RSS only (e.g. 2e7)")
    ap.add_argument("--json", default=None, help="also write the rows as JSON")
    a = ap.parse_args(argv)
    sizes = [int(float(x)) for x in a.sizes.split(",")]
    kinds = [k for k in a.kinds.split(",") if k]
    bad = [k for k in kinds if k not in KINDS]
    if bad:
        ap.error(f"unknown kind {bad[0]!r} (expected one of {', '.join(KINDS)})")
    print(f"load before: {_load():.2f}; {os.cpu_count()} CPUs; python {sys.version.split()[0]}", flush=True)
    rows = run(sizes, kinds, a.reps, not a.no_alignment)
    rows += rss_rows([int(float(x)) for x in a.rss_sizes.split(",") if x], kinds)
    print(f"load after: {_load():.2f}", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
