"""Drivers: one L0 file to one L1 file (streaming), and a directory in parallel (dask).

:func:`apply_file` reads the L0 file in chunks, calibrates each chunk and appends it to
an atomic writer, so memory stays bounded by a few chunks whatever the file size; range
switches across chunk boundaries are flagged exactly as in one pass (a one-chunk
look-ahead).  Every input record yields one output record, in order.

:func:`apply_directory` runs :func:`apply_file` on every L0 file of a folder on a
dask.distributed cluster (a ``LocalCluster`` by default, or ``scheduler="tcp://..."``),
with a tqdm progress bar.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from fluxcal.calibration.model import Calibration
from fluxcal.errors import InputError
from fluxcal.io.guard import check_out_folder, generation_date
from fluxcal.io.limits import file_sha256
from fluxcal.pipeline.chain import calibrate_arrays, make_tables, resolve_engine
from fluxcal.pipeline.quality import digit_flags
from fluxcal.pipeline.readers import DEFAULT_CHUNK, InputReader, L0Chunk, auto_chunk, iter_l0, reader_for
from fluxcal.pipeline.writers import open_writer

__all__ = ["FolderRefused", "RunSummary", "apply_directory", "apply_file", "calibrate_l0", "iter_calibrated"]


@dataclass(frozen=True)
class RunSummary:
    """What one run did: records in/out, flagged records per bit, output path."""

    input: str
    output: str
    records: int
    flagged: int
    bit_counts: dict[str, int]

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary (what ``fluxcal apply`` prints)."""
        return {"input": self.input, "output": self.output, "records": self.records, "flagged": self.flagged,
                "bit_counts": self.bit_counts}


def _check_sets(sets: list[Calibration], instrument: str | None) -> None:
    if not sets:
        raise InputError("calibration", None, "at least one calibration set", "none")
    for s in sets:
        if instrument is not None and s.instrument != instrument:
            raise InputError("calibration", None, f"calibrations of {instrument!r}", repr(s.instrument))


def _check_spin_kind(reader: InputReader, sets: list[Calibration], path: Path) -> None:
    """A SPIN.json (its intervals: provenance kind ``spin``) only on spinner data, and nothing else on them."""
    for s in sets:
        if (s.provenance.get("kind") == "spin") != reader.spin:
            srcs = s.provenance.get("sources")
            first = next(iter(srcs.values()), None) if isinstance(srcs, dict) and srcs else None
            src = str(s.provenance.get("source") or first or s.provenance.get("label") or "calibration")
            if reader.spin:
                raise InputError(src, None, f"a spin calibration (SPIN.json) for the spinner data {path.name}",
                                 f"a calibration of {s.instrument!r}")
            raise InputError(src, None, f"a calibration for {reader.kind} {path.name}",
                             f"a spin calibration (SPIN.json, {s.instrument!r}) that applies to spinner data only "
                             "(time, bx, by, bz, spin_phase_deg)")


_Chunk = TypeVar("_Chunk", bound=L0Chunk)


def _with_neighbours(it: Iterator[_Chunk]) -> Iterator[tuple[_Chunk, float | None, float | None]]:
    prev_last = None
    held = None
    for ch in it:
        if len(ch) == 0:
            continue
        if held is not None:
            yield held, prev_last, float(ch.range[0])
            prev_last = float(held.range[-1])
        held = ch
    if held is not None:
        yield held, prev_last, None


