"""IMAP MAG oracle: L1A CDFs built with imap_processing's own code, and imap_processing's own L1B of them.

Run with the Python of the test environment (imap-processing==1.0.40 comes with the test extra;
``bash scripts/setup-env.sh test``)::

    .venv/bin/python tests/oracle/imap_mag_oracle.py OUT_DIR

It builds one day of L1A data for both sensors from MAG "packets" (``MagL0`` objects, MAGo
primary, MAGi secondary) through imap_processing's own L1A processing, ``mag_l1a.process_packets``:
uncompressed packets carry packed 50-bit vectors, compressed ones the Fibonacci/zig-zag bit stream
(:func:`encode_compressed`, asserted to decode to the intended vectors), so IMAP's own decoders
(``MagL1a.process_uncompressed_vectors`` / ``process_compressed_vectors``), packet timing and
compression flags (the width from the packet's first byte) make the L1A.  ``generate_dataset`` and
``imap_processing.cdf.utils.write_cdf`` (IMAP's attribute manager) write it; ``load_cdf`` reads it
back and ``mag_l1b`` runs on it, with

* the calibration CDF shipped in imap_processing (``imap_mag_l1b-calibration_20240229_v002.cdf``,
  through IMAP's own ``MagAncillaryCombiner``, exactly as ``mag_l1b`` does without a calibration), and
* a modified copy of it (``..._v003.cdf``: perturbed full matrices, non-zero ``OTS``/``ITS``),
  so that general matrices and time shifts are exercised too.

Packets: uncompressed (16 bit) and compressed of widths 12, 18, 16 and 20, two per range 0-3 and
width, each sensor's vectors starting at an extreme of the width (−2^(w−1), 2^(w−1) − 1 in every
combination) and walking randomly, clipped at the extremes; compressed widths 4, 8, 10, 14, 24; every
ADC extreme per range (uncompressed); compressed packets with a range-data section (range switches
inside a packet) and with a > 60-bit vector (IMAP's switch to uncompressed vectors); MAGi as the
primary sensor; burst rates (128/64 vectors per s); a gap of three days with missing sequence counts.
L1A datasets: ``generate_dataset``'s, and four built directly with other dtypes (:func:`direct_dataset`).
Calibrations: the shipped file, a modified copy, and one named with an end date (v011).  Only SPICE's
MET -> TT2000 conversion is replaced (see :func:`_patch_spice`).

Outputs in OUT_DIR: ``<case>/l1a.cdf`` (a copy of the L1A), ``<case>/<calibration file name>``,
``<case>/l1b.cdf`` (imap_processing's L1B) and ``<case>/l1b.npz`` (``epoch`` TT2000 ns,
``vectors`` (N, 4) float64, ``compression_flags`` (N, 2)); ``manifest.json`` lists the cases
with their sensor, calibration and the per-record block labels.  Sensor frames: the L1A
vectors are counts on the sensor's measurement axes (MFO/MFI); L1B vectors are nT in the
sensor's unit reference frame (URFO/URFI), ``B = M[:, :, range] @ (counts * 2**(16 - width))``.
"""

from __future__ import annotations

import itertools
import json
import os
import shutil
import sys
import warnings
from pathlib import Path

import numpy as np

SEED = 20240615
DAY = np.datetime64("2024-06-15")
#: TT2000 ns of 2024-06-15T00:00:00 UTC (69.184 s TT-UTC): the patched MET epoch (see _patch_spice)
DAY_TT2000 = 771681669184000000
SHIPPED = "imap_mag_l1b-calibration_20240229_v002.cdf"


def _patch_spice() -> None:
    """Replace imap_processing's SPICE-based MET -> TT2000 conversion by a fixed linear one.

    ``met_to_ttj2000ns`` needs IMAP's SCLK and leap-second kernels, which are not shipped
    with the package; the L1A times only need to be some TT2000 values that L1B then shifts.
    Here MET 0 is 2024-06-15T00:00:00 UTC (TT2000 ``DAY_TT2000``) and one MET second is 1e9 ns.
    """
    import imap_processing.mag.l1a.mag_l1a_data as l1a_data

    def met_to_ttj2000ns(met):
        return np.asarray(np.round(np.asarray(met, dtype=np.float64) * 1e9), dtype=np.int64) + DAY_TT2000

    l1a_data.met_to_ttj2000ns = met_to_ttj2000ns


