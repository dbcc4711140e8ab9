"""Every fallback of a run said: the records a calibration does not cover, found while the run streams.

The calibrations' own fallbacks (a store set hidden by a newer one, a range's offsets from the profile, no
alignment) are known before the run; what depends on the data is known only once its records are read:

* records outside the validity of every calibration (a span of the data that no store set covers, or
  that a file's validity leaves out): calibrated with the nearest calibration in time and flagged
  ``OUTSIDE_VALIDITY`` (also where a rotation stage with its own validity does not cover them);
* records in a range that no calibration calibrates (flagged ``UNCALIBRATED_RANGE``, NaN field).

:class:`RunLog` collects both from the calibrated chunks (their ``quality``, ``time_ns``, ``range``) and
gives one warning line per kind, with the spans (UTC) where it happened.  The driver
(:func:`fluxcal.pipeline.run.apply_file`) prints each line (``fluxcal: warning:``) and writes them into
the output's ``Calibration_warnings``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fluxcal.pipeline.quality import OUTSIDE_VALIDITY, UNCALIBRATED_RANGE

__all__ = ["MAX_SPANS", "RunLog"]

#: Spans named in one line (the others are counted).
MAX_SPANS = 5


def _iso(ns: int) -> str:
    return str(np.datetime_as_string(np.datetime64(int(ns), "ns"), unit="ms")) + "Z"


@dataclass
class RunLog:
    """The data-dependent fallbacks of one run (records outside validity, uncalibrated ranges).

    Attributes
    ----------
    outside : int
        Records flagged ``OUTSIDE_VALIDITY``.
    spans : list of [int, int, int]
        Runs of consecutive such records: first and last time (int64 ns UTC), record count.
    uncalibrated : dict of int to int
        Range number -> records flagged ``UNCALIBRATED_RANGE`` in it.
    records : int
        Records seen.
    """

    outside: int = 0
    spans: list[list[int]] = field(default_factory=list)
    uncalibrated: dict[int, int] = field(default_factory=dict)
    records: int = 0
    _open: bool = False

    def add(self, part: dict[str, np.ndarray]) -> None:
        """Take one calibrated chunk (``quality`` (N,) uint16, ``time_ns`` (N,) int64 ns, ``range`` (N,))."""
        q = np.asarray(part["quality"])
        n = q.shape[0]
        if n == 0:
            return
        t = np.asarray(part["time_ns"], np.int64)
        out = (q & OUTSIDE_VALIDITY) != 0
        k = int(np.count_nonzero(out))
        if k:
            self.outside += k
            # run boundaries inside the chunk: starts where out rises, ends where it falls
            d = np.diff(np.concatenate([[False], out, [False]]).astype(np.int8))
            starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
            for j, (a, b) in enumerate(zip(starts, ends, strict=True)):
                if j == 0 and a == 0 and self._open and self.spans:  # continues the previous chunk's run
                    self.spans[-1][1] = int(t[b])
                    self.spans[-1][2] += int(b - a + 1)
                else:
                    self.spans.append([int(t[a]), int(t[b]), int(b - a + 1)])
        self._open = bool(out[-1])
        unc = (q & UNCALIBRATED_RANGE) != 0
        if unc.any():
            r = np.asarray(part["range"], np.float64)[unc]
            r = r[np.isfinite(r) & (np.abs(r) < 1e9)]
            vals, cnt = np.unique(r.astype(np.int64), return_counts=True)
            for v, c in zip(vals.tolist(), cnt.tolist(), strict=True):
                self.uncalibrated[int(v)] = self.uncalibrated.get(int(v), 0) + int(c)
        self.records += n

    def warnings(self, name: str, every: str = "the validity of every calibration") -> list[str]:
        """One line per fallback that happened (``name``: the input file; ``every``: what the records lie
        outside of, e.g. ``"every SPIN.json interval"``)."""
        lines = []
        if self.outside:
            shown = "; ".join(f"[{_iso(a)}, {_iso(b)}] ({c} record{'s' if c != 1 else ''})"
                              for a, b, c in self.spans[:MAX_SPANS])
            more = f" and {len(self.spans) - MAX_SPANS} more span(s)" if len(self.spans) > MAX_SPANS else ""
            lines.append(f"{self.outside} of {self.records} record(s) of {name} lie outside {every}: "
                         f"{shown}{more}; calibrated with the nearest calibration in time and flagged "
                         "OUTSIDE_VALIDITY")
        if self.uncalibrated:
            what = ", ".join(f"range {r}: {c}" for r, c in sorted(self.uncalibrated.items()))
            lines.append(f"{sum(self.uncalibrated.values())} record(s) of {name} are in a range no calibration "
                         f"calibrates ({what}): their field is NaN, flagged UNCALIBRATED_RANGE")
        return lines