def iter_calibrated(chunks: Iterator[L0Chunk], sets: list[Calibration], with_sigma: bool = True,
                    engine: str = "auto", digit_min: float | None = None, digit_max: float | None = None,
                    sensor: str | None = None, reader: InputReader | None = None) -> Iterator[dict[str, np.ndarray]]:
    """Calibrate a stream of L0 chunks; yields L1 chunk dictionaries (see :mod:`.writers`).

    ``sets``: :class:`~fluxcal.calibration.model.Calibration` objects (their sensor ``sensor``).  Every
    flag is set by :func:`~fluxcal.pipeline.chain.calibrate_arrays` from the calibration's own count
    limits; ``digit_min``/``digit_max`` optionally add a stricter check of the raw counts.  A chunk's
    optional ``rescale`` attribute (N,) is the per-sample count factor.  ``reader``: the input kind's
    :meth:`~fluxcal.pipeline.readers.InputReader.flags` are OR-ed in before and its
    :meth:`~fluxcal.pipeline.readers.InputReader.finish` applied after each chunk (with the sensor of the
    highest-priority calibration).
    """
    tables = make_tables(sets, sensor)
    last = tables.sensors[-1]
    engine = resolve_engine(engine)  # "auto": the C kernel when installed (no numba start-up)
    if engine == "numba" and not tables.numpy_only:
        _warm_behind(tables, with_sigma)  # the JIT kernel loads while the first chunks are read
    for ch, prev_r, next_r in _with_neighbours(chunks):
        q = None if reader is None else reader.flags(ch, last)
        if digit_min is not None or digit_max is not None:
            dq = digit_flags(ch.digits, -np.inf if digit_min is None else digit_min,
                             np.inf if digit_max is None else digit_max)
            q = dq if q is None else q | dq
        out = calibrate_arrays(ch.time_ns, ch.range, ch.digits, ch.temperature_C, q, sets, tables, with_sigma,
                               engine, getattr(ch, "rescale", None), sensor, prev_r, next_r)
        out["range"] = ch.range
        yield out if reader is None else reader.finish(out, ch, last, with_sigma)


def _warm_behind(tables: Any, with_sigma: bool) -> None:
    """Start :func:`~fluxcal.pipeline.chain.warm_kernels` on a daemon thread (errors there are left to
    the real call, which raises them; numba's compiler lock makes that call wait for the load)."""
    import threading

    from fluxcal.pipeline.chain import warm_kernels

    def work() -> None:
        from fluxcal.io.guard import block_interrupts_in_this_thread

        block_interrupts_in_this_thread()
        try:
            warm_kernels(tables, with_sigma, parallel=True)
        except Exception:  # the first real call reports it
            pass

    threading.Thread(target=work, name="fluxcal-warm-kernels", daemon=True).start()


def calibrate_l0(l0: str | os.PathLike[str], sets: list[Calibration], chunk_size: int = DEFAULT_CHUNK,
                 with_sigma: bool = True, engine: str = "auto") -> dict[str, np.ndarray]:
    """Calibrate a whole L0 file in memory (convenience for small files and tests)."""
    parts = list(iter_calibrated(iter_l0(l0, chunk_size), sets, with_sigma, engine))
    keys = ("time_ns", "b_sensor", "b_sc", "sigma_sensor", "sigma_sc", "quality", "range", "set_index")
    return {k: np.concatenate([p[k] for p in parts]) for k in keys}