def pack_uncompressed(vectors: np.ndarray) -> np.ndarray:
    """Pack (n, 4) vectors (x, y, z signed 16-bit, range 2-bit) into MAG's 50-bit uncompressed layout."""
    bits: list[int] = []
    for x, y, z, r in vectors:
        for v in (x, y, z):
            u = int(v) & 0xFFFF
            bits += [(u >> (15 - k)) & 1 for k in range(16)]
        bits += [(int(r) >> 1) & 1, int(r) & 1]
    bits += [0] * (-len(bits) % 8 + 8)  # pad + one spare byte (the decoder peeks one byte ahead)
    return np.packbits(np.array(bits, dtype=np.uint8))


def _signed_bits(v: int, width: int) -> list[int]:
    u = int(v) & ((1 << width) - 1)
    return [(u >> (width - 1 - k)) & 1 for k in range(width)]


def _fib_code(v: int) -> list[int]:
    """Fibonacci code of v >= 1 (Zeckendorf digits, least significant first, plus the terminating 1)."""
    from imap_processing.mag.constants import FIBONACCI_SEQUENCE as fib

    k = max(i for i, f in enumerate(fib) if f <= v) + 1
    out, rem = [0] * k, v
    for i in range(k - 1, -1, -1):
        if fib[i] <= rem:
            out[i], rem = 1, rem - fib[i]
    assert rem == 0
    return [*out, 1]


#: IMAP's decoder switches to uncompressed vectors after a compressed vector longer than this (bits)
MAX_COMPRESSED_VECTOR_BITS = 60


def _zz_fib(d: int) -> list[int]:
    return _fib_code((2 * d if d >= 0 else -2 * d - 1) + 1)


def encode_compressed(primary: np.ndarray, secondary: np.ndarray, width: int,
                      range_section: bool = False) -> np.ndarray:
    """MAG's compressed packet layout (the inverse of ``MagL1a.process_compressed_vectors``).

    Header byte: 6 bits width, 1 bit "range-data section", 1 spare; per sensor the first vector
    uncompressed (3 x ``width`` bits + 2 range bits), then each component's difference to the previous
    vector, zig-zag and Fibonacci encoded — until a vector's code is longer than 60 bits
    (``MAX_COMPRESSED_VECTOR_BITS``): that vector stays compressed and the rest of the sensor's vectors
    follow uncompressed (3 x ``width`` bits, no range).  Without a range-data section every vector has
    the range of the sensor's first vector; with one (after the vectors, byte-aligned) 2 bits per
    vector after the first, primary then secondary, give each vector its own range.
    """
    bits = [*_signed_bits(width, 6), 1 if range_section else 0, 0]
    for block in (primary, secondary):
        first = block[0]
        for v in first[:3]:
            bits += _signed_bits(v, width)
        bits += [(int(first[3]) >> 1) & 1, int(first[3]) & 1]
        raw = False
        for prev, cur in itertools.pairwise(block):
            if raw:
                for v in cur[:3]:
                    bits += _signed_bits(v, width)
                continue
            code = [b for a in range(3) for b in _zz_fib(int(cur[a]) - int(prev[a]))]
            bits += code
            raw = len(code) > MAX_COMPRESSED_VECTOR_BITS
    bits += [0] * (-len(bits) % 8)
    if range_section:
        for block in (primary, secondary):
            for v in block[1:]:
                bits += [(int(v[3]) >> 1) & 1, int(v[3]) & 1]
        bits += [0] * (-len(bits) % 8)
    return np.packbits(np.array(bits, dtype=np.uint8))


def block_vectors(rng: np.random.Generator, width: int, sensor_range: int, n: int, start: list[int],
                  step: int) -> np.ndarray:
    """n vectors of one range with ``width``-bit values: from ``start``, a random walk clipped at the extremes."""
    lo, hi = -(1 << (width - 1)), (1 << (width - 1)) - 1
    xyz = np.empty((n, 3), np.int64)
    xyz[0] = start
    for i in range(1, n):
        xyz[i] = np.clip(xyz[i - 1] + rng.integers(-step, step + 1, 3), lo, hi)
    return np.column_stack([xyz, np.full(n, sensor_range, np.int64)])


