"""cdflib's CDF writer, made cheaper to start and to fill with attributes; the same bytes.

:func:`linking_cdf_class` is the writer class every fluxcal CDF output uses (the L1 CDF of
:mod:`fluxcal.pipeline.writers`, ImagCDF): cdflib's ``cdfwrite.CDF`` with the variable-attribute
entries linked in constant time, and :class:`CdflibPlatform` answering cdflib's question about the
platform without a child process.  ``tests/unit/test_writers_cdf.py`` checks the bytes against cdflib's
own writer.
"""

from __future__ import annotations

from typing import Any

__all__ = ["CdflibPlatform", "linking_cdf_class"]

#: the class, made once per process (tests set it to cdflib's own ``cdfwrite.CDF`` to compare bytes)
LINKING_CDF: Any = None


class CdflibPlatform:
    """What cdflib's CDF writer asks of :mod:`platform` (``system()``, ``uname()[5]``, to pick the SUN
    encoding on SunOS sparc), without the subprocess: ``platform.uname()[5]``, the processor, runs
    ``uname -p`` in a child process on Linux (6 ms of every writer's start, once per process).  Off SunOS
    the writer's choice does not depend on the processor, which is then given as ``""``; on SunOS the
    real ``platform.uname()`` answers."""

    @staticmethod
    def system() -> str:
        import platform

        return platform.system()

    @staticmethod
    def uname() -> tuple[str, ...]:
        import platform

        if platform.system() == "SunOS":
            return tuple(platform.uname())
        u = platform.uname()
        return (u.system, u.node, u.release, u.version, u.machine, "")

    def __getattr__(self, name: str) -> Any:  # anything else cdflib may ask: the real module's
        import platform

        return getattr(platform, name)


def linking_cdf_class() -> Any:
    """cdflib's CDF writer with the variable attributes linked in constant time.

    cdflib appends each variable-attribute entry (AEDR) by walking the attribute's chain of entries from
    its head, one seek and read per entry, to find where the new one goes: O(n²) over a file's
    variables (3,500 seeks for the ~200 entries of an L1 CDF, about half of the attribute write).  The
    writer here remembers each attribute's last entry and, when the new entry's variable number is
    higher (fluxcal writes variables in order), links it after that one and updates the ADR's count
    and maximum exactly as cdflib does; any other case goes to cdflib's own walk.  The file's bytes
    are the same (``tests/unit/test_writers_cdf.py``)."""
    global LINKING_CDF
    if LINKING_CDF is not None:
        return LINKING_CDF
    import cdflib
    import cdflib.cdfwrite

    if not isinstance(cdflib.cdfwrite.pf, CdflibPlatform):
        cdflib.cdfwrite.pf = CdflibPlatform()

    class LinkingCDF(cdflib.cdfwrite.CDF):
        def _update_aedr_link(self, f: Any, attrNum: int, zVar: bool, varNum: int, offset: int) -> None:
            tails = self.__dict__.setdefault("_fluxcal_aedr_tails", {})
            key = (attrNum, bool(zVar))
            adr = self.attrsinfo[attrNum][2]
            at = adr + (56 if zVar else 36)  # the ADR's NzEntries / NgrEntries, then MAXzEntry / MAXgrEntry
            f.seek(at, 0)
            entries = int.from_bytes(f.read(4), "big", signed=True)
            max_entry = int.from_bytes(f.read(4), "big", signed=True)
            tail = tails.get(key)
            if tail is not None and entries > 0 and varNum > tail[1]:
                self._update_offset_value(f, tail[0] + 12, 8, offset)  # the last entry's AEDRnext
                self._update_offset_value(f, at, 4, entries + 1)
                if max_entry < varNum:
                    self._update_offset_value(f, at + 4, 4, varNum)
                tails[key] = (offset, varNum)
                return
            super()._update_aedr_link(f, attrNum, zVar, varNum, offset)
            if entries == 0:  # the chain's first entry: its tail from now on
                tails[key] = (offset, varNum)

    LINKING_CDF = LinkingCDF
    return LinkingCDF
