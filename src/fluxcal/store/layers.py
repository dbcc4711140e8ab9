"""Calibrations layered by kind: which stored set supplies each part of the calibration, sample by sample.

A store set may hold any subset of the kinds

==============  ==================  ============================================================
kind            file                 what it supplies
==============  ==================  ============================================================
``ground``      RESULT.json          sensitivities ``A`` per range and the sensor angles (Cε)
``offsets``     OFFSETS.json         zero offsets (and temperature model) of *the ranges it lists*
``alignment``   ALIGNMENT.json       the in-flight alignment (sensor-mirror → spacecraft)
``scalar``      SCALAR.json          a scalar calibration, applied to the sensor-frame field
``calibration`` CAL.json / IMAP CDF  a general calibration (contract section 7), complete by itself
==============  ==================  ============================================================

The rule, per sample and per kind (offsets: per range): **the newest set (highest store id)
whose validity covers the sample and that holds the kind applies**.  The time axis is cut at
every finite validity bound of every set; in each segment the choice is constant, and adjacent
segments with the same choice are joined.  Each segment becomes one calibration the pipeline
applies (a model :class:`~fluxcal.calibration.model.Calibration`, built by
:func:`fluxcal.calibration.selene.from_documents` from the segment's documents, or the general
calibration itself) with the segment as its validity, so the pipeline's own set selection
(``set_index`` in the L1 = the segment) gives the layered result.

* A range absent from every offsets set valid there gets the profile's nominal offsets (a
  *fallback*, warned and recorded); no alignment: the profile's nominal attitude (recorded).
* A segment where no set holds a ground calibration (nor a general one) is not calibrated by
  any layer: its samples get the nearest segment and the ``OUTSIDE_VALIDITY`` flag (warned).
* A general calibration is complete: in a segment where it is the newest set, it applies whole
  and hides every older document. Documents of *newer* sets replace it only as a whole (they
  must include a ground calibration there); a newer set holding only offsets, an alignment or a
  scalar calibration on top of a general calibration is refused (it cannot be merged into an
  arbitrary chain).
* Where a newer set hides a kind (or a range's offsets) of an older valid set, a line names both
  sets and the time span: a *note* where the newer set is an update of parts (it holds neither a
  ground nor a general calibration: e.g. an offsets-only import superseding older offsets, the
  intended use), a *warning* where a full set hides another's documents.

Scalar calibration (SCALAR.json, contract section 6; :mod:`fluxcal.natural.scalar`): it corrects
the orthogonal sensor-frame field ``B_s`` (the L1 ``*_sensor`` components, the frame the scalar fit
is made in) by ``B_s' = C(ε) S (B_s − O)`` (scales ``S``, offsets ``O`` in nT, non-orthogonality
``C = E(ε)⁻¹``), before the rotation to the spacecraft frame.  In the model's terms each range's
``matrix`` becomes ``K Mx`` and ``offset_after`` becomes ``K (offset_after − O)`` with ``K = C S``;
the matrix covariance is propagated through ``K`` and the offsets' sigmas of SCALAR.json are added
to ``offset_after_cov``; the sigmas of the scales and angles are not propagated.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fluxcal.errors import InputError

__all__ = ["Layer", "Layering", "Segment", "apply_scalar_to_calibration", "build_layers", "build_spin_layers",
           "format_time", "scalar_matrix"]

NEVER = (int(np.iinfo(np.int64).min), int(np.iinfo(np.int64).max))
#: The document kinds (everything but the general calibration).
DOCUMENT_KINDS = ("ground", "offsets", "alignment", "scalar")


@dataclass(frozen=True)
class Layer:
    """One stored set as the layering sees it.

    Attributes
    ----------
    id : int
        Store id (priority: higher is newer).
    label : str
        ``"name vN"``.
    valid_from_ns, valid_to_ns : int
        Validity (int64 ns since 1970, open bounds :data:`NEVER`).
    docs : dict
        Parsed documents by kind: ``dict`` for ground/offsets/alignment/scalar, a model
        ``Calibration`` for ``calibration``.
    """

    id: int
    label: str
    valid_from_ns: int
    valid_to_ns: int
    docs: Mapping[str, Any]

    def offset_ranges(self) -> set[int]:
        o = self.docs.get("offsets")
        if not isinstance(o, Mapping) or not isinstance(o.get("ranges"), Mapping):
            return set()
        return {int(k) for k in o["ranges"]}


@dataclass(frozen=True)
class Segment:
    """The choice in one time segment ``[valid_from, valid_to)``: the store id supplying each kind.

    ``offsets`` maps a range number to the store id of its offsets (ranges absent: profile fallback).
    """

    valid_from_ns: int
    valid_to_ns: int
    ground: int | None = None
    offsets: tuple[tuple[int, int], ...] = ()
    alignment: int | None = None
    scalar: int | None = None
    calibration: int | None = None
    fallback_ranges: tuple[int, ...] = ()
    #: (store id, interval index) of the SPIN.json interval applied (spin layering only).
    spin: tuple[int, int] | None = None

    @property
    def key(self) -> tuple[Any, ...]:
        return (self.ground, self.offsets, self.alignment, self.scalar, self.calibration, self.fallback_ranges,
                self.spin)

    @property
    def calibrated(self) -> bool:
        return self.ground is not None or self.calibration is not None or self.spin is not None

    def describe(self) -> str:
        """One line: ``[from, to): ground #1, offsets r0 #2 r1-r3 #1, alignment #1``."""
        span = f"[{format_time(self.valid_from_ns, 'open')}, {format_time(self.valid_to_ns, 'open')})"
        if self.spin is not None:
            return f"{span}: spin #{self.spin[0]} interval {self.spin[1]}"
        if self.calibration is not None:
            return f"{span}: general calibration #{self.calibration}"
        if self.ground is None:
            return f"{span}: no ground calibration (not calibrated by any set)"
        parts = [f"ground #{self.ground}"]
        by: dict[int, list[int]] = {}
        for r, sid in self.offsets:
            by.setdefault(sid, []).append(r)
        offs = [f"{_ranges_text(rs)} #{sid}" for sid, rs in sorted(by.items())]
        if self.fallback_ranges:
            offs.append(f"{_ranges_text(list(self.fallback_ranges))} profile defaults")
        parts.append("offsets " + ", ".join(offs))
        parts.append(f"alignment #{self.alignment}" if self.alignment is not None else "alignment nominal attitude")
        if self.scalar is not None:
            parts.append(f"scalar #{self.scalar}")
        return f"{span}: " + "; ".join(parts)