def apply_file(l0: str | os.PathLike[str], out: str | os.PathLike[str], sets: list[Calibration],
               chunk_size: int | None = None, with_sigma: bool = True, engine: str = "auto",
               progress: bool = False, compression: int = 0, reader: InputReader | None = None,
               instrument: str | None = None) -> RunSummary:
    """Calibrate one input file into one L1 file (``.csv``, ``.cdf`` or ``.nc``), atomically: the one file
    driver of every input kind.

    Every calibration is first checked against the data (:func:`fluxcal.pipeline.match.check_calibrations`:
    the instrument the file names, or ``instrument`` — ``--instrument`` — where it names none; refused in one
    line otherwise).  What the run falls back on is said: the calibrations' own fallbacks and hidden sets
    (from their provenance), the records outside every calibration's validity and those in uncalibrated
    ranges (:class:`fluxcal.pipeline.fallbacks.RunLog`), each as one ``fluxcal: warning:`` line on stderr
    once the output is written and in the output's ``Calibration_warnings`` (CDF and NetCDF global
    attributes); what was assumed (an instrument taken from the calibration, the nominal attitude) as
    ``fluxcal: note:`` lines and ``Calibration_notes``.

    ``reader`` (:class:`~fluxcal.pipeline.readers.InputReader`; default :func:`~fluxcal.pipeline.readers.reader_for`
    the file: fluxcal's L0 CSV/CDF or an IMAP MAG L1A CDF) says how the file is read, which sensor of the
    calibrations its counts come from, and what its format adds to the output.  Chunks are read and
    calibrated on this thread and written on a second one (:func:`write_behind`); ``chunk_size`` records
    per chunk (None: :func:`~fluxcal.pipeline.readers.auto_chunk` of the file's record count, so that the two
    threads overlap in a file of a few chunks too); ``compression`` is the gzip level 0-9 of a CDF output's
    record data.

    Raises
    ------
    InputError
        A structurally bad L0 file or calibration; no output file is left behind.
    """
    from fluxcal.pipeline.quality import BITS

    _check_sets(sets, None)
    l0 = Path(l0)
    out = Path(out)
    if out.resolve() == l0.resolve():
        raise InputError("--out", None, "an output path different from the input", str(out))
    reader = reader or reader_for(l0)
    _check_spin_kind(reader, sets, l0)
    from fluxcal.pipeline.fallbacks import RunLog
    from fluxcal.pipeline.match import check_calibrations, said_before

    notes = check_calibrations(reader, l0, sets, instrument)  # the calibration must belong to the data
    sensor = reader.sensor(l0, sets)
    prov = "; ".join(f"set {i}: {s.provenance.get('label', '')} {s.provenance.get('sources', '')}".strip()
                     for i, s in enumerate(sets))
    meta: dict[str, Any] = {"instrument": sets[0].instrument, "output": str(out), "input": l0.name, "provenance": prov,
            "input_sha256": _Sha256Behind(l0) if l0.is_file() else "",
            "generation_date": generation_date(l0)}  # from the input: a rerun writes the same bytes
    meta["attributes"] = _calibration_attributes(sets)  # (HG) which stored set supplied what; fallbacks
    meta = reader.metadata(l0, sets, meta, sets[-1].sensor(sensor))
    warned, noted = said_before(sets)  # (the command that made the sets has said these)
    meta["attributes"] = att = dict(meta.get("attributes") or {})  # completed after the run (RunLog)
    att["Calibration_warnings"] = " | ".join(warned) or "none"
    att["Calibration_notes"] = " | ".join(noted + notes) or "none"
    log = RunLog()
    counts = dict.fromkeys(BITS, 0)
    n = flagged = 0
    bar = None
    if progress:
        from tqdm import tqdm

        # a total (exact for CDF, estimated from the size for CSV) gives the bar its rate and ETA
        bar = tqdm(total=reader.records(l0), unit="rec", unit_scale=True, desc=l0.name, leave=False)
    if chunk_size is None:
        chunk_size = auto_chunk(reader.records(l0))
    try:
        with open_writer(out, meta, compression) as w:
            parts = iter_calibrated(reader.chunks(l0, chunk_size), sets, with_sigma, engine, sensor=sensor,
                                    reader=reader)
            for part in write_behind(w, parts, owned=True):  # only the quality is read below
                q = part["quality"]
                n += len(q)
                flagged += int(np.count_nonzero(q))
                for name, bit in BITS.items():
                    counts[name] += int(np.count_nonzero(q & bit))
                log.add(part)
                if bar is not None:
                    bar.update(len(q))
            run_warnings = log.warnings(l0.name, "every SPIN.json interval" if reader.spin
                                        else "the validity of every calibration")
            if run_warnings:  # the writer's global attributes are written when it closes (CDF) or updated then
                w.meta.setdefault("attributes", {})["Calibration_warnings"] = " | ".join(warned + run_warnings)
    except OSError as exc:  # disk full, folder removed, ...: the writer has removed its temporary file
        raise InputError(str(out), None, "room to write the output", f"{exc.strerror or exc}",
                         "free disk space or choose another --out") from None
    finally:
        if bar is not None:
            if bar.total is not None and bar.n != bar.total:
                bar.total = bar.n  # the CSV estimate, corrected
            bar.refresh()  # the final count drawn, also for a run shorter than tqdm's redraw interval
            bar.close()
    import sys

    for line in notes:  # once the output is written (a refused run prints its one error line only)
        print(f"fluxcal: note: {line}", file=sys.stderr)
    for line in run_warnings:
        print(f"fluxcal: warning: {line}", file=sys.stderr)
    return RunSummary(str(l0), str(out), n, flagged, counts)


