"""Where users wait (issue 15): ``apply`` against its I/O floor, memory against file length, start-up,
the 10,000-event in-flight fit, the simulators' memory, dask folder mode against one process.

Every figure is a ratio to a floor or peer measured in the same run, on the same machine, each
command a fresh process (``python -m fluxcal ...``), run alternately with its floor, min of 3:

* ``apply`` CDF→CDF and CSV→CDF / ``benchmarks/io_floor.py --durable`` (read the same L0 whole with
  cdflib / pandas, write the same ten L1 variables once each with cdflib, no calibration, fsync and
  rename into place as ``apply`` does);
* peak RSS of ``apply`` CDF→CDF at 4N records / at N (``ru_maxrss`` of the child, ``os.wait4``):
  1 means memory independent of file length;
* ``fluxcal --help`` / ``python -c "import numpy"`` (min of 10);
* ``fluxcal inflight fit`` of 10,000 simulated SAM-C events / ``pandas.read_csv`` of the same
  EVENTS.csv (its I/O floor); the absolute wall is in the note (target < 10 s);
* peak RSS of ``simulate telemetry`` (1e7 samples to CSV) / 1 GiB, and of ``simulate samc`` at
  10,000 events / at 1,000 events;
* ``fluxcal apply FOLDER`` (default: falls back to one process on small machines) and with
  ``--workers 2`` (a local dask cluster) / one process calling ``apply_file`` on each file.

Bytecode caching is on for the children (``PYTHONDONTWRITEBYTECODE`` removed) and every command
runs once before it is timed, so the figures are those of an installed package.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _run(cmd: list[str]) -> tuple[float, float]:
    """Wall seconds and peak RSS (MiB) of one child process; raises on failure.

    The peak RSS is GNU time's ``%M`` (``/usr/bin/time`` is the parent that forks the command):
    ``ru_maxrss`` of a child forked from this big process would include this process's own RSS
    at the fork.  Without ``/usr/bin/time`` the kernel's ``VmHWM`` of the child is polled.
    """
    timer = Path("/usr/bin/time")
    with tempfile.NamedTemporaryFile("r", suffix=".rss") as rss:
        full = [str(timer), "-f", "%M", "-o", rss.name, *cmd] if timer.exists() else cmd
        t0 = time.perf_counter()
        p = subprocess.Popen(full, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        hwm = 0
        err_b = b""
        if timer.exists():
            _out, err_b = p.communicate()  # the exit seen at once: no 10 ms polling steps in the wall time
        while p.poll() is None:
            try:
                for line in Path(f"/proc/{p.pid}/status").read_text().splitlines():
                    if line.startswith("VmHWM:"):
                        hwm = max(hwm, int(line.split()[1]))
            except (OSError, ValueError):
                pass
            time.sleep(0.01)
        wall = time.perf_counter() - t0
        if not timer.exists() and p.stderr:
            err_b = p.stderr.read()
        err = err_b.decode()
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd[:4])} ... failed ({p.returncode}): {err[-300:]}")
        if timer.exists():
            hwm = int(Path(rss.name).read_text().split()[-1])
    return wall, hwm / 1024


def _want(part: str) -> bool:
    """``FLUXCAL_BENCH_IO_PARTS=rss,simulate`` runs only those parts (apply, rss, help, fit, simulate, dask)."""
    parts = os.environ.get("FLUXCAL_BENCH_IO_PARTS")
    return not parts or part in parts.split(",")


def _alternate(cmds: list[list[str]], reps: int = 3) -> list[float]:
    """Min wall of each command over ``reps`` alternating rounds (after one untimed warm-up round)."""
    for c in cmds:
        _run(c)
    best = [float("inf")] * len(cmds)
    for _ in range(reps):
        for i, c in enumerate(cmds):
            best[i] = min(best[i], _run(c)[0])
    return best


def _fluxcal(*args: str) -> list[str]:
    return [sys.executable, "-m", "fluxcal", *args]


def _l0(folder: Path, n: int, fmt: str) -> Path:
    """An L0 file of ``n`` records: a simulated piece (all ranges, switches, saturation) tiled in time."""
    from fluxcal.simulate.telemetry import TelemetrySim, simulate_telemetry, write_l0_cdf, write_l0_stream

    piece = simulate_telemetry(min(n, 1 << 18), seed=5)
    reps = -(-n // piece.time_ns.size)
    t = piece.time_ns[0] + np.arange(n, dtype=np.int64) * np.int64(31_250_000)
    digits = np.tile(piece.digits, (reps, 1))[:n]
    rng = np.tile(piece.range, reps)[:n]
    temp = np.tile(piece.temperature_C, reps)[:n]
    path = folder / f"l0_{n}.{fmt}"
    if fmt == "cdf":
        write_l0_cdf(path, time_ns=t, range_index=rng, digits=digits.astype(np.int32), temperature_C=temp,
                     instrument="selene-lmag")
    else:
        zeros = np.zeros((n, 3))
        write_l0_stream(path, [TelemetrySim(t, rng, digits, temp, zeros, zeros, np.zeros(n, bool), piece.calibration)])
    return path


def run(quick: bool = False) -> list[dict]:
    from fluxcal.simulate.telemetry import true_calibration, write_calibration_files

    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="fluxcal-bench-io-") as tmp:
        d = Path(tmp)
        files = write_calibration_files(d, true_calibration())
        ctx = {"d": d, "files": files, "quick": quick, "ov": ["--overwrite"] if _has_overwrite() else [],
               "cal": ["--ground", str(files["ground"]), "--offsets", str(files["offsets"]), "--alignment",
                       str(files["alignment"]), "--no-progress"]}
        for part, fn in (("apply", _bench_apply), ("rss", _bench_rss), ("help", _bench_help), ("fit", _bench_fit),
                         ("simulate", _bench_simulate), ("dask", _bench_dask)):
            if _want(part):
                rows += fn(ctx)
    return rows


def _bench_apply(c: dict) -> list[dict]:
    """``apply`` CDF->CDF and CSV->CDF against the durable I/O floor (its output fsynced and renamed into
    place, as ``apply`` publishes), alternately, min of 3 (``readme_table.py``: both floors, every size)."""
    rows, d = [], c["d"]
    floor = [sys.executable, str(HERE / "io_floor.py"), "--durable"]
    for fmt, n in (("cdf", 200_000 if c["quick"] else 2_000_000), ("csv", 100_000 if c["quick"] else 1_000_000)):
        l0 = _l0(d, n, fmt)
        out = d / f"l1_{fmt}.cdf"
        fx, fl = _alternate([_fluxcal("apply", str(l0), *c["cal"], "--out", str(out), *c["ov"]),
                             [*floor, str(l0), str(d / "floor.cdf")]], reps=2 if c["quick"] else 3)
        rows.append({"name": f"apply {fmt.upper()}->CDF, {n:.0e} records", "seconds": fx,
                     "baseline": "durable I/O floor (io_floor.py --durable)", "baseline_seconds": fl, "ratio": fx / fl,
                     "note": "ratio = fluxcal / floor (target <= 1.3)"})
        if fmt == "cdf":  # the same file with a time-varying alignment (slerped series) against the constant one
            series = _series_alignment(d, l0)
            cal_series = [*c["cal"][:4], "--alignment", str(series), "--no-progress"]
            fs, fc = _alternate([_fluxcal("apply", str(l0), *cal_series, "--out", str(out), *c["ov"]),
                                 _fluxcal("apply", str(l0), *c["cal"], "--out", str(d / "l1_const.cdf"), *c["ov"])],
                                reps=2 if c["quick"] else 3)
            rows.append({"name": f"apply CDF->CDF, time-varying alignment, {n:.0e} records", "seconds": fs,
                         "baseline": "the same with a constant alignment", "baseline_seconds": fc, "ratio": fs / fc,
                         "note": "ratio = series / constant (target <= 1.2); 24 events slerped"})
            (d / "l1_const.cdf").unlink(missing_ok=True)
        out.unlink(missing_ok=True)
        l0.unlink()
    return rows


def _series_alignment(d: Path, l0: Path) -> Path:
    """ALIGNMENT.json with a series of 24 events spread over the L0 file's span (angles drifting by 0.1°)."""
    import json

    import cdflib

    from fluxcal.simulate.telemetry import calibration_dicts, true_calibration

    ep = cdflib.CDF(str(l0)).varget("Epoch")
    t0, t1 = (np.datetime64(int(x), "ns") for x in cdflib.cdfepoch.to_datetime(np.array([ep[0], ep[-1]]))
              .astype("datetime64[ns]").astype(np.int64))
    doc = calibration_dicts(true_calibration())["alignment"]
    times = t0 + (np.arange(24) * ((t1 - t0) / 23)).astype("timedelta64[ns]")
    sig = {"alpha_deg": 0.01, "beta_deg": 0.02, "gamma_deg": 0.01}
    doc["series"] = [{"event": f"e{k}", "time": f"{np.datetime_as_string(t, unit='ms')}Z",
                      "alpha_deg": doc["alpha_deg"] + 0.1 * np.sin(k), "beta_deg": doc["beta_deg"] + 0.05 * k / 24,
                      "gamma_deg": doc["gamma_deg"] - 0.1 * np.cos(k), "sigma": sig} for k, t in enumerate(times)]
    path = d / "ALIGNMENT_series.json"
    path.write_text(json.dumps(doc, indent=1))
    return path


