"""IMAP MAG L1A CDFs in, IMAP-equivalent L1B out (contract section 7).

**Reader** (:func:`iter_imap_l1a`): an IMAP MAG L1A CDF as written by imap_processing
(``imap_processing.mag.l1a.mag_l1a.generate_dataset`` + ``cdf.utils.write_cdf``):

* global attribute ``Logical_source`` = ``imap_mag_l1a_{norm,burst}-{mago,magi}`` -> the sensor;
* ``epoch`` (N,) CDF_TIME_TT2000;
* ``vectors`` (N, 4): x, y, z counts on the sensor's measurement axes (MFO/MFI) and the range 0-3;
  its ``FILLVAL`` marks fill;
* ``compression_flags`` (N, 2): compressed (any non-zero value, as IMAP's ``rescale_vector``) and the
  compression width in bits (its ``FILLVAL`` of 0 is a valid value and is *not* applied); every width
  the decoder writes (0-24 bits) gives ``2^(16 − width)``, width 0 included; any other width of a
  compressed vector refuses the file.

Any numeric CDF type of ``vectors``/``compression_flags`` is read (a dataset built by hand and written
by ``write_cdf`` gets its types from the numpy dtypes); ``epoch`` may also be CDF_INT8 (TT2000 ns).

It yields :class:`ImapL1AChunk` objects (the pipeline's :class:`~fluxcal.pipeline.readers.L0Chunk`
plus the per-sample ``rescale = 2^(16 − width)`` of compressed vectors, 1 otherwise, the TT2000
epochs and the sensor).  Times are not required to increase: every vector yields one record.

**Calibration** (:func:`calibrate_imap`: the pipeline's :func:`~fluxcal.pipeline.chain.calibrate_arrays`
on the model :class:`~fluxcal.calibration.model.Calibration` of :func:`fluxcal.calibration.imap.from_imap_cdf`;
``engine="reference"``: the model's plain-numpy :meth:`SensorCalibration.apply`), per vector, as
imap_processing's ``mag_l1b`` does::

    c' = c · rescale                       (counts, need not be integers)
    B_sensor = M_r c'                      (nT, the sensor's unit reference frame URFO/URFI)
    t' = t + round(shift · 1e9) ns         (TT2000; shift = OTS/ITS)

with ``M_r`` the matrix of the vector's range.  IMAP's L1B has no rotation, so ``*_sc`` is
NaN (no spacecraft frame in the calibration); the sigmas are those of the calibration's
covariances (for IMAP's file, which has none: the quantization of one count, ``2^(16−width)``
counts in a compressed block, through the matrix).

**Quality** (bits of :mod:`fluxcal.pipeline.quality`): FILL (NaN, or the ``vectors`` FILLVAL when its
magnitude is >= 2^31 − 1: ``write_cdf`` wraps IMAP's 2^63 − 1 to −1 in an int32/int16 variable, a valid
count; NaN), INVALID_DIGITS (no finite rescale: a NaN compression flag; or beyond/non-integer where a
calibration of fluxcal's sets count limits — IMAP's file sets none, its L1B calibrates any number; NaN),
INVALID_RANGE (not 0-3; NaN), UNCALIBRATED_RANGE
(the matrix of the range is fill; NaN), SATURATED (a rescaled count at or beyond the profile's
ADC full scale, −32768 / 32767 for 16 bits — also a stored count outside the signed range of its
block's width), RANGE_SWITCH (next to a range change), OUTSIDE_VALIDITY (the time outside the
calibration's validity: IMAP's rule, see :mod:`fluxcal.calibration.imap`).  The "computed" bits
leave IMAP's value in place: every vector IMAP's L1B calibrates, fluxcal calibrates too.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.errors import InputError
from fluxcal.io.tt2000 import TimeError, tt2000_to_datetime64
from fluxcal.pipeline.readers import DEFAULT_CHUNK, InputReader, L0Chunk, _logical_source, is_imap_l1a

__all__ = [
    "IMAP_PASSTHROUGH",
    "IMAP_SOURCE",
    "ImapInstrument",
    "ImapL1AChunk",
    "ImapL1AInfo",
    "ImapL1AReader",
    "apply_imap_file",
    "calibrate_imap",
    "imap_instrument",
    "imap_l1a_info",
    "is_imap_l1a",
    "iter_imap_l1a",
    "load_imap_calibration",
    "shift_vectors_per_second",
]

#: global attributes of the L1A that IMAP's ``mag_l1b`` copies to its L1B (``vectors_per_second`` time-shifted)
IMAP_PASSTHROUGH = ("is_mago", "is_active", "all_vectors_primary", "vectors_per_second", "missing_sequences")
#: the Logical_source values fluxcal reads
IMAP_SOURCE = re.compile(r"^imap_mag_l1a_(norm|burst)-(mago|magi)$")
_SENSOR = {"mago": "MAGo", "magi": "MAGi"}
_INT64_MIN = np.iinfo(np.int64).min


@dataclass(frozen=True)
class ImapL1AInfo:
    """What an IMAP MAG L1A CDF is: ``logical_source``, ``mode`` (norm/burst), ``sensor`` (MAGo/MAGi), ``records``;
    ``imap_attributes``: the global attributes IMAP's L1B carries over to its output (:data:`IMAP_PASSTHROUGH`),
    as cdflib reads them (lists of entries), those the file has."""

    source: str
    logical_source: str
    mode: str
    sensor: str
    records: int
    imap_attributes: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ImapL1AChunk(L0Chunk):
    """A block of IMAP MAG L1A vectors (an :class:`L0Chunk` with IMAP's extras).

    Attributes
    ----------
    digits : ndarray, shape (N, 3), float64
        Counts as stored (before the compression rescale; NaN for fill).
    range : ndarray, shape (N,), float64
        Range 0-3 (NaN for fill).
    time_ns : ndarray, shape (N,), int64
        The *unshifted* epoch as UTC ns since 1970.
    rescale : ndarray, shape (N,), float64
        ``2^(16 − width)`` for compressed vectors, 1 otherwise.
    width : ndarray, shape (N,), int64
        Bits of the stored counts: the compression width, or the ADC width when uncompressed.
    epoch_tt2000 : ndarray, shape (N,), int64
        The epoch as stored (TT2000 ns).
    sensor : str
        ``"MAGo"`` or ``"MAGi"``.
    flags : ndarray, shape (N, 2), float64
        ``compression_flags`` as stored (IMAP's L1B copies them to its output).
    """

    rescale: np.ndarray | None = None
    width: np.ndarray | None = None
    epoch_tt2000: np.ndarray | None = None
    sensor: str = ""
    flags: np.ndarray | None = None


@dataclass(frozen=True)
class ImapInstrument:
    """The parts of the ``imap-mag`` profile the IMAP path uses."""

    name: str
    adc_bits: int
    n_ranges: int
    compression_reference_bits: int
    output: dict[str, Any]

    @property
    def digit_min(self) -> int:
        return -(1 << (self.adc_bits - 1))

    @property
    def digit_max(self) -> int:
        return (1 << (self.adc_bits - 1)) - 1


def imap_instrument(name: str = "imap-mag") -> ImapInstrument:
    """The IMAP MAG profile (built-in ``imap-mag`` or a profile file) as :class:`ImapInstrument`.

    Uses ``adc_bits``, the ``[ranges.N]`` tables, ``compression_reference_bits`` (default ``adc_bits``:
    a compressed block of width ``w`` is rescaled by ``2^(reference − w)``) and the ``[output]`` metadata.
    """
    from fluxcal.profile import load_profile

    p = load_profile(name)
    ref = p.raw.get("compression_reference_bits", p.adc_bits)
    if isinstance(ref, bool) or not isinstance(ref, int) or not 1 <= ref <= 32:
        raise InputError(p.source or name, "key 'compression_reference_bits'", "an integer 1-32", repr(ref))
    return ImapInstrument(p.name, int(p.adc_bits), len(p.ranges), int(ref), p.metadata.to_dict())


def _open(path: str | os.PathLike[str]):
    from fluxcal.pipeline.readers import _open_cdf

    return _open_cdf(path)


def imap_l1a_info(path: str | os.PathLike[str]) -> ImapL1AInfo:
    """Check an IMAP MAG L1A CDF's structure and return what it is.

    Raises
    ------
    InputError
        An unknown ``Logical_source``; a missing ``epoch``/``vectors``/``compression_flags``;
        ``vectors`` not (N, 4) or ``compression_flags`` not (N, 2); record counts that differ;
        epochs not TT2000.
    """
    info, _ = _layout(path)
    return info


def _layout(path: str | os.PathLike[str]):
    src = str(path)
    cdf, cinfo = _open(path)
    try:
        g = cdf.globalattsget()
    except Exception:  # unreadable attributes: no Logical_source, refused below
        g = None
    g = g or {}  # parsed once: the Logical_source and the attributes passed through to the L1B
    ls = _logical_source(g)
    m = IMAP_SOURCE.match(ls or "")
    if not m:
        raise InputError(src, "global attribute 'Logical_source'",
                         "an IMAP MAG L1A product: imap_mag_l1a_norm-mago, imap_mag_l1a_norm-magi, "
                         "imap_mag_l1a_burst-mago or imap_mag_l1a_burst-magi",
                         "no such attribute" if ls is None else repr(ls))
    assert ls is not None  # it matched IMAP_SOURCE
    names = list(cinfo.zVariables) + list(cinfo.rVariables)
    shapes = {}
    for var, dims, what in (("epoch", [], "TT2000 epochs (N,)"), ("vectors", [4], "x, y, z counts and range (N, 4)"),
                            ("compression_flags", [2], "compressed flag and width (N, 2)")):
        if var not in names:
            raise InputError(src, f"variable {var!r}", what, f"no such variable (variables {names})")
        q = cdf.varinq(var)
        d = [int(x) for x, vary in zip(q.Dim_Sizes, q.Dim_Vary or [True] * len(q.Dim_Sizes)) if vary]
        if d != dims:
            raise InputError(src, f"variable {var!r}", what, f"record shape {tuple(d)}")
        if var == "epoch" and q.Data_Type_Description not in ("CDF_TIME_TT2000", "CDF_INT8"):
            raise InputError(src, "variable 'epoch'", "CDF_TIME_TT2000 epochs (or CDF_INT8 TT2000 ns)",
                             q.Data_Type_Description)
        if var != "epoch" and not q.Data_Type_Description.startswith(("CDF_INT", "CDF_UINT", "CDF_REAL",
                                                                       "CDF_FLOAT", "CDF_DOUBLE", "CDF_BYTE")):
            raise InputError(src, f"variable {var!r}", f"numbers: {what}", q.Data_Type_Description)
        shapes[var] = int(q.Last_Rec) + 1
    if len(set(shapes.values())) != 1:
        raise InputError(src, "variables 'epoch', 'vectors', 'compression_flags'", "the same number of records",
                         ", ".join(f"{k} {v}" for k, v in shapes.items()))
    n = shapes["epoch"]
    if n <= 0:
        raise InputError(src, "variable 'epoch'", "at least 1 record", "0")
    keep = {k: list(g[k]) if isinstance(g[k], list | tuple) else [g[k]] for k in IMAP_PASSTHROUGH if k in g}
    return ImapL1AInfo(src, ls, m.group(1), _SENSOR[m.group(2)], n, keep), cdf


def shift_vectors_per_second(value: str, shift_ns: int) -> str:
    """IMAP's ``vectors_per_second`` attribute (``"tt2000:rate,tt2000:rate"``) with every time + ``shift_ns``,
    as its L1B writes it (``timeshift_vectors_per_second``); text that is not of that form is kept as is."""
    out = []
    for part in str(value).split(","):
        t, sep, rate = part.partition(":")
        try:
            out.append(f"{int(t) + int(shift_ns)}:{rate}" if sep else part)
        except ValueError:
            return str(value)
    return ",".join(out)


#: a ``vectors`` FILLVAL is applied only beyond the 32-bit counts of IMAP's decoders (see :func:`_fill`)
_FILL_MIN_ABS = float((1 << 31) - 1)


def _fill(cdf, name: str) -> Any:
    """The variable's FILLVAL as a numpy scalar of its own type (int64 fill compared exactly), or None.

    Only a FILLVAL of magnitude >= 2^31 − 1 (beyond the int32 counts of IMAP's decoders) is returned:
    imap_processing's ``write_cdf`` casts the attribute manager's ``FILLVAL`` (2^63 − 1) to the
    variable's type, so an int32 or int16 ``vectors`` carries FILLVAL −1 (and ``compression_flags``
    FILLVAL 0), which are valid counts and are not applied.  NaN is always fill.
    """
    try:
        v = (cdf.varattsget(name) or {}).get("FILLVAL")
        if v is None:
            return None
        f = np.asarray(v).ravel()[0]
        x = float(f)
    except Exception:
        return None
    return f if np.isfinite(x) and abs(x) >= _FILL_MIN_ABS else None


def iter_imap_l1a(path: str | os.PathLike[str], chunk_size: int = DEFAULT_CHUNK,
                  instrument: ImapInstrument | None = None, layout: tuple[Any, Any] | None = None
                  ) -> Iterator[ImapL1AChunk]:
    """Chunks of an IMAP MAG L1A CDF (see the module docstring); structure checked first (``layout``: the
    ``(info, open CDF)`` of that check when the caller has made it already)."""
    from fluxcal.pipeline.readers import _RecordReader

    inst = instrument or imap_instrument()
    info, cdf = layout if layout is not None else _layout(path)
    src = info.source
    vfill = _fill(cdf, "vectors")
    readers = {v: _RecordReader(cdf, v) for v in ("epoch", "vectors", "compression_flags")}
    for start in range(0, info.records, chunk_size):
        end = min(start + chunk_size, info.records) - 1
        n = end - start + 1
        try:
            tt = np.asarray(readers["epoch"].read(start, end), np.int64).reshape(-1)
            vec_raw = np.asarray(readers["vectors"].read(start, end)).reshape(n, 4)
            flags = np.asarray(readers["compression_flags"].read(start, end)).reshape(n, 2)
        except Exception as exc:
            raise InputError(src, f"records {start}-{end}", "complete variable data",
                             f"a truncated or corrupt file ({type(exc).__name__})",
                             "re-create or re-transfer the file") from None
        if tt.shape[0] != n:
            raise InputError(src, f"records {start}-{end}", f"{n} records in every variable", "fewer")
        bad_t = tt == _INT64_MIN
        if bad_t.any():
            k = int(np.flatnonzero(bad_t)[0])
            raise InputError(src, f"record {start + k}, variable 'epoch'", "a valid time", "the fill value")
        try:  # before any arithmetic: an epoch past 2261 would wrap (to 1706) in UTC ns
            utc_ns = tt2000_to_datetime64(tt).astype(np.int64)
        except TimeError as exc:
            raise InputError(src, f"record {start + exc.index}, variable 'epoch'", exc.expected, exc.shown) from None
        vec = vec_raw.astype(np.float64)
        if vfill is not None:
            vec[vec_raw == vfill] = np.nan
        fl = flags.astype(np.float64)
        compressed = fl[:, 0] != 0  # IMAP's rescale_vector: `if compression_flags[0]` (NaN is truthy)
        _check_widths(fl[:, 1], compressed, src, start)
        width = np.where(compressed, fl[:, 1], float(inst.adc_bits))
        with np.errstate(invalid="ignore", over="ignore"):
            rescale = np.where(compressed, np.float_power(2.0, inst.compression_reference_bits - width), 1.0)
        wi = np.where(np.isfinite(width), width, -1).astype(np.int64)
        yield ImapL1AChunk(start=start, time_ns=utc_ns, range=vec[:, 3].copy(),
                           digits=np.ascontiguousarray(vec[:, :3]), temperature_C=None, rescale=rescale, width=wi,
                           epoch_tt2000=tt, sensor=info.sensor, flags=fl)


#: The widest compression width (bits) accepted: IMAP MAG packets decoded by imap-processing 1.0.40 carry widths
#: up to 24 (tests/oracle/imap_mag_oracle.py; its ``mag_l1a_data`` documents 0-20); a width of 25 or more no
#: IMAP MAG block has (it would scale the field by 2^-9 or less).
MAX_COMPRESSION_WIDTH = 24


def _check_widths(width: np.ndarray, compressed: np.ndarray, src: str, start: int) -> None:
    """Refuse a compressed vector whose width no decoder writes (not an integer 0..MAX_COMPRESSION_WIDTH):
    its ``2^(16 − width)`` would scale the field by 2^-9 (width 25) down to exactly 0 (width 1e6).  A NaN
    width stays a per-vector INVALID_DIGITS (:func:`count_flags`)."""
    with np.errstate(invalid="ignore"):
        bad = compressed & np.isfinite(width) & ((width != np.round(width)) | (width < 0)
                                                 | (width > MAX_COMPRESSION_WIDTH))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise InputError(src, f"record {start + k}, variable 'compression_flags' (width)",
                         f"a compression width of 0-{MAX_COMPRESSION_WIDTH} bits (the widths IMAP's L1A decoder "
                         "writes)", repr(float(width[k])), "the file is corrupt or not IMAP MAG L1A")


def count_flags(ch: ImapL1AChunk, inst: ImapInstrument, count_min: float = -np.inf,
                count_max: float = np.inf, integer_counts: bool = False) -> np.ndarray:
    """FILL, INVALID_DIGITS and SATURATED of the counts of one chunk (see the module docstring).

    SATURATED: a rescaled count ``c · rescale`` at or beyond the ADC's full scale (−32768 / 32767 for
    16 bits) — this includes a stored count outside the signed range of its block's width, which
    IMAP's L1B still calibrates (so does fluxcal: the value is kept).  INVALID_DIGITS (NaN): a count
    beyond the calibration's raw limits ``count_min``/``count_max`` (IMAP's file: every int64), not an
    integer where ``integer_counts`` (IMAP's file: no, its L1B calibrates any number), or a rescale that
    is not finite (a NaN compression width).  Every compression width gives IMAP's ``2^(16 − width)``,
    width 0 included.
    """
    from fluxcal.pipeline.quality import FILL, INVALID_DIGITS, SATURATED, rows_any

    d = ch.digits
    assert ch.rescale is not None  # set by the reader (iter_imap_l1a)
    q = np.zeros(len(ch), np.uint16)
    nan = np.isnan(d)
    # a comparison with NaN is False, so a NaN count is never out of limits nor saturated; the tests that
    # cannot fire (infinite limits, every rescale finite: IMAP's own calibration) are not run
    bad = np.zeros(d.shape, bool)
    with np.errstate(invalid="ignore", over="ignore"):
        if count_min > -np.inf:
            bad |= d < count_min
        if count_max < np.inf:
            bad |= d > count_max
        finite = np.isfinite(ch.rescale)
        if not finite.all():
            bad |= ~nan & ~finite[:, None]
        if integer_counts:
            bad |= ~nan & (d != np.round(d))
        c = d * ch.rescale[:, None]
        sat = (c <= inst.digit_min) | (c >= inst.digit_max)
        sat &= ~bad
    q[rows_any(nan) | np.isnan(ch.range)] |= FILL
    q[rows_any(bad)] |= INVALID_DIGITS
    q[rows_any(sat)] |= SATURATED
    return q


def calibrate_imap(ch: ImapL1AChunk, cal, inst: ImapInstrument, quality: np.ndarray | None = None,
                   prev_range: float | None = None, next_range: float | None = None,
                   with_sigma: bool = True, engine: str = "numba") -> dict[str, np.ndarray]:
    """Calibrate one chunk with a model :class:`~fluxcal.calibration.model.Calibration` (IMAP's L1B math).

    Parameters
    ----------
    ch : ImapL1AChunk
    cal : fluxcal.calibration.model.Calibration
        Its sensor ``ch.sensor`` is applied (:meth:`SensorCalibration.apply` with ``rescale``).
    inst : ImapInstrument
    quality : ndarray (N,) uint16, optional
        Extra bits to OR in.
    prev_range, next_range : float, optional
        The neighbouring ranges across chunk boundaries (for RANGE_SWITCH).
    with_sigma : bool
        Per-vector sigma from the calibration's covariances (for IMAP's file: count quantization only).
    engine : {"numba", "compiled", "auto", "numpy", "reference"}
        The pipeline's :func:`~fluxcal.pipeline.chain.calibrate_arrays` (its kernels or its numpy path;
        :func:`apply_imap_file` uses "auto"), or ``"reference"``: the model's
        :meth:`SensorCalibration.apply` with the flags computed here.

    Returns
    -------
    dict
        The writer's chunk: ``time_ns`` (shifted epoch, UTC ns), ``epoch_tt2000`` (shifted, TT2000 ns),
        ``b_sensor`` (N, 3) nT in the sensor's frame (URFO/URFI), ``b_sc`` (N, 3) the last frame of the
        calibration's rotation chain (NaN without one: no spacecraft frame), ``sigma_sensor``/``sigma_sc``,
        ``quality`` (N,) uint16, ``range``.
    """
    if ch.sensor not in cal.sensors:
        raise InputError(str(cal.provenance.get("source", "--calibration")), None,
                         f"a calibration of {ch.sensor}", f"sensors {sorted(cal.sensors)}")
    sensor = cal.sensors[ch.sensor]
    n = len(ch)
    reader = ImapL1AReader(inst)
    q = reader.flags(ch, sensor)  # IMAP's count checks
    if quality is not None:
        q |= np.asarray(quality, np.uint16)
    if engine == "reference":  # the model's plain-numpy apply, flags here (the pipeline's reference)
        from fluxcal.pipeline.quality import NAN_MASK, OUTSIDE_VALIDITY, range_flags, range_switch_flags

        assert ch.rescale is not None  # set by the reader (iter_imap_l1a)
        q |= range_flags(ch.range, sensor.calibrated())
        if n:
            q |= range_switch_flags(ch.range, prev_range, next_range)
        q[~cal.covers(ch.time_ns)] |= OUTSIDE_VALIDITY
        nan = (q & NAN_MASK) != 0
        res = sensor.apply(np.where(nan[:, None], np.nan, ch.digits), np.where(nan, np.nan, ch.range), ch.time_ns,
                           None, np.where(nan, 1.0, ch.rescale), with_sigma=with_sigma)
        out = {"b_sensor": res["b_sensor"], "b_sc": res["b_out"], "sigma_sensor": res["sigma_sensor"],
               "sigma_sc": res["sigma_out"], "quality": q}
        out["b_sensor"][nan] = np.nan
    else:  # the pipeline's calibrate (all the other flags; the fused kernel)
        from fluxcal.pipeline.chain import calibrate_arrays

        out = calibrate_arrays(ch.time_ns, ch.range, ch.digits, None, q, [cal], with_sigma=with_sigma,
                               engine=engine, rescale=ch.rescale, sensor=ch.sensor, prev_range=prev_range,
                               next_range=next_range)
    return reader.finish(out, ch, sensor, with_sigma)


class ImapL1AReader(InputReader):
    """IMAP MAG L1A CDFs as an input kind of the one file driver (:func:`fluxcal.pipeline.run.apply_file`).

    The sensor (MAGo/MAGi) is the file's ``Logical_source``'s; chunks are :class:`ImapL1AChunk`
    (counts with their compression rescale); the count checks of IMAP's L1B are OR-ed in before
    calibration (:func:`count_flags`); each calibrated chunk gets the shifted TT2000 ``epoch_tt2000``
    and ``time_ns`` (IMAP shifts the epoch by the sensor's time shift), no spacecraft frame (NaN) for a
    calibration without a rotation chain, and NaN sigmas without ``with_sigma``.

    Parameters
    ----------
    instrument : str or ImapInstrument
        The profile (ADC width, ranges, compression reference, output metadata).
    """

    kind = "IMAP MAG L1A"

    def __init__(self, instrument: str | ImapInstrument = "imap-mag") -> None:
        self.inst = instrument if isinstance(instrument, ImapInstrument) else imap_instrument(instrument)
        self._info: dict[str, tuple[ImapL1AInfo, Any]] = {}  # (info, the open CDF) per file

    def info(self, path: str | os.PathLike[str]) -> ImapL1AInfo:
        """:func:`imap_l1a_info` of ``path`` (read once per file)."""
        key = str(path)
        if key not in self._info:  # the structure check; its open CDF is read by chunks()
            self._info[key] = _layout(path)
        return self._info[key][0]

    def records(self, path: Path) -> int | None:
        return self.info(path).records

    def sensor(self, path: Path, sets: Any) -> str:
        info = self.info(path)
        for cal in sets:
            if info.sensor not in cal.sensors:
                raise InputError(str(cal.provenance.get("source", "--calibration")), None,
                                 f"a calibration of {info.sensor} (the sensor of {info.logical_source})",
                                 f"sensors {sorted(cal.sensors)}")
        return info.sensor

    def metadata(self, path: Path, sets: Any, meta: dict[str, Any], sensor: Any) -> dict[str, Any]:
        info = self.info(path)
        if len(sets) == 1:
            cal = sets[0]
            src = Path(str(cal.provenance.get("source", "calibration"))).name
            prov = (f"calibration {src} (version {cal.version}), sensor {info.sensor}, "
                    f"time shift {sensor.time_shift_s!r} s; input {info.logical_source}")
        else:  # layered by a store: each segment's calibration named as the driver names them
            prov = f"{meta['provenance']}; sensor {info.sensor}; input {info.logical_source}"
        out = {"instrument": self.inst.name, "output": meta["output"], "input": meta["input"],
               "input_sha256": meta["input_sha256"], "provenance": prov,
               "generation_date": meta["generation_date"],  # from the input, as for L0: a rerun, the same bytes
               **{k: v for k, v in self.inst.output.items() if isinstance(v, str)},
               "csv_b_format": "repr",  # B in the CSV to the last bit of the float64 (exact round trip)
               # no rotation chain: B_sc is NaN (finish), so the CDF leaves the spacecraft-frame block out
               "spacecraft_frame": bool(sensor.rotations)}
        if meta.get("attributes"):
            out["attributes"] = meta["attributes"]
        # IMAP's own L1B layout beside fluxcal's variables (the CDF writer): what mag_l1c reads
        attrs = dict(info.imap_attributes)
        if "vectors_per_second" in attrs:
            attrs["vectors_per_second"] = [shift_vectors_per_second(v, sensor.time_shift_ns)
                                           for v in attrs["vectors_per_second"]]
        out["imap_l1b"] = {"logical_source": info.logical_source.replace("_l1a_", "_l1b_", 1),
                           "sensor": info.sensor, "mode": info.mode, "attributes": attrs}
        return out

    def chunks(self, path: Path, chunk_size: int) -> Any:
        return iter_imap_l1a(path, chunk_size, self.inst, self._info.get(str(path)))

    def flags(self, chunk: Any, sensor: Any) -> np.ndarray:
        return count_flags(chunk, self.inst, sensor.count_min, sensor.count_max, sensor.integer_counts)

    def finish(self, out: dict[str, np.ndarray], chunk: Any, sensor: Any, with_sigma: bool) -> dict[str, np.ndarray]:
        n = len(chunk)
        assert chunk.epoch_tt2000 is not None  # set by the reader (iter_imap_l1a)
        tt = chunk.epoch_tt2000 + np.int64(sensor.time_shift_ns)  # IMAP shifts the TT2000 epoch (its shift_time)
        b_sc, s_sc = out["b_sc"], out["sigma_sc"]
        if not sensor.rotations:  # no rotation chain: no spacecraft frame
            b_sc, s_sc = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
        s_m = out["sigma_sensor"] if with_sigma else np.full((n, 3), np.nan)
        return {"time_ns": tt2000_to_datetime64(tt).astype(np.int64), "epoch_tt2000": tt,
                "b_sensor": out["b_sensor"], "b_sc": b_sc, "sigma_sensor": s_m, "sigma_sc": s_sc,
                "quality": out["quality"], "range": chunk.range, "compression_flags": chunk.flags}


def load_imap_calibration(calibration, instrument: str = "imap-mag"):
    """A model :class:`Calibration` from IMAP's L1B calibration CDF, fluxcal's CAL.json, or a Calibration."""
    from fluxcal.calibration.imap import from_imap_cdf, is_imap_calibration_cdf
    from fluxcal.calibration.model import Calibration

    if isinstance(calibration, Calibration):
        cal = calibration
    else:
        p = Path(calibration)
        if is_imap_calibration_cdf(p):
            cal = from_imap_cdf(p, instrument)
        else:
            with open(p, "rb") as fh:
                head = fh.read(4)
            if head in (b"\xcd\xf3\x00\x01", b"\xcd\xf2\x60\x02"):
                from fluxcal.calibration.imap import read_imap_calibration_cdf

                read_imap_calibration_cdf(p)  # names the missing variable
            cal = Calibration.from_json(p)
    if cal.instrument != instrument:
        raise InputError(str(cal.provenance.get("source", calibration)), "instrument",
                         f"a calibration of {instrument!r}", repr(cal.instrument))
    return cal


def apply_imap_file(l1a: str | os.PathLike[str], out: str | os.PathLike[str], calibration,
                    chunk_size: int | None = None, instrument: str = "imap-mag", with_sigma: bool = True,
                    progress: bool = False, compression: int = 0, engine: str = "auto"):
    """Calibrate one IMAP MAG L1A CDF into an L1 file (``.csv``, ``.cdf`` or ``.nc``), atomically: the one
    file driver :func:`fluxcal.pipeline.run.apply_file` with :class:`ImapL1AReader` and this calibration.

    Parameters
    ----------
    l1a : path-like
        IMAP MAG L1A CDF.
    out : path-like
        L1 output; CSV columns of contract section 5 plus ``range`` (and the sigmas).
    calibration : path-like or Calibration
        IMAP's L1B calibration CDF, fluxcal's CAL.json (instrument ``imap-mag``), or a model Calibration.
    instrument : str
        Profile (ADC width, ranges, output metadata).
    progress : bool
        A tqdm bar on stderr, its total the L1A's records (rate and ETA).

    Returns
    -------
    fluxcal.pipeline.run.RunSummary
    """
    from fluxcal.pipeline.run import apply_file

    reader = ImapL1AReader(instrument)
    l1a, out = Path(l1a), Path(out)
    if out.resolve() == l1a.resolve():
        raise InputError("--out", None, "an output path different from the input", str(out))
    reader.info(l1a)  # the file's structure before the calibration's
    cal = load_imap_calibration(calibration, reader.inst.name)
    if isinstance(calibration, str | os.PathLike):  # the file named in messages (fluxcal.pipeline.match)
        import dataclasses

        cal = dataclasses.replace(cal, provenance={**cal.provenance, "file": str(calibration)})
    return apply_file(l1a, out, [cal], chunk_size=chunk_size, with_sigma=with_sigma, engine=engine,
                      progress=progress, compression=compression, reader=reader)
