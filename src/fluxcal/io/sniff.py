"""What kind of file a path holds, from its first bytes and (for a CDF) its header only.

Kept apart from the readers so that asking costs neither their imports nor a parse of the data: a
``fluxcal apply`` asks before it knows which reader it needs.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["CDF_MAGIC", "geomag_format"]

#: the first four bytes of a CDF (version 3, version 2.6-2.7) and the magic of a file compressed whole
CDF_MAGIC = (b"\xcd\xf3\x00\x01", b"\xcd\xf2\x60\x02", b"\x00\x00\xff\xff")


def geomag_format(path: str | os.PathLike[str]) -> str | None:
    """The INTERMAGNET format of a file by its content: ``"IAGA-2002"``, ``"ImagCDF"`` or None.

    IAGA-2002: the first line is the ``Format`` header naming IAGA-2002. ImagCDF: a CDF whose
    ``FormatDescription`` global attribute names the INTERMAGNET CDF format. Anything else (or an
    unreadable file) is None.
    """
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            head = fh.read(256)
    except OSError:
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
