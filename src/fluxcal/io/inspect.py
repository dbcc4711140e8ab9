"""What kind of file a path holds, from its first bytes, and how many records an L0 file has.

The magic numbers of the binary formats fluxcal reads (CDF, HDF5/NetCDF-4, SQLite) and
:func:`estimate_records`, the record count a progress bar starts from. ``fluxcal info`` describes
files in full (:mod:`fluxcal.cli._describe`).  :func:`geomag_format` tells an INTERMAGNET file from its
first line or its CDF header alone, without the geomag readers' imports (``apply`` asks before it
knows which reader it needs).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["CDF_MAGIC", "HDF5_MAGIC", "SQLITE_MAGIC", "estimate_records", "geomag_format"]

#: First four bytes of a CDF file (version 3, version 2.6, a compressed CDF).
CDF_MAGIC = (b"\xcd\xf3\x00\x01", b"\xcd\xf2\x60\x02", b"\x00\x00\xff\xff")
#: First eight bytes of an HDF5 file (NetCDF-4).
HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
#: First sixteen bytes of an SQLite database (the calibration store).
SQLITE_MAGIC = b"SQLite format 3\x00"


def estimate_records(path: str | os.PathLike[str]) -> int | None:
    """The number of records of an L0 file, for a progress bar's total and ETA (None if unknown).

    CDF: the record count of ``Epoch`` (exact, from the header). CSV: the file size divided by the
    mean length of the first 64 KiB of lines (an estimate; the bar's total is corrected at the end).
    """
    p = Path(path)
    head = _head(p, 65536)
    if head is None:
        return None
    if head[:4] in CDF_MAGIC:
        try:
            from fluxcal.io.cdfhead import header_cdf

            c = header_cdf(p)
            for name in ("Epoch", "epoch", "time"):
                try:
                    return int(c.varinq(name).Last_Rec) + 1
                except Exception:  # this variable is absent: try the next name
                    continue
        except Exception:  # unreadable here: the reader will say why
            return None
        return None
    lines = head.count(b"\n")
    if lines < 2:
        return None
    try:
        size = p.stat().st_size
    except OSError:
        return None
    return max(0, int(size / (len(head) / lines)) - 1)


def _head(p: Path, n: int) -> bytes | None:
    """The first ``n`` bytes of ``p`` (None: unreadable)."""
    try:
        with open(p, "rb") as fh:
            return fh.read(n)
    except OSError:
        return None


def geomag_format(path: str | os.PathLike[str]) -> str | None:
    """The INTERMAGNET format of a file by its content: ``"IAGA-2002"``, ``"ImagCDF"`` or None.

    IAGA-2002: the first line is the ``Format`` header naming IAGA-2002. ImagCDF: a CDF whose
    ``FormatDescription`` global attribute names the INTERMAGNET CDF format. Anything else (or an
    unreadable file) is None.
    """
    p = Path(path)
    head = _head(p, 256)
    if head is None:
        return None
    if head[:4] in CDF_MAGIC:
        try:
            from fluxcal.io.cdfhead import global_attrs

            g = global_attrs(p)
        except Exception:  # not readable as CDF: the CDF readers say why
            return None
        fd = g.get("FormatDescription")
        text = " ".join(map(str, fd)) if isinstance(fd, list) else str(fd or "")
        return "ImagCDF" if "intermagnet" in text.lower() else None
    first = head.split(b"\n", 1)[0].decode("ascii", "replace").strip().lower()
    if first.startswith("format") and "iaga-2002" in first.replace(" ", ""):
        return "IAGA-2002"
    return None