def _bench_rss(c: dict) -> list[dict]:
    """Peak RSS of ``apply`` CDF->CDF at 4N records against N (N = 4e6, 16 chunks: the heap reaches its
    working size within the first dozen chunks, while the write-behind queue fills and the allocator
    settles, and stays there: a 2-GiB L0 peaks at the same ~260 MiB)."""
    d, n1 = c["d"], 500_000 if c["quick"] else 4_000_000
    rss = []
    for n in (n1, 4 * n1):
        l0 = _l0(d, n, "cdf")
        out = d / f"rss_{n}.cdf"
        rss.append(_run(_fluxcal("apply", str(l0), *c["cal"], "--out", str(out)))[1])
        out.unlink()
        l0.unlink()
    return [{"name": f"apply CDF->CDF peak RSS, {4 * n1:.0e} vs {n1:.0e} records", "seconds": None,
             "baseline": f"peak RSS at {n1:.0e}", "baseline_seconds": None, "ratio": rss[1] / rss[0],
             "note": f"{rss[0]:.0f} MiB -> {rss[1]:.0f} MiB (1 = independent of length)"}]


def _bench_help(c: dict) -> list[dict]:
    helps = _alternate([_fluxcal("--help"), [sys.executable, "-c", "import numpy"]], reps=10)
    return [{"name": "fluxcal --help start-up", "seconds": helps[0], "baseline": "python -c 'import numpy'",
             "baseline_seconds": helps[1], "ratio": helps[0] / helps[1], "note": "target <= 1.5 (min of 10)"}]


