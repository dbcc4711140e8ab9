"""The calibration must belong to the data: one check of every calibration against the input it calibrates.

:func:`check_calibrations` is called by the one file driver :func:`fluxcal.pipeline.run.apply_file` (and so
by every input kind — fluxcal's L0 CSV/CDF, IMAP MAG L1A, spinner data — and every calibration source —
``--calibration`` CAL.json or IMAP calibration CDF, ``--store``, ``--ground/--offsets/--alignment``,
SPIN.json) before anything is written.

The rule
--------
*The data's instrument* (:func:`data_identity`) is what the input says of itself:

* an IMAP MAG L1A CDF: the reader's instrument profile (``imap-mag``) and the sensor of its
  ``Logical_source`` (``imap_mag_l1a_norm-mago`` → MAGo);
* fluxcal's L0 CDF (and a spinner CDF): the global attribute ``Logical_source``, ``<instrument>_l0``
  as ``fluxcal simulate telemetry`` writes it (``selene_lmag_l0`` → ``selene-lmag``);
* an L0 CSV, a spinner CSV, a CDF without ``Logical_source``: nothing.

``--instrument NAME`` (``instrument=``) names the instrument for the user; where the data name their
own, NAME must be it.  Names compare without regard to case and to ``-`` versus ``_``.

Every calibration set applied (each store segment, each SPIN.json interval) must then

1. name its instrument: a calibration without one (a SPIN.json without ``"instrument"``, a bare sensor
   calibration, ``"unknown"``) is refused unless ``--instrument`` names it;
2. be of the data's instrument (named by the data or by ``--instrument``), else refused in one line
   naming both;
3. where neither the data nor the user name an instrument, all sets must be of one instrument, and that
   instrument must be one whose raw data can be this input kind: an instrument with its own input
   format (IMAP MAG: L1A CDFs, :data:`OWN_FORMAT`) is refused on fluxcal L0 data.  The calibration's
   instrument is then taken as the data's, and said (a note: not checked against the data);
4. hold the data's sensor where the data name one (the reader's :meth:`sensor` check).

Every refusal is an :class:`~fluxcal.errors.InputError` (exit 2, one line, no output).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fluxcal.errors import InputError

__all__ = ["NO_INSTRUMENT", "OWN_FORMAT", "DataIdentity", "calibration_source", "check_calibrations",
           "data_identity", "said_before", "same_instrument"]

#: Instrument names that mean "the calibration names none".
NO_INSTRUMENT = frozenset({"", "unknown", "none"})
#: Instruments whose raw data come in their own format (not fluxcal's L0), and that format.
OWN_FORMAT = {"imap-mag": "IMAP MAG L1A CDFs (Logical_source imap_mag_l1a_*)"}


@dataclass(frozen=True)
class DataIdentity:
    """What an input file says about the instrument that recorded it.

    Attributes
    ----------
    path : str
        The input file.
    kind : str
        The input kind (the reader's ``kind``, e.g. ``"fluxcal L0"``).
    instrument : str or None
        The instrument the file names (a profile name, or the ``Logical_source`` it names it by); None: none.
    sensor : str or None
        The sensor the file names (IMAP MAG: MAGo or MAGi); None: none.
    evidence : str
        Where the file says so, for messages (e.g. ``"Logical_source 'selene_lmag_l0'"``).
    """

    path: str
    kind: str
    instrument: str | None
    sensor: str | None
    evidence: str

    def describe(self) -> str:
        """``"l0.cdf (Logical_source 'selene_lmag_l0')"`` or ``"l0.csv (names no instrument)"``."""
        return f"{Path(self.path).name} ({self.evidence})"


def _key(name: str) -> str:
    return str(name).strip().lower().replace("_", "-")


def same_instrument(a: str, b: str) -> bool:
    """Whether two instrument names are the same instrument (case and ``-``/``_`` aside)."""
    return _key(a) == _key(b)


@functools.lru_cache(maxsize=64)
def _canonical(name: str) -> str:
    """A built-in profile's name for ``name`` (a name or a profile TOML path); else ``name`` itself."""
    from fluxcal.profile import peek_profile

    try:
        return peek_profile(name).name
    except (InputError, OSError, ValueError):
        return str(name)


def _cdf_logical_source(path: Path) -> str | None:
    from fluxcal.pipeline.readers import _logical_source

    try:
        from fluxcal.io.cdfhead import global_attrs

        g = global_attrs(path)
    except Exception:  # an unreadable CDF is the reader's to refuse, with its own message
        return None
    return _logical_source(g) or None


def data_identity(reader: Any, path: str | os.PathLike[str]) -> DataIdentity:
    """The instrument and sensor an input file names (see the module docstring).

    Parameters
    ----------
    reader : InputReader
        The file's reader (:func:`fluxcal.pipeline.readers.reader_for`).
    path : path-like
    """
    p = Path(path)
    kind = str(getattr(reader, "kind", "input"))
    inst = getattr(reader, "inst", None)
    if inst is not None and hasattr(reader, "info"):  # IMAP MAG L1A: the reader's profile, the file's sensor
        info = reader.info(p)
        return DataIdentity(str(p), kind, str(inst.name), str(info.sensor),
                            f"Logical_source {info.logical_source!r}")
    from fluxcal.pipeline.readers import l0_format

    if p.is_file() and l0_format(p) == "cdf":
        ls = _cdf_logical_source(p)
        if ls:
            low = ls.lower()
            for suffix in ("_l0", "-l0"):
                if low.endswith(suffix):
                    base = ls[: -len(suffix)].replace("_", "-")
                    if _key(base) in NO_INSTRUMENT:  # 'unknown_l0': written without an instrument
                        return DataIdentity(str(p), kind, None, None, f"names no instrument (Logical_source {ls!r})")
                    return DataIdentity(str(p), kind, _canonical(base), None, f"Logical_source {ls!r}")
            if not low.startswith("fluxcal_"):  # fluxcal_spin_*: the simulator's spinner data name no instrument
                return DataIdentity(str(p), kind, ls, None, f"Logical_source {ls!r}")
            return DataIdentity(str(p), kind, None, None, f"names no instrument (Logical_source {ls!r})")
    return DataIdentity(str(p), kind, None, None, "names no instrument")


def calibration_source(cal: Any) -> str:
    """How a calibration is named in messages: its file, its store set(s), or its label."""
    p = getattr(cal, "provenance", None) or {}
    if p.get("store"):
        lay = p.get("layering") or {}
        ids = sorted({int(v) for k, v in lay.items() if isinstance(v, int) and k != "interval"}
                     | {int(v) for v in (lay.get("offsets") or {}).values()})
        return f"{p['store']} (store set{'s' if len(ids) != 1 else ''} {', '.join(f'#{i}' for i in ids)})" \
            if ids else str(p["store"])
    srcs = p.get("sources")
    first = next((v for v in srcs.values() if v), None) if isinstance(srcs, dict) and srcs else None
    return str(p.get("file") or p.get("source") or first or p.get("label") or "calibration")


def _what(cal: Any) -> str:
    sensors = ", ".join(sorted(getattr(cal, "sensors", {}) or {}))
    return f"a calibration of {cal.instrument!r} (sensor{'s' if ',' in sensors else ''} {sensors})"


def _named(cal: Any) -> bool:
    """Whether a calibration names its instrument (SPIN.json: the key ``instrument`` was there)."""
    if _key(cal.instrument) in NO_INSTRUMENT:
        return False
    return (getattr(cal, "provenance", None) or {}).get("instrument_named", True) is not False


def check_calibrations(reader: Any, path: str | os.PathLike[str], sets: Sequence[Any],
                       instrument: str | None = None) -> list[str]:
    """Refuse calibrations that do not belong to the data (the module's rule); the notes to say.

    Parameters
    ----------
    reader : InputReader
        The input's reader.
    path : path-like
        The input file.
    sets : sequence of Calibration
        Every calibration that may be applied to it.
    instrument : str, optional
        ``--instrument``: the instrument the user names (a profile name or TOML path, or a SPIN.json's
        free instrument name).

    Returns
    -------
    list of str
        Notes (one line each, ``fluxcal: note:`` on the terminal and ``Calibration_notes`` in the L1): an
        instrument taken from the calibration or from ``--instrument`` rather than from the data.

    Raises
    ------
    InputError
        A calibration of another instrument than the data's (or ``--instrument``'s), one without an
        instrument where none is named, sets of several instruments, or an instrument with its own data
        format on fluxcal L0 data.
    """
    ident = data_identity(reader, path)
    named = None if instrument is None or not str(instrument).strip() else _canonical(str(instrument))
    name = Path(ident.path).name
    if named is not None and ident.instrument is not None and not same_instrument(named, ident.instrument):
        raise InputError("--instrument", None, f"the instrument of {ident.describe()}: {ident.instrument!r}",
                         repr(named), "drop --instrument or give the data's")
    want = ident.instrument or named
    own = OWN_FORMAT.get(_canonical(want)) if want is not None else None
    if own is not None and getattr(reader, "inst", None) is None:  # e.g. --instrument imap-mag for an L0 CSV
        raise InputError("--instrument", None, f"an instrument whose raw data are {ident.kind} files like {name}",
                         f"{want!r}, whose raw data are {own}", "give the instrument's own data file")
    notes: list[str] = []
    for cal in sets:
        src = calibration_source(cal)
        if ident.sensor is not None and ident.sensor not in cal.sensors:
            raise InputError(src, None, f"a calibration of {ident.sensor}, the sensor of {ident.describe()}",
                             _what(cal), "use the calibration of this sensor")
        if not _named(cal):
            if named is None:
                raise InputError(src, "key 'instrument'", "a calibration that names its instrument (or --instrument "
                                 f"NAME naming it for {name})", f"{_what(cal)}: none named",
                                 "add \"instrument\" to the calibration or pass --instrument NAME")
            continue
        if want is not None and not same_instrument(cal.instrument, want):
            whose = ident.describe() if ident.instrument is not None else f"--instrument for {name}"
            raise InputError(src, None, f"a calibration of {want!r}, the instrument of {whose}", _what(cal),
                             "use the calibration of this instrument")
    insts = sorted({_canonical(c.instrument) for c in sets if _named(c)})
    if want is None:
        if len(insts) > 1:
            raise InputError(calibration_source(sets[-1]), None, f"calibrations of one instrument for {name} "
                             f"({ident.evidence})", f"calibrations of {', '.join(map(repr, insts))}",
                             "pass --instrument NAME")
        own = OWN_FORMAT.get(insts[0]) if insts else None
        if own is not None and getattr(reader, "inst", None) is None:
            raise InputError(calibration_source(sets[-1]), None,
                             f"a calibration of an instrument whose raw data are {ident.kind} files ({name} "
                             f"{ident.evidence}; --instrument NAME names it)",
                             f"{_what(sets[-1])}, whose raw data are {own}",
                             "give this instrument's calibration, or the instrument's own data file")
        if insts:
            notes.append(f"{name} {ident.evidence}: calibrated as {insts[0]!r}, the calibration's instrument "
                         "(not checked against the data; --instrument NAME checks it)")
    elif ident.instrument is None:
        notes.append(f"{name} names no instrument: calibrated as {want!r} (--instrument)")
    if named is not None and any(not _named(c) for c in sets):
        notes.append(f"{calibration_source(next(c for c in sets if not _named(c)))} names no instrument: "
                     f"taken as {named!r} (--instrument)")
    return notes


def said_before(sets: Sequence[Any]) -> tuple[list[str], list[str]]:
    """The warnings and notes the calibrations carry from where they were made (known before the run).

    A store's layering (``l1_attributes`` of :meth:`fluxcal.store.CalibrationStore.layers`: hidden sets,
    offsets from the profile, spans without a ground calibration; intended updates as notes), a range whose
    offsets fell back to the profile's (``offset_fallback_ranges``, files), no alignment (``sources`` without
    one: the profile's nominal attitude).

    Returns
    -------
    warnings, notes : list of str
        One line each, in order, without repeats.
    """
    warned: list[str] = []
    noted: list[str] = []

    def add(to: list[str], line: str) -> None:
        if line and line != "none" and line not in to:
            to.append(line)

    for cal in sets:
        p = getattr(cal, "provenance", None) or {}
        att = p.get("l1_attributes") or {}
        if att:
            for line in str(att.get("Calibration_warnings", "none")).split(" | "):
                add(warned, line.strip())
            for line in str(att.get("Calibration_notes", "none")).split(" | "):
                add(noted, line.strip())
            continue
        fb = sorted({int(r) for r in p.get("offset_fallback_ranges") or []})
        if fb:
            src = (p.get("sources") or {}).get("offsets") or "the offsets"
            add(warned, f"{src} holds no offsets of range(s) {', '.join(map(str, fb))}: the profile's nominal "
                        "offsets are used there")
        srcs = p.get("sources")
        if isinstance(srcs, dict) and "alignment" in srcs and not srcs.get("alignment"):
            add(noted, "no alignment calibration (ALIGNMENT.json): B_sc uses the profile's nominal attitude")
    return warned, noted
