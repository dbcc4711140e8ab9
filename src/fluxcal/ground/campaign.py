"""Reading and checking a ground-calibration campaign (CONTRACT section 1).

A campaign is ``CAMPAIGN.toml`` (``instrument``, ``data``, ``[setups]``: name -> K, the 3x3
matrix of eq. (6) that maps coil-mirror-frame vectors into the sensor-mirror frame) and the
CSV it names, with columns ``setup, range, coil_axis, applied_nT, mx, my, mz`` (digits).
Every problem raises :class:`~fluxcal.errors.InputError` naming the file and the row or key.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fluxcal.errors import InputError
from fluxcal.geometry import is_rotation, is_signed_permutation
from fluxcal.io import Column, get_key, load_toml, read_csv, resolve_path
from fluxcal.profile import InstrumentProfile, load_profile

__all__ = ["AXIS_INDEX", "Campaign", "RangeData", "load_campaign", "make_campaign"]

AXIS_INDEX = {"x": 0, "y": 1, "z": 2}

#: The fewest distinct applied-field levels in one run (a slope needs 2; linearity needs 3).
MIN_LEVELS = 3


@dataclass(frozen=True)
class RangeData:
    """The samples of one range.

    Attributes
    ----------
    index : int
        Range number.
    setup : ndarray of int, shape (N,)
        Index into :attr:`Campaign.setup_names` of each sample.
    coil_axis : ndarray of int, shape (N,)
        0, 1, 2 for coil axis x, y, z.
    applied_nT : ndarray, shape (N,), nT
        Nominal field along the coil axis.
    digits : ndarray of int64, shape (N, 3)
        Readings ``mx, my, mz``.
    lines : ndarray of int, shape (N,)
        CSV line of each sample (1 = header), for messages.
    """

    index: int
    setup: np.ndarray
    coil_axis: np.ndarray
    applied_nT: np.ndarray
    digits: np.ndarray
    lines: np.ndarray


@dataclass(frozen=True)
class Campaign:
    """A checked ground campaign.

    Attributes
    ----------
    profile : InstrumentProfile
    setup_names : tuple of str
    ks : ndarray, shape (S, 3, 3)
        K of each setup (eq. 6), coil-mirror -> sensor-mirror frame.
    ranges : dict of int to RangeData
    source : str
        The campaign file (for messages).
    data_source : str
        The CSV file.
    """

    profile: InstrumentProfile
    setup_names: tuple[str, ...]
    ks: np.ndarray
    ranges: dict[int, RangeData]
    source: str = "<campaign>"
    data_source: str = "<data>"
    extra: dict = field(default_factory=dict, repr=False)


def _check_k(value: object, src: str, name: str) -> np.ndarray:
    where = f"key 'setups.{name}'"
    ok = (isinstance(value, list) and len(value) == 3
          and all(isinstance(r, list) and len(r) == 3 for r in value)
          and all(isinstance(x, (int, float)) and not isinstance(x, bool) for r in value for x in r))
    if not ok:
        raise InputError(src, where, "a 3x3 matrix [[..], [..], [..]] of numbers", repr(value))
    k = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(k)):
        raise InputError(src, where, "a 3x3 matrix of finite numbers", repr(value))
    if not (is_signed_permutation(k) or is_rotation(k, tol=1e-6)):
        det = np.linalg.det(k)
        raise InputError(src, where, "a signed permutation or a proper rotation matrix (KᵀK = I, det K = +1)",
                         f"{value!r} (det {det:+.3g})", "check the setup's matrix against eq. (6)")
    if np.linalg.det(k) < 0:
        raise InputError(src, where, "a proper rotation (det K = +1); a mirror image cannot be a setup",
                         f"{value!r} (det -1)", "check the signs of the matrix")
    return k


def make_campaign(profile: InstrumentProfile, setups: dict[str, np.ndarray], table: dict[str, np.ndarray],
                  source: str = "<campaign>", data_source: str = "<data>") -> Campaign:
    """Check the samples of a campaign and split them by range.

    Parameters
    ----------
    profile : InstrumentProfile
    setups : dict of str to ndarray (3, 3)
        K of each setup (already checked).
    table : dict of str to ndarray
        Columns ``setup`` (str), ``range`` (int), ``coil_axis`` (str), ``applied_nT``, ``mx``, ``my``,
        ``mz`` (int digits), as :func:`fluxcal.io.read_csv` returns them.

    Raises
    ------
    InputError
        Unknown setup or range, saturated readings, a run with too few field levels, or a setup
        that lacks a coil axis.
    """
    names = tuple(setups)
    n = len(table["setup"])
    lines = np.arange(n) + 2
    setup_idx = np.empty(n, dtype=int)
    lookup = {s: i for i, s in enumerate(names)}
    for r, s in enumerate(table["setup"]):
        s = str(s)
        if s not in lookup:
            raise InputError(data_source, f"line {r + 2}, column 'setup'",
                             f"a setup of {source} [setups] ({', '.join(names)})", repr(s),
                             "add the setup's K to [setups] or fix the row")
        setup_idx[r] = lookup[s]
    rng_col = np.asarray(table["range"], dtype=int)
    bad = np.flatnonzero(~np.isin(rng_col, list(profile.ranges)))
    if bad.size:
        r = int(bad[0])
        raise InputError(data_source, f"line {r + 2}, column 'range'",
                         f"a range of instrument {profile.name!r} ({', '.join(map(str, profile.ranges))})",
                         repr(int(rng_col[r])))
    axis = np.array([AXIS_INDEX[str(a)] for a in table["coil_axis"]], dtype=int)
    digits = np.stack([np.asarray(table[c], dtype=np.int64) for c in ("mx", "my", "mz")], axis=1)
    lo, hi = profile.digit_min, profile.digit_max
    sat = np.flatnonzero(np.any((digits <= lo) | (digits >= hi), axis=1))
    if sat.size:
        r = int(sat[0])
        col = ("mx", "my", "mz")[int(np.flatnonzero((digits[r] <= lo) | (digits[r] >= hi))[0])]
        raise InputError(data_source, f"line {r + 2}, column {col!r}",
                         f"an unsaturated reading strictly inside [{lo}, {hi}]",
                         f"{int(digits[r, ('mx', 'my', 'mz').index(col)])} ({sat.size} saturated row(s) in all)",
                         "lower the applied field for this range or drop the saturated samples")
    applied = np.asarray(table["applied_nT"], dtype=float)
    ranges: dict[int, RangeData] = {}
    for ri in sorted(set(rng_col.tolist())):
        sel = rng_col == ri
        for si, sname in enumerate(names):
            ssel = sel & (setup_idx == si)
            if not ssel.any():
                continue
            have = sorted(set(axis[ssel].tolist()))
            if have != [0, 1, 2]:
                found = ", ".join("xyz"[a] for a in have)
                raise InputError(data_source, f"setup {sname!r}, range {ri}",
                                 "runs along all three coil axes x, y, z", f"only {found}",
                                 "add the missing coil axis runs or drop the setup from this range")
            for a in range(3):
                asel = ssel & (axis == a)
                lev = np.unique(applied[asel])
                if lev.size < MIN_LEVELS:
                    raise InputError(data_source, f"setup {sname!r}, range {ri}, coil axis {'xyz'[a]!r}",
                                     f"at least {MIN_LEVELS} distinct applied_nT levels",
                                     f"{lev.size} ({', '.join(f'{v:g}' for v in lev)})",
                                     "apply the field levels of Table 2 (0, ±b1, ±b2, ...)")
        ranges[ri] = RangeData(index=ri, setup=setup_idx[sel], coil_axis=axis[sel], applied_nT=applied[sel],
                               digits=digits[sel], lines=lines[sel])
    return Campaign(profile=profile, setup_names=names, ks=np.stack([setups[s] for s in names]),
                    ranges=ranges, source=source, data_source=data_source)


def load_campaign(path: str | os.PathLike[str]) -> Campaign:
    """Read and check ``CAMPAIGN.toml`` and its CSV (CONTRACT section 1).

    Raises
    ------
    InputError
        Any malformed or inconsistent content, naming file and row or key.
    """
    src = str(path)
    doc = load_toml(path)
    inst = get_key(doc, "instrument", src, str)
    try:
        profile = load_profile(resolve_path(path, inst) if inst.endswith(".toml") else inst)
    except InputError as exc:
        if exc.source != "instrument":
            raise
        raise InputError(src, "key 'instrument'", exc.expected, exc.found, exc.fix) from None
    data = get_key(doc, "data", src, str)
    setups_tab = get_key(doc, "setups", src, dict)
    if not setups_tab:
        raise InputError(src, "table [setups]", "at least one setup name = K matrix", "an empty table")
    setups = {str(name): _check_k(v, src, str(name)) for name, v in setups_tab.items()}
    csv_path = resolve_path(path, data)
    if not Path(csv_path).is_file():
        raise InputError(src, "key 'data'", "the path of an existing CSV file (relative to the campaign file)",
                         repr(data))
    cols = [Column("setup", "str"), Column("range", "int"), Column("coil_axis", "str", choices=("x", "y", "z")),
            Column("applied_nT", "float", lo=-1e6, hi=1e6)]
    cols += [Column(c, "int", lo=profile.digit_min, hi=profile.digit_max) for c in ("mx", "my", "mz")]
    table = read_csv(csv_path, cols, min_rows=1)
    for c in ("mx", "my", "mz"):  # a dead or stuck sensor: nothing to fit (the solver would fail numerically)
        v = table.get(c)
        if v is not None and v.size > 1 and bool(np.all(v == v[0])):
            raise InputError(str(csv_path), f"column {c!r}", "readings that vary with the applied field",
                             f"the same value {v[0]!r} in all {v.size} rows", "check the sensor and the data file")
    return make_campaign(profile, setups, table, source=src, data_source=str(csv_path))