@dataclass
class Layering:
    """The result of :func:`build_layers`.

    Attributes
    ----------
    segments : list of Segment
        The calibrated segments, in time order (their index is the L1 ``set_index``).
    calibrations : list
        One model :class:`~fluxcal.calibration.model.Calibration` per segment, validity = the segment.
    warnings : list of str
        Hidden kinds and fallbacks, one line each.
    labels : dict
        Store id -> ``"name vN"``.
    notes : list of str
        Information, one line each: parts superseded by an intended update (a set holding neither a
        ground nor a general calibration), the nominal attitude used where no alignment is stored.
    """

    segments: list[Segment]
    calibrations: list[Any]
    warnings: list[str] = field(default_factory=list)
    labels: dict[int, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def used(self) -> dict[str, list[int]]:
        """The store ids used for each kind (over all segments), ascending."""
        out: dict[str, set[int]] = {k: set() for k in (*DOCUMENT_KINDS, "calibration", "spin")}
        for s in self.segments:
            if s.spin is not None:
                out["spin"].add(s.spin[0])
            for k in ("ground", "alignment", "scalar", "calibration"):
                v = getattr(s, k)
                if v is not None:
                    out[k].add(v)
            out["offsets"].update(sid for _, sid in s.offsets)
        return {k: sorted(v) for k, v in out.items()}

    def fallback_ranges(self) -> list[int]:
        return sorted({r for s in self.segments for r in s.fallback_ranges})

    def attributes(self, store: str = "") -> dict[str, str]:
        """Global attributes of the L1 output naming the sets used (strings)."""
        used = self.used()

        def names(ids: list[int]) -> str:
            return ", ".join(f"{i} ({self.labels.get(i, '?')})" for i in ids) or "none"

        att = {"Calibration_store": store,
               "Calibration_layering": "per kind (offsets per range) the newest valid set holding it; "
                                       "the per-record variable calibration_set is the segment index k of "
                                       "Calibration_segments"}
        for k, ids in used.items():
            att[f"Calibration_set_{k}"] = names(ids)
        att["Calibration_segments"] = " | ".join(f"{i}: {s.describe()}" for i, s in enumerate(self.segments))
        att["Calibration_offset_fallback_ranges"] = ", ".join(map(str, self.fallback_ranges())) or "none"
        att["Calibration_warnings"] = " | ".join(self.warnings) or "none"
        att["Calibration_notes"] = " | ".join(self.notes) or "none"
        return att

    def report_lines(self) -> list[str]:
        """What ``apply --store`` prints: the sets used per kind and every segment."""
        used = self.used()
        def names(ids: list[int]) -> str:
            return ", ".join(f"#{i} ({self.labels.get(i, '?')})" for i in ids)

        lines = ["calibration sets used: " + "; ".join(f"{k} {names(ids)}" for k, ids in used.items() if ids)]
        if not used["alignment"] and not used["calibration"] and not used["spin"]:
            lines.append("alignment: none stored, the profile's nominal attitude")
        lines += [f"segment {i} {s.describe()}" for i, s in enumerate(self.segments)]
        return lines


def format_time(ns: int, open_text: str = "open") -> str:
    """ISO 8601 UTC of int64 ns (``open_text`` for an open bound)."""
    if int(ns) in NEVER:
        return open_text
    return str(np.datetime_as_string(np.datetime64(int(ns), "ns"), unit="s")) + "Z"


def _ranges_text(rs: Sequence[int]) -> str:
    rs = sorted(rs)
    return ("range " if len(rs) == 1 else "ranges ") + ",".join(map(str, rs))


# --------------------------------------------------------------------------- scalar calibration
def scalar_matrix(parameters: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """``K = C(ε) S`` and the offsets ``O`` (nT) of SCALAR.json's nine parameters.

    Parameters
    ----------
    parameters : sequence of 9 floats
        In the order of :data:`fluxcal.natural.scalar.PARAMETER_NAMES` (scales, offsets nT, angles deg).

    Returns
    -------
    k : ndarray, shape (3, 3)
        ``B' = K (B − O)``.
    o : ndarray, shape (3,), nT
    """
    from fluxcal.natural.scalar import axis_matrix

    p = np.asarray(parameters, float)
    e, _ = axis_matrix(*np.deg2rad(p[6:9]))
    return np.linalg.inv(e) @ np.diag(p[:3]), p[3:6].copy()


def apply_scalar_to_calibration(cal: Any, parameters: Sequence[float], sigma: Sequence[float] | None = None,
                                sensor: str | None = None) -> Any:
    """A model ``Calibration`` with a scalar calibration composed onto the sensor-frame field.

    ``B_s' = K (B_s − O)``: per range ``matrix → K Mx``, ``offset_after → K (offset_after − O)``,
    ``matrix_cov → (K⊗I) matrix_cov (K⊗I)ᵀ`` (row-major elements), ``offset_after_cov →
    K (offset_after_cov + diag σ_O²) Kᵀ``.  Rotation stages (to the spacecraft frame) are unchanged.
    """
    k, o = scalar_matrix(parameters)
    so = np.zeros(3)
    if sigma is not None:
        s = np.asarray(sigma, float)[3:6]
        so = np.where(np.isfinite(s), s, 0.0)
    kk = np.kron(k, np.eye(3))  # vec_rowmajor(K M) = (K ⊗ I) vec_rowmajor(M)
    sensors = {}
    for name, sc in cal.sensors.items():
        if sensor is not None and name != sensor:
            sensors[name] = sc
            continue
        ranges = {}
        for r, rc in sc.ranges.items():
            oacov = np.zeros((3, 3)) if rc.offset_after_cov is None else np.asarray(rc.offset_after_cov, float)
            ranges[r] = dataclasses.replace(
                rc, matrix=k @ rc.matrix, offset_after=k @ (np.asarray(rc.offset_after, float) - o),
                matrix_cov=None if rc.matrix_cov is None else kk @ rc.matrix_cov @ kk.T,
                offset_after_cov=k @ (oacov + np.diag(so ** 2)) @ k.T)
        sensors[name] = dataclasses.replace(sc, ranges=ranges)
    return dataclasses.replace(cal, sensors=sensors)


# --------------------------------------------------------------------------- the layering
def _nominal_offsets(profile: Any, r: int) -> dict[str, Any]:
    spec = profile.ranges[r]
    return {"offset_nT": dict(zip("xyz", np.asarray(spec.offset_nT, float).tolist(), strict=True)),
            "offset_sigma_nT": dict(zip("xyz", np.asarray(spec.offset_sigma_nT, float).tolist(), strict=True))}


def _choose(valid: list[Layer], profile_ranges: Sequence[int]) -> Segment:
    """The choice among the sets valid in one segment (``valid`` ascending by id)."""
    cal = [L for L in valid if "calibration" in L.docs]
    newest_cal = cal[-1].id if cal else None
    docs = [L for L in valid if newest_cal is None or L.id > newest_cal]
    if newest_cal is not None and docs and not any("ground" in L.docs for L in docs):
        L = docs[-1]
        raise InputError(f"store set {L.id}", None, "a set that layers onto a general calibration (set "
                         f"{newest_cal}) to hold a ground calibration too",
                         f"only {', '.join(k for k in L.docs)}",
                         "import a general calibration (CAL.json) or a full set (--ground with the others) instead")
    if newest_cal is not None and not docs:
        return Segment(0, 0, calibration=newest_cal)

    def newest(kind: str) -> int | None:
        held = [L.id for L in docs if kind in L.docs]
        return held[-1] if held else None

    offs, fb = [], []
    for r in profile_ranges:
        held = [L.id for L in docs if r in L.offset_ranges()]
        if held:
            offs.append((r, held[-1]))
        else:
            fb.append(r)
    return Segment(0, 0, ground=newest("ground"), offsets=tuple(offs), alignment=newest("alignment"),
                   scalar=newest("scalar"), fallback_ranges=tuple(fb))


def _hidden(valid: list[Layer], seg: Segment, profile_ranges: Sequence[int]) -> list[tuple[int, str, int]]:
    """(hider id, what, hidden id) for every kind an older valid set holds but a newer one supplies."""
    out = []
    if seg.calibration is not None:
        for L in valid:
            if L.id < seg.calibration:
                out.append((seg.calibration, "calibration (" + ", ".join(L.docs) + ")", L.id))
        return out
    for k in ("ground", "alignment", "scalar"):
        sid = getattr(seg, k)
        for L in valid:
            if sid is not None and L.id < sid and k in L.docs:
                out.append((sid, k, L.id))
    for r, sid in seg.offsets:
        for L in valid:
            if L.id < sid and r in L.offset_ranges():
                out.append((sid, f"offsets of range {r}", L.id))
    for L in valid:  # documents under a newer full set that replaces a general calibration
        if "calibration" in L.docs and seg.ground is not None and L.id < seg.ground:
            out.append((seg.ground, "general calibration", L.id))
    return out


def build_layers(layers: Sequence[Layer], profile: Any, alignment_source: str = "events",
                 store: str = "store") -> Layering:
    """Layer the stored sets by kind (see the module docstring).

    Parameters
    ----------
    layers : sequence of Layer
        The candidate sets (one instrument).
    profile : InstrumentProfile
        The instrument (range list, nominal offsets and attitude).
    alignment_source : {"events", "trend", "joint"}
        As ``apply --alignment-source``.
    store : str
        Names the store in sources and messages.

    Returns
    -------
    Layering

    Raises
    ------
    InputError
        No set holds a ground or general calibration anywhere, or a partial set on top of a
        general calibration.
    """
    from fluxcal.calibration.selene import from_documents

    layers = sorted(layers, key=lambda L: L.id)
    labels = {L.id: L.label for L in layers}
    ranges = sorted(profile.ranges)
    bounds = sorted({b for L in layers for b in (L.valid_from_ns, L.valid_to_ns) if b not in NEVER})
    edges = [NEVER[0], *bounds, NEVER[1]]
    raw: list[Segment] = []
    hidden: dict[tuple[int, str, int], list[int]] = {}
    uncovered: list[tuple[int, int]] = []
    for lo, hi in itertools.pairwise(edges):
        valid = [L for L in layers if L.valid_from_ns <= lo and L.valid_to_ns >= hi]
        if not valid:
            continue
        seg = dataclasses.replace(_choose(valid, ranges), valid_from_ns=lo, valid_to_ns=hi)
        if not seg.calibrated:
            uncovered.append((lo, hi))
            continue
        for h in _hidden(valid, seg, ranges):
            span = hidden.setdefault(h, [lo, hi])
            span[0], span[1] = min(span[0], lo), max(span[1], hi)
        if raw and raw[-1].valid_to_ns == lo and raw[-1].key == seg.key:
            raw[-1] = dataclasses.replace(raw[-1], valid_to_ns=hi)
        else:
            raw.append(seg)
    if not raw:
        raise InputError(store, None, f"a set of {profile.name!r} holding a ground calibration (RESULT.json) or a "
                         "general calibration", "only sets with offsets/alignment/scalar documents",
                         "import a RESULT.json with `fluxcal store import --ground`")
    warnings: list[str] = []
    notes: list[str] = []
    full = {L.id for L in layers if "ground" in L.docs or "calibration" in L.docs}
    for (hider, what, old), (lo, hi) in _grouped(hidden):
        span = f"over [{format_time(lo)}, {format_time(hi)})"
        if hider in full:  # a full set over another's documents: said as a warning
            warnings.append(f"store set {hider} ({labels[hider]}) hides the {what} of set {old} ({labels[old]}) "
                            f"{span}")
        else:  # an update of parts (offsets-only, alignment-only, scalar): the intended use, information
            notes.append(f"store set {hider} ({labels[hider]}) updates the {what} of set {old} ({labels[old]}) "
                         f"{span}")
    bare = [i for i, s in enumerate(raw) if s.ground is not None and s.alignment is None]
    if bare:
        notes.append(f"no stored set holds an alignment (ALIGNMENT.json) in segment{'s' if len(bare) > 1 else ''} "
                     f"{', '.join(map(str, bare))}: B_sc uses the profile's nominal attitude there")
    for s in raw:
        if s.fallback_ranges:
            warnings.append(f"no stored set holds offsets of {_ranges_text(list(s.fallback_ranges))} over "
                            f"[{format_time(s.valid_from_ns)}, {format_time(s.valid_to_ns)}): the profile's "
                            "nominal offsets are used")
    for lo, hi in uncovered:
        warnings.append(f"no stored set holds a ground calibration over [{format_time(lo)}, {format_time(hi)}): "
                        "samples there take the nearest segment and are flagged outside validity")
    by_id = {L.id: L for L in layers}
    cals = []
    for i, s in enumerate(raw):
        prov = {"label": f"segment {i} of {store}: {s.describe()}", "store": store,
                "layering": {"ground": s.ground, "offsets": {str(r): sid for r, sid in s.offsets},
                             "alignment": s.alignment, "scalar": s.scalar, "calibration": s.calibration}}
        if s.calibration is not None:
            c = by_id[s.calibration].docs["calibration"]
            cals.append(dataclasses.replace(c.with_validity(s.valid_from_ns, s.valid_to_ns),
                                            provenance={**c.provenance, **prov}))
            continue
        odat = {"ranges": {}, "method": "layered: " + ", ".join(
            f"range {r} set {sid}" for r, sid in s.offsets)}
        tabs = dict(s.offsets)
        for r in ranges:
            if r in tabs:
                src = by_id[tabs[r]].docs["offsets"]["ranges"]
                odat["ranges"][str(r)] = next(v for k, v in src.items() if int(k) == r)
            else:
                odat["ranges"][str(r)] = _nominal_offsets(profile, r)
        sources = {"ground": f"{store}#{s.ground}/ground",
                   "offsets": ", ".join(f"{store}#{sid}/offsets" for sid in sorted({v for _, v in s.offsets}))
                   or "profile defaults",
                   "alignment": None if s.alignment is None else f"{store}#{s.alignment}/alignment"}
        adat = None if s.alignment is None else by_id[s.alignment].docs["alignment"]
        cal = from_documents(by_id[s.ground].docs["ground"], odat, adat, profile, alignment_source,
                             int(s.valid_from_ns), int(s.valid_to_ns), prov, sources)
        cal = dataclasses.replace(cal, provenance={**cal.provenance,
                                                   "offset_fallback_ranges": list(s.fallback_ranges)})
        if s.scalar is not None:
            from fluxcal.calibration.documents import ScalarDocument

            sd = ScalarDocument.from_dict(by_id[s.scalar].docs["scalar"], f"{store}#{s.scalar}/scalar")
            cal = apply_scalar_to_calibration(cal, sd.parameters, sd.sigma)
            cal = dataclasses.replace(cal, provenance={**cal.provenance, "sources": {
                **sources, "scalar": f"{store}#{s.scalar}/scalar"}})
        cals.append(cal)
    return Layering(raw, cals, warnings, labels, notes)


def _grouped(hidden: Mapping[tuple[int, str, int], list[int]]) -> list[tuple[tuple[int, str, int], list[int]]]:
    """The hidden parts with the ranges' offsets of one (newer set, older set, span) said once: "offsets of
    ranges 0,1,2,3" for four lines "offsets of range r"."""
    by: dict[tuple[int, int, int, int], list[str]] = {}
    for (hider, what, old), (lo, hi) in sorted(hidden.items()):
        by.setdefault((hider, old, lo, hi), []).append(what)
    out = []
    for (hider, old, lo, hi), whats in by.items():
        rs = sorted(int(w.rsplit(" ", 1)[1]) for w in whats if w.startswith("offsets of range "))
        order = ("ground", "alignment", "scalar")
        rest = sorted((w for w in whats if not w.startswith("offsets of range ")),
                      key=lambda w: order.index(w) if w in order else len(order))
        if rs:
            rest.append("offsets of " + _ranges_text(rs))
        text = rest[0] if len(rest) == 1 else ", ".join(rest[:-1]) + " and " + rest[-1]
        out.append(((hider, text, old), [lo, hi]))
    return sorted(out, key=lambda item: (item[0][0], item[0][2], item[1][0]))


# --------------------------------------------------------------------------- spin calibrations
def build_spin_layers(layers: Sequence[Layer], store: str = "store") -> Layering:
    """Layer stored spin calibrations (SPIN.json, contract section 8) by kind, as every other kind.

    Each set's ``docs["spin"]`` is the list of its intervals' calibrations
    (:func:`fluxcal.calibration.spin.calibrations_from_spin`), each valid over its interval ``[start,
    end + 1 ns)`` clipped to the set's validity.  Per sample, the newest set (highest id) with an
    interval covering it applies that interval; the time axis is cut at every interval bound, adjacent
    pieces of one interval are joined.  A sample that no interval covers takes the nearest segment and is
    flagged ``OUTSIDE_VALIDITY`` by the pipeline (its calibrations' validities do not cover it).

    Parameters
    ----------
    layers : sequence of Layer
        Sets of one instrument, each holding the kind ``spin``.
    store : str
        Names the store in sources and messages.

    Returns
    -------
    Layering
        One calibration per segment (validity = the segment), ``Segment.spin`` = (store id, interval).
    """
    layers = sorted(layers, key=lambda L: L.id)
    labels = {L.id: L.label for L in layers}
    pieces = []  # (id, interval index, lo, hi, calibration)
    for L in layers:
        for i, c in enumerate(L.docs["spin"]):
            lo, hi = max(int(c.valid_from_ns), L.valid_from_ns), min(int(c.valid_to_ns), L.valid_to_ns)
            if hi > lo:
                pieces.append((L.id, i, lo, hi, c))
    edges = sorted({b for p in pieces for b in (p[2], p[3])})
    raw: list[Segment] = []
    cal_of: dict[tuple[int, int], Any] = {}
    hidden: dict[tuple[int, int, int, int], list[int]] = {}
    for lo, hi in itertools.pairwise(edges):
        cover = [p for p in pieces if p[2] <= lo and p[3] >= hi]
        if not cover:
            continue
        top = cover[-1]  # pieces are in id order; one set's intervals do not overlap
        cal_of[(top[0], top[1])] = top[4]
        for p in cover[:-1]:
            span = hidden.setdefault((top[0], top[1], p[0], p[1]), [lo, hi])
            span[0], span[1] = min(span[0], lo), max(span[1], hi)
        seg = Segment(lo, hi, spin=(top[0], top[1]))
        if raw and raw[-1].valid_to_ns == lo and raw[-1].key == seg.key:
            raw[-1] = dataclasses.replace(raw[-1], valid_to_ns=hi)
        else:
            raw.append(seg)
    if not raw:
        raise InputError(store, None, "a spin calibration with an interval inside its set's validity", "none")
    warnings = [f"store set {a} ({labels[a]}) interval {ia} hides set {b} ({labels[b]}) interval {ib} over "
                f"[{format_time(lo)}, {format_time(hi)})" for (a, ia, b, ib), (lo, hi) in sorted(hidden.items())]
    cals = []
    for k, s in enumerate(raw):
        assert s.spin is not None
        c = cal_of[s.spin]
        prov = {**c.provenance, "label": f"segment {k} of {store}: {s.describe()}", "store": store,
                "layering": {"spin": s.spin[0], "interval": s.spin[1]}}
        cals.append(dataclasses.replace(c.with_validity(s.valid_from_ns, s.valid_to_ns), provenance=prov))
    return Layering(raw, cals, warnings, labels)
