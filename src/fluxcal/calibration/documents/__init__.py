"""The one reader and writer of fluxcal's JSON documents: RESULT.json, OFFSETS.json, ALIGNMENT.json, SCALAR.json.

Every other module reads and writes these files through the frozen document objects here:

* :class:`GroundDocument` — RESULT.json of ``fluxcal ground fit`` (contract section 1);
* :class:`OffsetsDocument` — OFFSETS.json of ``offset fit`` / ``offset inflight`` (sections 2 and 6);
* :class:`AlignmentDocument` — ALIGNMENT.json of ``inflight fit`` (section 4);
* :class:`ScalarDocument` — SCALAR.json of ``scalar fit`` (section 6).

Each has ``from_dict(data, source)`` / ``from_json(path)`` (strict: a missing or malformed key raises
:class:`~fluxcal.errors.InputError` naming the file, the key, what was expected and what was found) and
``to_dict()`` / ``to_json(path)``.  A document keeps the whole JSON object it was made from in
:attr:`raw` (the contract's keys *and* fluxcal's extra keys, unchanged), so writing a document writes
the same bytes the producers wrote before this module existed; the typed attributes are parsed from it
(numpy arrays are read-only; documents compare by identity, compare ``to_dict()`` for content).

The sensitivity that goes with Cε
---------------------------------
The telemetry chain (contract section 5) builds Cε from the ``average`` sensor angles of RESULT.json,
the paper's practice.  The sensitivity that belongs with that Cε is the one *refitted with the angles
held at the average* (the paper's Table 6 practice; fluxcal's extra key
``sensitivity_at_average_angles_nT_per_digit``); the per-range joint fit's ``sensitivity_nT_per_digit``
belongs with that range's own angles.  :attr:`GroundRange.sensitivity` is therefore the at-average value
when the document has it, else the per-range fit's value (a RESULT.json written by another tool), and
every consumer (the telemetry chain, the offset fits, the natural-field tools) uses that property.

Units: nT, nT/digit, degrees in the files (``*_deg`` attributes), radians where the name says ``_rad``.
Frames: offsets are in the sensor frame, subtracted (``A M − B_offset``); alignment deviations are the
Euler angles (α, β, γ) of eq. (12) added to the profile's nominal attitude (``B_mag = R B_sc``).

Modules: one per document (:mod:`.ground`, :mod:`.offsets`, :mod:`.alignment`, :mod:`.scalar`), the
shared key names, parsing helpers and base class in :mod:`._common`; every name is importable from
this package.
"""

from __future__ import annotations

from fluxcal.calibration.documents._common import (
    _Document,
    check_instrument,
    parse_json_text,
    parse_time,
    read_json,
    sensitivity_keys,
)
from fluxcal.calibration.documents.alignment import AlignmentDocument, AlignmentEvent
from fluxcal.calibration.documents.ground import GroundDocument, GroundRange
from fluxcal.calibration.documents.offsets import OffsetRange, OffsetsDocument, TemperatureModel
from fluxcal.calibration.documents.scalar import ScalarDocument

__all__ = [
    "AlignmentDocument",
    "AlignmentEvent",
    "GroundDocument",
    "GroundRange",
    "OffsetRange",
    "OffsetsDocument",
    "ScalarDocument",
    "TemperatureModel",
    "DOCUMENTS",
    "check_instrument",
    "parse_json_text",
    "parse_time",
    "sensitivity_keys",
    "read_json",
]

#: The document class of each kind (the calibration store's ``kind`` column and file names).
DOCUMENTS: dict[str, type[_Document]] = {"ground": GroundDocument, "offsets": OffsetsDocument,
                                          "alignment": AlignmentDocument, "scalar": ScalarDocument}
