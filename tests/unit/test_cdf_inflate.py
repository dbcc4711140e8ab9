"""cdflib inflates compressed CDF blocks with ISA-L once fluxcal opens a CDF
(fluxcal.pipeline.readers.use_fast_inflate): the same values as the standard library's gzip, libdeflate kept
where cdflib found it, a corrupt block still refused in one line."""

from __future__ import annotations

import gzip

import cdflib
import cdflib.cdfread as cdfread
import numpy as np
import pytest

from fluxcal.pipeline import readers


@pytest.fixture
def cdflib_inflater():
    """Restore cdflib's inflater and the hook's memory after the test."""
    before, memo = cdfread.gzip_inflate, list(readers._FAST_INFLATE)
    yield
    cdfread.gzip_inflate = before
    readers._FAST_INFLATE[:] = memo


def _compressed_cdf(path, n=70_000):
    """A CDF with gzip-compressed record data of several blocks (level 6, as imap-processing writes)."""
    rng = np.random.default_rng(8)
    vec = np.cumsum(rng.integers(-40, 41, (n, 4)), axis=0).astype(np.int64)
    with cdflib.cdfwrite.CDF(str(path), cdf_spec={"Compressed": False}) as c:
        c.write_var({"Variable": "vectors", "Var_Type": "zVariable", "Data_Type": c.CDF_INT8, "Num_Elements": 1,
                     "Rec_Vary": True, "Dim_Sizes": [4], "Compress": 6, "Block_Factor": 8192}, None, vec)
    return path, vec


def test_isal_inflates_the_same_values_as_gzip(tmp_path, cdflib_inflater):
    pytest.importorskip("isal")
    from isal import igzip

    path, vec = _compressed_cdf(tmp_path / "c.cdf")
    cdfread.gzip_inflate = gzip.decompress
    readers._FAST_INFLATE[0] = None
    slow = np.asarray(cdflib.CDF(str(path)).varget("vectors"))
    cdf, _info = readers._open_cdf(path)  # fluxcal's readers open it: ISA-L from now on
    assert cdfread.gzip_inflate is igzip.decompress
    assert cdf.varinq("vectors").Compress == 6
    fast = np.asarray(cdf.varget("vectors"))
    np.testing.assert_array_equal(fast, slow)
    np.testing.assert_array_equal(fast, vec)
    assert readers.use_fast_inflate() is True  # idempotent


def test_libdeflate_where_cdflib_found_it_is_kept(cdflib_inflater):
    def libdeflate_decompress(data: bytes) -> bytes:  # stands for deflate.gzip_decompress
        return gzip.decompress(data)

    libdeflate_decompress.__module__ = "deflate"
    cdfread.gzip_inflate = libdeflate_decompress
    readers._FAST_INFLATE[0] = None
    assert readers.use_fast_inflate() is False
    assert cdfread.gzip_inflate is libdeflate_decompress


def test_a_corrupt_compressed_block_is_still_refused_in_one_line(tmp_path, cdflib_inflater, capsys):
    """A flipped byte inside a deflated block of an IMAP MAG L1A (gzip level 6, as imap-processing writes):
    ISA-L raises its own error, and ``apply`` still refuses in one line naming the file, exit 2, no output."""
    pytest.importorskip("isal")
    from fluxcal.calibration.imap import builtin_calibration_path
    from fluxcal.cli.main import main
    from tests.imap_fixtures import write_imap_l1a

    rng = np.random.default_rng(3)
    vec = np.concatenate([np.cumsum(rng.integers(-40, 41, (40_000, 3)), axis=0), np.zeros((40_000, 1))], axis=1)
    path = write_imap_l1a(tmp_path / "imap_mag_l1a_norm-mago_20240615_v001.cdf", vec.astype(np.int64), compress=6)
    out = tmp_path / "l1b.cdf"
    args = ["apply", str(path), "--calibration", str(builtin_calibration_path()), "--out", str(out), "--no-progress"]
    assert main(args) == 0 and out.exists()
    out.unlink()
    capsys.readouterr()
    raw = bytearray(path.read_bytes())
    starts = [i for i in range(len(raw) - 2) if raw[i:i + 3] == b"\x1f\x8b\x08"] + [len(raw)]
    k = max(range(len(starts) - 1), key=lambda j: starts[j + 1] - starts[j])  # the largest gzip member
    assert starts[k + 1] - starts[k] > 1000  # (a block of the vectors)
    raw[(starts[k] + starts[k + 1]) // 2] ^= 0xFF
    path.write_bytes(bytes(raw))
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and path.name in err[0] and "corrupt" in err[0], err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == [path.name]