class _Sha256Behind:
    """The SHA-256 of a file, computed on a thread (hashlib releases the GIL) while the run goes on;
    ``str()`` waits for it (the writers call it when they write the global attributes)."""

    def __init__(self, path: Path) -> None:
        import threading

        self._hex: str | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, args=(path,), name="fluxcal-sha256", daemon=True)
        self._thread.start()

    def _work(self, path: Path) -> None:
        from fluxcal.io.guard import block_interrupts_in_this_thread

        block_interrupts_in_this_thread()  # Ctrl-C goes to the main thread, which unwinds the run
        try:
            self._hex = file_sha256(path)
        except BaseException as exc:  # raised where the value is used
            self._error = exc

    def __str__(self) -> str:
        self._thread.join()
        if self._error is not None:
            raise self._error
        return str(self._hex)


def write_behind(writer: Any, parts: Iterator[dict[str, np.ndarray]], depth: int = 2, owned: bool = False
                 ) -> Iterator[dict[str, np.ndarray]]:
    """Write ``parts`` with ``writer`` on a second thread while the caller's thread makes the next ones.

    Yields each part once it is queued for writing (in order; at most ``depth`` parts wait, so
    memory stays bounded by ``depth + 2`` chunks).  The writer thread calls ``writer.write(part)``,
    or, for a writer with ``prepare``/``write_prepared`` (the CDF writer), ``write_prepared`` of what
    ``prepare`` made in the caller's thread (the conversions then run beside the previous chunk's
    file writes).  File writes and numpy's loops release the GIL, and so does the JIT kernel (the
    compiled one runs in short blocks), so writing overlaps reading and calibrating.  The output is
    byte-identical to writing in the caller's thread.  ``owned``: the parts are the caller's own (made
    for this write), so ``prepare`` may put fill values into their float arrays in place.

    Raises
    ------
    Exception
        The first error of the writer thread (e.g. ``OSError`` on a full disk), raised in the
        caller's thread at the next part or at the end; nothing more is written after it.  An
        exception in the caller's thread (including ``KeyboardInterrupt``) stops the writer after
        the parts already queued, before it propagates.
    """
    import queue
    import threading

    q: queue.Queue[dict[str, np.ndarray] | None] = queue.Queue(maxsize=max(1, depth))
    failed: list[BaseException] = []
    prepare, write = getattr(writer, "prepare", None), getattr(writer, "write_prepared", None)
    if prepare is None or write is None:
        prepare, write = None, writer.write

    def work() -> None:
        from fluxcal.io.guard import block_interrupts_in_this_thread

        block_interrupts_in_this_thread()  # Ctrl-C goes to the main thread, which unwinds the run
        while True:
            item = q.get()
            if item is None:
                return
            if failed:
                continue  # drain: the producer must never block on a dead writer
            try:
                write(item)
            except BaseException as exc:  # handed to the caller's thread
                failed.append(exc)

    th = threading.Thread(target=work, name="fluxcal-write-behind", daemon=True)
    th.start()
    try:
        for part in parts:
            if failed:
                break
            q.put(part if prepare is None else prepare(part, owned=owned))
            yield part
    finally:
        q.put(None)
        th.join()
    if failed:
        raise failed[0]


def _calibration_attributes(sets: list[Calibration]) -> dict[str, str]:
    """Extra L1 global attributes from the calibrations' provenance (HG, additive): the store's layering
    (``l1_attributes``, :meth:`fluxcal.store.layers.Layering.attributes`) and any range whose offsets fell
    back to the profile's defaults (``Calibration_offset_fallback_ranges``; absent when there is none)."""
    att: dict[str, str] = {}
    fb: set[int] = set()
    for s in sets:
        p = getattr(s, "provenance", None) or {}
        att.update({str(k): str(v) for k, v in (p.get("l1_attributes") or {}).items()})
        fb.update(int(r) for r in p.get("offset_fallback_ranges") or [])
    if fb:
        att["Calibration_offset_fallback_ranges"] = ", ".join(map(str, sorted(fb)))
    return att