def _bench_fit(c: dict) -> list[dict]:
    """The in-flight fit of 10,000 events through the CLI against reading its EVENTS.csv; samc's memory."""
    d, ne = c["d"], 1000 if c["quick"] else 10_000
    ev = d / "EVENTS.csv"
    sim_wall, sim_rss = _run(_fluxcal("simulate", "samc", "--events", str(ne), "--seed", "1", "--out", str(ev)))
    # its own output name: ALIGNMENT.json is the calibration the apply and folder parts use
    fit = _fluxcal("inflight", "fit", str(ev), "--out", str(d / "ALIGNMENT_fit.json"), *c["ov"])
    pd_read = [sys.executable, "-c", f"import pandas as pd; pd.read_csv({str(ev)!r}, engine='c')"]
    fx, fl = _alternate([fit, pd_read], reps=2 if c["quick"] else 1)
    ne_small = max(ne // 10, 10)
    small_rss = _run(_fluxcal("simulate", "samc", "--events", str(ne_small), "--seed", "1", "--out",
                              str(d / "EV_small.csv")))[1]
    size = ev.stat().st_size / 2**20
    ev.unlink()
    return [{"name": f"inflight fit, {ne} events (CLI)", "seconds": fx, "baseline": "pandas.read_csv of EVENTS.csv",
             "baseline_seconds": fl, "ratio": fx / fl, "note": f"wall {fx:.1f} s (target < 10 s at 10,000 events)"},
            {"name": f"simulate samc peak RSS, {ne} vs {ne_small} events", "seconds": sim_wall,
             "baseline": f"peak RSS at {ne_small} events", "baseline_seconds": None, "ratio": sim_rss / small_rss,
             "note": f"{small_rss:.0f} MiB -> {sim_rss:.0f} MiB, EVENTS.csv {size:.0f} MiB"}]


def _bench_simulate(c: dict) -> list[dict]:
    ns = 1_000_000 if c["quick"] else 10_000_000
    wall, trss = _simulate_cmd(c["d"], ns)
    (c["d"] / "sim_l0.csv").unlink()
    return [{"name": f"simulate telemetry peak RSS, {ns:.0e} samples to CSV", "seconds": wall,
             "baseline": "1 GiB", "baseline_seconds": None, "ratio": trss / 1024,
             "note": f"{trss:.0f} MiB (target < 1 GiB)"}]


def _bench_dask(c: dict) -> list[dict]:
    """``apply FOLDER`` (default, and forced onto a local dask cluster) against one process looping."""
    d, files = c["d"], c["files"]
    folder = d / "days"
    folder.mkdir()
    nd = 50_000 if c["quick"] else 400_000
    for k in range(4):
        _l0(d, nd, "cdf").rename(folder / f"day{k}.cdf")
    outd = d / "l1days"
    outd.mkdir()
    loop = [sys.executable, "-c",
            "import sys; from pathlib import Path; from fluxcal.pipeline import apply_file, load_calibration; "
            f"sets = [load_calibration({str(files['ground'])!r}, {str(files['offsets'])!r}, "
            f"{str(files['alignment'])!r})]; "
            f"[apply_file(f, Path({str(outd)!r}) / (f.stem + '_loop.cdf'), sets) "
            f"for f in sorted(Path({str(folder)!r}).glob('*.cdf'))]"]
    cmd = _fluxcal("apply", str(folder), *c["cal"], "--out", str(outd), *c["ov"])
    default, forced, one = _alternate([cmd, [*cmd, "--workers", "2"], loop], reps=1 if c["quick"] else 2)
    return [{"name": "apply FOLDER (4 files), default", "seconds": default,
             "baseline": "one process, apply_file per file", "baseline_seconds": one, "ratio": default / one,
             "note": "default falls back to one process on <= 2 cores"},
            {"name": "apply FOLDER (4 files), --workers 2 (dask)", "seconds": forced,
             "baseline": "one process, apply_file per file", "baseline_seconds": one, "ratio": forced / one,
             "note": "a local dask cluster, forced"}]


def _simulate_cmd(d: Path, n: int) -> tuple[float, float]:
    (d / "simcal").mkdir(exist_ok=True)
    return _run(_fluxcal("simulate", "telemetry", "--samples", str(n), "--seed", "1", "--out", str(d / "sim_l0.csv"),
                         "--calibration-dir", str(d / "simcal")))


_OVERWRITE: bool | None = None


def _has_overwrite() -> bool:
    """Whether the CLI refuses existing outputs unless ``--overwrite`` is given (it is being added)."""
    global _OVERWRITE
    if _OVERWRITE is None:
        r = subprocess.run(_fluxcal("apply", "--help"), env=_env(), capture_output=True, text=True)
        _OVERWRITE = "--overwrite" in r.stdout
    return _OVERWRITE


if __name__ == "__main__":
    for r in run(quick="--quick" in sys.argv):
        print(r)