def build_l1a(rng: np.random.Generator):
    """One day of L1A for both sensors from MAG "packets" through IMAP's own ``process_packets``.

    Each packet carries MAGo (primary) and MAGi (secondary) vectors: uncompressed packets as packed
    50-bit vectors, compressed ones encoded by :func:`encode_compressed`; ``mag_l1a.process_packets``
    decodes them (``MagL1a.process_vector_data``), times them and builds the compression flags (the
    width from the packet's first byte), as in flight.  Returns ({"mago": ds, "magi": ds}, labels).
    """
    from imap_processing.ccsds.ccsds_data import CcsdsData
    from imap_processing.cdf.imap_cdf_manager import ImapCdfAttributes
    from imap_processing.mag.l0.mag_l0_data import MagL0
    from imap_processing.mag.l1a.mag_l1a import generate_dataset, process_packets

    vecsec_code, pus_ssubtype = 3, 1  # 8 vectors/s, 2 s per packet
    n = (1 << vecsec_code) * (pus_ssubtype + 1)
    packets, labels, expected = [], {"mago": [], "magi": []}, {"mago": [], "magi": []}
    state = {"coarse": 10, "seq": 0}

    def add(pri: np.ndarray, sec: np.ndarray, width: int, label: str, pri_sens: int = 0,
            codes: tuple[int, int] = (vecsec_code, vecsec_code), range_section: bool = False,
            gap_s: int = 0, seq_gap: int = 0) -> None:
        """One MAG packet: primary/secondary vectors (MAGo primary unless ``pri_sens`` 1); width 0: uncompressed."""
        w = width or 16
        if width:
            data = encode_compressed(pri, sec, w, range_section)
        else:
            data = pack_uncompressed(np.concatenate([pri, sec]))
        state["coarse"] += gap_s
        state["seq"] += seq_gap
        c = state["coarse"]
        fine, fine2 = (int(x) for x in rng.integers(0, 65536, 2))
        head = CcsdsData({"VERSION": 0, "TYPE": 0, "SEC_HDR_FLG": 1, "PKT_APID": 1052, "SEQ_FLGS": 3,
                          "SRC_SEQ_CTR": state["seq"], "PKT_LEN": 0})
        packets.append(MagL0(head, c, 0, 0, 0, 0, pus_ssubtype, 1 if width else 0, 1, 1, pri_sens, 0,
                             codes[0], codes[1], 0, c, fine, c, fine2, data))
        for sensor, v in zip(("magi", "mago") if pri_sens else ("mago", "magi"), (pri, sec)):
            expected[sensor].append(v)
            labels[sensor] += [label] * len(v)
        state["coarse"] += pus_ssubtype + 2
        state["seq"] += 1

    for width in (0, 12, 18, 16, 20):
        w = width or 16
        lo, hi = -(1 << (w - 1)), (1 << (w - 1)) - 1
        starts = [[lo, hi, 0], [hi, lo, hi], [lo, lo, lo], [hi, hi, hi]]
        step = min(1 << (w - 4), 3000)  # compressed vectors stay below IMAP's 60-bit switch to uncompressed
        for r in range(4):
            for k in range(2):
                pri = block_vectors(rng, w, r, n, starts[(r + 2 * k) % 4], step)
                sec = block_vectors(rng, w, r, n, starts[(r + 2 * k + 1) % 4], step)
                add(pri, sec, width, f"w{width}-r{r}")
    # other compression widths (the 6-bit header allows 1-63; IMAP's int32 decoder up to 31): 2^(16 - w)
    for width in (4, 8, 10, 14, 24):
        lo, hi = -(1 << (width - 1)), (1 << (width - 1)) - 1
        pri = block_vectors(rng, width, width % 4, n, [lo, hi, lo], max(1, min(1 << (width - 4), 3000)))
        sec = block_vectors(rng, width, (width + 1) % 4, n, [hi, lo, hi], max(1, min(1 << (width - 4), 3000)))
        add(pri, sec, width, f"wx-w{width}")
    # every ADC extreme of an uncompressed vector, every range: the 8 corners, each axis alone, near-extremes
    lo, hi = -32768, 32767
    corners = [list(c) for c in itertools.product((lo, hi), repeat=3)]
    axes = [[v if a == j else 0 for a in range(3)] for j in range(3) for v in (lo, hi)]
    ext = np.array([*corners, *axes, [lo + 1, hi - 1, 0], [0, 0, 0]], np.int64)
    for r in range(4):
        block = np.column_stack([ext, np.full(len(ext), r)])
        add(block, block[::-1].copy(), 0, f"ext-r{r}")
    # compressed packets with a range-data section: the range switches inside the packet
    for width in (16, 12, 20):
        pri = block_vectors(rng, width, 0, n, [0, 0, 0], 1 << (width - 6))
        sec = block_vectors(rng, width, 0, n, [0, 0, 0], 1 << (width - 6))
        pri[:, 3] = np.repeat([0, 1, 2, 3], n // 4)
        sec[:, 3] = rng.integers(0, 4, n)
        add(pri, sec, width, f"rds-w{width}", range_section=True)
    # a compressed vector longer than 60 bits: IMAP switches to uncompressed vectors for the rest
    for width, rs in ((16, False), (18, True), (20, False)):
        lo, hi = -(1 << (width - 1)), (1 << (width - 1)) - 1
        blocks = []
        for k in (5, 9):
            b = block_vectors(rng, width, 2, n, [0, 0, 0], 50)
            b[k:, :3] = np.clip(b[k:, :3] + (1 << (width - 2)) * np.array([1, -1, 1]), lo, hi)
            if rs:
                b[:, 3] = rng.integers(0, 4, n)
            blocks.append(b)
        add(blocks[0], blocks[1], width, f"sw60-w{width}", range_section=rs)
    # MAGi as the primary sensor (uncompressed and compressed)
    for width in (0, 14):
        w = width or 16
        pri = block_vectors(rng, w, 1, n, [-(1 << (w - 1)), 0, (1 << (w - 1)) - 1], 200)
        sec = block_vectors(rng, w, 3, n, [0, 0, 0], 200)
        add(pri, sec, width, f"magipri-w{width}", pri_sens=1)
    # burst rates: 128 vectors/s primary, 64 secondary (uncompressed and compressed width 16)
    for width in (0, 16):
        pri = block_vectors(rng, 16, 1, 256, [100, -100, 5], 300)
        sec = block_vectors(rng, 16, 0, 128, [-7, 7, 0], 300)
        add(pri, sec, width, f"burst-w{width}", codes=(7, 6))
    # gaps: three days and 1234 s later, with missing sequence counts
    for width in (0, 12):
        pri = block_vectors(rng, 12, 2, n, [0, 0, 0], 100)
        sec = block_vectors(rng, 12, 2, n, [0, 0, 0], 100)
        add(pri, sec, width, f"gap-w{width}", gap_s=3 * 86400 + 1234, seq_gap=5)
    l1a = process_packets(packets)
    attrs = ImapCdfAttributes()
    attrs.add_instrument_global_attrs("mag")
    attrs.add_instrument_variable_attrs("mag", "l1a")
    attrs.add_global_attribute("Generation_date", np.datetime64("now").astype(str))
    out = {}
    for sensor in ("mago", "magi"):
        got = l1a[sensor].vectors[:, :4]
        assert np.array_equal(got, np.concatenate(expected[sensor])), f"{sensor}: packet encoding/decoding mismatch"
        mode = "norm" if sensor == "mago" else "burst"
        out[sensor] = generate_dataset(l1a[sensor], f"imap_mag_l1a_{mode}-{sensor}", attrs)
    return out, labels


def direct_dataset(ds, sensor: str, vectors_dtype: str, flags_dtype: str, mode: str):
    """An L1A dataset built directly (not by ``generate_dataset``): other dtypes of ``vectors``/``compression_flags``.

    The attribute manager's attributes are kept (``write_cdf`` casts their FILLVAL to the variable's type:
    2^63 − 1 becomes −1 for int32/int16 ``vectors``).
    """
    from imap_processing.cdf.imap_cdf_manager import ImapCdfAttributes

    attrs = ImapCdfAttributes()
    attrs.add_instrument_global_attrs("mag")
    attrs.add_instrument_variable_attrs("mag", "l1a")
    out = ds.copy(deep=True)
    out["vectors"] = out["vectors"].astype(vectors_dtype)
    out["compression_flags"] = out["compression_flags"].astype(flags_dtype)
    out.attrs.update(attrs.get_global_attributes(f"imap_mag_l1a_{mode}-{sensor}"))
    return out


def modified_calibration(shipped: Path, out: Path, rng: np.random.Generator, ots: float = 0.0123456789,
                         its: float = -0.000987654321) -> Path:
    """A copy of the shipped calibration CDF with full perturbed matrices and non-zero time shifts."""
    import cdflib
    from cdflib.xarray import cdf_to_xarray, xarray_to_cdf

    ds = cdf_to_xarray(str(shipped), to_datetime=False)
    for name in ("MFOTOURFO", "MFITOURFI"):
        m = ds[name].values.copy()
        scale = np.abs(m).max(axis=(0, 1), keepdims=True)
        m = m + rng.normal(0.0, 0.004, size=m.shape) * scale
        ds[name].values[...] = m
    ds["OTS"].values[...] = ots
    ds["ITS"].values[...] = its
    out.parent.mkdir(parents=True, exist_ok=True)
    xarray_to_cdf(ds, str(out), istp=False)
    f = cdflib.CDF(str(out))
    assert f.varget("OTS") == ots
    return out


def run_case(case_dir: Path, ds_l1a, cal_file: Path, labels: list[str]) -> dict:
    from imap_processing.ancillary.ancillary_dataset_combiner import MagAncillaryCombiner
    from imap_processing.cdf.utils import load_cdf, write_cdf
    from imap_processing.mag.l1b.mag_l1b import mag_l1b

    case_dir.mkdir(parents=True, exist_ok=True)
    os.environ["IMAP_DATA_DIR"] = str(case_dir / "imap-data")
    import imap_data_access

    imap_data_access.config["DATA_DIR"] = Path(os.environ["IMAP_DATA_DIR"])
    l1a_path = write_cdf(ds_l1a.copy(deep=True))
    shutil.copyfile(l1a_path, case_dir / "l1a.cdf")
    l1a = load_cdf(case_dir / "l1a.cdf")
    anc = Path(os.environ["IMAP_DATA_DIR"]) / "imap" / "ancillary" / "mag"  # where IMAP's combiner looks
    anc.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(cal_file, anc / cal_file.name)
    cal = MagAncillaryCombiner([Path(cal_file.name)], DAY + 3).combined_dataset
    l1b = mag_l1b(l1a, DAY, cal)
    l1b_path = write_cdf(l1b.copy(deep=True))
    shutil.copyfile(l1b_path, case_dir / "l1b.cdf")
    shutil.copyfile(cal_file, case_dir / cal_file.name)  # IMAP's validity rule reads the file name
    np.savez(case_dir / "l1b.npz", epoch=np.asarray(l1b["epoch"].values, np.int64),
             vectors=np.asarray(l1b["vectors"].values, np.float64),
             compression_flags=np.asarray(l1b["compression_flags"].values, np.int64),
             l1a_epoch=np.asarray(l1a["epoch"].values, np.int64),
             l1a_vectors=np.asarray(l1a["vectors"].values, np.float64))
    shutil.rmtree(case_dir / "imap-data", ignore_errors=True)
    return {"dir": case_dir.name, "logical_source": str(l1a.attrs["Logical_source"]), "calibration": cal_file.name,
            "records": len(labels), "labels": labels}


def main(out_dir: str) -> int:
    import imap_processing
    from imap_processing.mag.l1b import mag_l1b as l1b_module

    _patch_spice()
    warnings.simplefilter("ignore")  # xarray's duplicate-dimension and IMAP's Data_version notices
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)
    shipped = Path(l1b_module.__file__).parent / SHIPPED
    modified = modified_calibration(shipped, out / "cal-mod" / "imap_mag_l1b-calibration_20240229_v003.cdf", rng)
    # another file name (an end date), version and time shifts (ns rounding: -499.9 -> -500 ns, 2.5 -> 2 ns)
    ended = out / "cal-end" / "imap_mag_l1b-calibration_20240601_20240630_v011.cdf"
    modified_calibration(shipped, ended, rng, ots=-4.999e-7, its=2.5e-9)
    cases = []
    datasets, labels = build_l1a(rng)
    for sensor in ("mago", "magi"):
        for cal_name, cal in (("shipped", shipped), ("modified", modified), ("ended", ended)):
            cases.append({"sensor": sensor, "cal": cal_name, "build": "packets",
                          **run_case(out / f"{sensor}-{cal_name}", datasets[sensor], cal, labels[sensor])})
    # L1A datasets built directly with IMAP's attribute manager and write_cdf: other dtypes, the other mode
    for sensor, vdt, fdt, mode in (("mago", "int32", "int8", "burst"), ("magi", "float64", "int64", "norm"),
                                   ("mago", "float32", "int16", "norm"), ("magi", "int64", "int32", "burst")):
        ds = direct_dataset(datasets[sensor], sensor, vdt, fdt, mode)
        name = f"{sensor}-direct-{vdt}-{fdt}-{mode}"
        cases.append({"sensor": sensor, "cal": "modified", "build": "direct",
                      **run_case(out / name, ds, modified, labels[sensor])})
    manifest = {"imap_processing": imap_processing.__version__, "seed": SEED, "cases": cases}
    (out / "manifest.json").write_text(json.dumps(manifest))
    print(json.dumps({"cases": [c["dir"] for c in cases], "imap_processing": imap_processing.__version__}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