def _task(l0: str, out: str, sets: list[Calibration], chunk_size: int | None, with_sigma: bool,
          kernel_threads: int | None = 1, compression: int = 0, instrument: str | None = None) -> dict[str, Any]:
    from fluxcal.pipeline._memory import keep_freed_memory

    keep_freed_memory()
    if kernel_threads:  # one file per worker process: no nested kernel threads (no oversubscription)
        _limit_threads(kernel_threads, l0)
    from fluxcal.io import guard

    try:
        with guard.collect() as pending:  # written, not published: the command publishes all files together
            summary = apply_file(l0, out, sets, chunk_size, with_sigma, compression=compression,
                                 instrument=instrument).to_dict()
        return {"ok": True, **summary, "pending": pending}
    except InputError as exc:
        return {"ok": False, "input": l0, "error": str(exc)}
    except (ValueError, OSError, EOFError, OverflowError, FloatingPointError, ZeroDivisionError, RecursionError,
            np.linalg.LinAlgError) as exc:
        # what a damaged file raises from the readers' libraries (the classes the command reports as bad input,
        # fluxcal.cli._safety.bad_input_message): this file is refused, the others go on; a bug is not caught
        text = " ".join(str(exc).split())[:300]
        return {"ok": False, "input": l0,
                "error": str(InputError(l0, None, "an L0 file fluxcal can read", f"{type(exc).__name__}: {text}"))}


def _limit_threads(n: int, l0: str) -> None:
    """At most ``n`` threads for numba's kernel and pyarrow's CSV parsing in this (worker) process, each set
    only where it will run: numba only when its JIT kernel is the engine (the compiled kernel, the default
    where it is installed, needs no numba, whose import costs a worker ~0.3 s), pyarrow only for a CSV
    input or when it is loaded already."""
    import sys

    if resolve_engine("auto") == "numba":
        import numba

        nmax = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]  # numba.config sets it at import
        numba.set_num_threads(max(1, min(n, nmax)))
    if l0.lower().endswith(".csv") or "pyarrow" in sys.modules:
        try:
            import pyarrow

            pyarrow.set_cpu_count(n)
        except ImportError:
            pass


class FolderRefused(InputError):
    """Some L0 files of a folder were refused; the outputs of the others are complete and published.

    ``keep_outputs``: the command's output session publishes what was written before the error ends the
    command with exit status 2 (:class:`fluxcal.io.guard.OutputSession`). ``lines``: one message per refused
    file, in file order (the command prints each as one ``fluxcal: error:`` line above its own).
    """

    keep_outputs = True

    def __init__(self, folder: str, lines: list[str], total: int, written: list[str]) -> None:
        self.lines = list(lines)
        self.written = list(written)
        super().__init__(folder, None, "every L0 file sound",
                         f"{len(lines)} of {total} files refused (each named above); the other {len(written)} "
                         f"output(s) are complete and written",
                         "fix the refused files and apply each alone, or rerun the folder with --overwrite")


def l0_files(folder: str | os.PathLike[str]) -> list[Path]:
    """The L0 files of a folder (``*.csv`` and ``*.cdf``, sorted by name)."""
    p = Path(folder)
    return sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in (".csv", ".cdf")
                  and not f.name.startswith("."))


#: Least L0 bytes per extra worker process for which a default local cluster pays (its start-up, the
#: imports and numba compilation in every worker, costs seconds; one process already runs the kernel on all
#: cores); below it, and on one or two cores, the files are calibrated in this process.
LOCAL_CLUSTER_MIN_BYTES = 256 << 20


def _local_plan(files: list[Path], n_workers: int | None) -> tuple[int, str]:
    """Workers of the local cluster (0 = calibrate in this process) and why."""
    if n_workers is not None:
        return (0, "--workers 1") if n_workers <= 1 else (min(n_workers, len(files)), "")
    cores = os.cpu_count() or 1
    nw = min(cores, len(files))
    if nw <= 1 or cores <= 2:
        return 0, f"{cores} core(s), {len(files)} file(s)"
    from fluxcal._optional import available

    if not available("distributed"):  # the core install: no cluster unless asked for (then _run_dask refuses)
        return 0, "distributed is not installed: pip install 'fluxcal[cluster]'"
    total = sum(f.stat().st_size for f in files)
    if total < LOCAL_CLUSTER_MIN_BYTES * (nw - 1):
        return 0, f"{total / 2**20:.0f} MiB of L0 on {cores} cores"
    return nw, ""


def apply_directory(folder: str | os.PathLike[str], out_dir: str | os.PathLike[str], sets: list[Calibration],
                    out_format: str = "cdf", scheduler: str | None = None, n_workers: int | None = None,
                    chunk_size: int | None = None, with_sigma: bool = True, progress: bool = True,
                    client=None, compression: int = 0, instrument: str | None = None) -> list[dict[str, object]]:
    """Calibrate every L0 file of ``folder`` into ``out_dir/<stem>_l1.<out_format>``, on dask.distributed.

    Without ``scheduler``/``client`` a ``LocalCluster`` (one single-threaded process per core)
    is started only where it pays: with ``n_workers`` > 1, or by default when the machine has
    more than two cores and at least :data:`LOCAL_CLUSTER_MIN_BYTES` of L0 per extra worker.
    Otherwise the files are calibrated one after the other in this process (the fused kernel
    is multi-threaded), and one stderr line says so.  A cluster started here is always shut
    down (workers, nanny processes) before returning, also on error or interrupt.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://host:8786``); the files must be readable
        and the output folder writable at the same paths on its workers.
    n_workers : int, optional
        Workers of the local cluster (default: decided as above; 1 = this process).
    client : distributed.Client, optional
        An existing client (then ``scheduler``/``n_workers`` are ignored; it is not closed).
    instrument : str, optional
        ``--instrument``: the data's instrument where the files name none (:func:`apply_file`).

    Returns
    -------
    list of dict
        One summary per file (``ok``, ``records``, ``flagged`` ... or ``error``), in file order.

    Raises
    ------
    InputError
        No L0 files, or an output folder that is the L0 folder or inside it (nothing is written).
    FolderRefused
        One or more files refused (:attr:`FolderRefused.lines`: one message each); the other files'
        outputs are complete and published (outside a command's session: at once).
    """
    files = l0_files(folder)
    if not files:
        raise InputError(str(folder), None, "a folder with L0 files (*.csv, *.cdf)", "none")
    check_out_folder(folder, out_dir)
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise InputError(str(out_dir), None, "an existing output folder", "no such folder", "create it first")
    if out_format not in ("cdf", "csv", "nc"):
        raise InputError("--format", None, "cdf, csv or nc", repr(out_format))
    outs = [str(out_dir / f"{f.stem}_l1.{out_format}") for f in files]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(files), unit="file", desc="fluxcal apply")
    results: dict[str, dict[str, Any]] = {}
    try:
        nw, why = (1, "") if (client is not None or scheduler) else _local_plan(files, n_workers)
        if nw == 0:
            import sys

            print(f"fluxcal: apply: {len(files)} file(s) calibrated in this process, not on a local dask cluster "
                  f"({why}; --workers N forces one, --scheduler ADDRESS uses a running cluster)", file=sys.stderr)
            for f, o in zip(files, outs):
                r = _task(str(f), o, sets, chunk_size, with_sigma, kernel_threads=None, compression=compression,
                          instrument=instrument)
                results[str(r["input"])] = r
                if bar is not None:
                    bar.update(1)
        else:
            _run_dask(files, outs, sets, chunk_size, with_sigma, scheduler, nw, client, results, bar, compression,
                      instrument)
    except BaseException:  # interrupted or failed: the finished files' temporaries go too
        from fluxcal.io import guard

        guard.adopt([p for r in results.values() for p in r.pop("pending", [])], publish_now=False)
        raise
    finally:
        if bar is not None:
            bar.close()
    ordered = [results[str(f)] for f in files]
    bad = [r for r in ordered if not r["ok"]]
    from fluxcal.io import guard

    # the sound files' outputs together (fluxcal.io.guard: the workers wrote complete temporary files), also
    # when other files were refused: those are named, one line each, and the run ends with FolderRefused
    guard.adopt([p for r in ordered for p in r.pop("pending", [])], publish_now=True)
    if bad:
        raise FolderRefused(str(folder), [str(r["error"]) for r in bad], len(files),
                            [str(r["output"]) for r in ordered if r["ok"]])
    return ordered


def _run_dask(files: list[Path], outs: list[str], sets: list[Calibration], chunk_size: int | None, with_sigma: bool,
              scheduler: str | None, n_workers: int, client, results: dict[str, dict[str, Any]], bar,
              compression: int = 0, instrument: str | None = None) -> None:
    """Run :func:`_task` for every file on dask; a cluster and client made here are closed before returning.

    A local cluster is started with interrupts held (:func:`fluxcal.io.guard.interrupts_deferred`: a
    cluster cut in half prints tracebacks at exit) and its log lines below ERROR silenced.  When the
    run fails or is interrupted, the temporary files that its worker processes had open are removed
    once the cluster is closed (workers of a remote ``scheduler`` are not this process's to clean).
    """
    import contextlib
    import logging

    from fluxcal._optional import require
    from fluxcal.io import guard

    require("distributed", "--scheduler" if scheduler else "--workers")
    # worker processes read it when they import distributed; this process's loggers are set below
    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "critical")
    from distributed import Client, LocalCluster, as_completed

    # distributed's own loggers, and asyncio's (a scheduler task cut by the cluster's close is logged as
    # "Task exception was never retrieved" when it is collected, possibly at exit): quiet for a local
    # cluster, and left quiet after a failed or interrupted run, whose teardown may log after this returns
    logs = [logging.getLogger("distributed"), logging.getLogger("asyncio")]
    levels = [lg.level for lg in logs]
    pids: list[int] = []
    ok = False
    sets_f = None

    def _restore() -> None:
        if ok:
            for lg, level in zip(logs, levels):
                lg.setLevel(level)

    with contextlib.ExitStack() as stack:
        stack.callback(_restore)
        if client is None:
            if scheduler:
                try:
                    client = Client(scheduler, timeout="10s")
                except (OSError, TimeoutError) as exc:
                    raise InputError("--scheduler", None, "the address of a running dask scheduler",
                                     f"{scheduler!r} ({type(exc).__name__})") from None
                stack.enter_context(client)
            else:
                for lg in logs:
                    lg.setLevel(logging.CRITICAL)  # an interrupted start logs teardown ERRORs
                with guard.interrupts_deferred():
                    cluster = stack.enter_context(LocalCluster(n_workers=n_workers, threads_per_worker=1,
                                                               processes=True, dashboard_address=None))
                    client = stack.enter_context(Client(cluster))
                    pids.extend(int(v) for v in client.run(os.getpid).values())
                    # an interrupt that cannot unwind: the workers are killed and their temporaries removed
                    stack.enter_context(guard.abort_hook(lambda: _remove_worker_temporaries(outs, pids, kill=True)))
                    # the broadcast too: a scatter cut in half leaves a scheduler task failing on a gone worker
                    sets_f = client.scatter(sets, broadcast=True, hash=False)
        if sets_f is None:
            sets_f = client.scatter(sets, broadcast=True, hash=False)
        futs = [client.submit(_task, str(f), o, sets_f, chunk_size, with_sigma, 1, compression, instrument,
                              pure=False)
                for f, o in zip(files, outs)]
        try:
            for fut in as_completed(futs):
                r = fut.result()
                results[str(r["input"])] = r
                if bar is not None:
                    bar.update(1)
            ok = True
        except BaseException:
            client.cancel(futs)
            stack.close()  # the client and the cluster: its workers end
            _remove_worker_temporaries(outs, pids)
            raise


def _remove_worker_temporaries(outs: list[str], pids: list[int], kill: bool = False, wait_s: float = 5.0) -> None:
    """Remove the temporary files (``.NAME.<pid>.*.part*``, :class:`~fluxcal.pipeline.writers.L1Writer`) that
    the worker processes ``pids`` left beside ``outs``, once those processes have ended (waited for up to
    ``wait_s`` seconds; ``kill``: ended with SIGKILL first, for an interrupt that cannot wait).  Another run's
    temporaries of the same outputs (other process ids) are never touched."""
    import glob
    import signal
    import time

    from fluxcal.io.guard import temp_stem

    if not pids:
        return
    if kill:
        for pid in pids:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
    deadline = time.monotonic() + wait_s
    alive = set(pids)
    while alive and time.monotonic() < deadline:
        for pid in list(alive):
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                alive.discard(pid)
            except PermissionError:
                alive.discard(pid)  # not ours: nothing of it to remove
        if alive:
            time.sleep(0.05)
    for o in outs:
        target = Path(o)
        stem = glob.escape(temp_stem(target.name))
        for pid in set(pids) - alive:
            for tmp in target.parent.glob(f".{stem}.{pid}.*.part*"):
                with contextlib.suppress(OSError):
                    tmp.unlink()
