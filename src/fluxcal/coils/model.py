"""The :class:`CoilModel`: Gauss coefficients of a calibration coil and their file format.

File format (CONTRACT.md section 3)::

    reference_radius_m = 2.1
    current_A = 2.0              # the current the coefficients refer to
    coefficients = [[n, m, g_nm, h_nm], ...]     # nT; h is 0 for m = 0
    coefficients_sigma = [[n, m, sigma_g, sigma_h], ...]   # optional, one standard deviation

plus optional ``name`` and ``max_current_A``.  Fields scale linearly with the current:
a model evaluated at current I gives ``(I / current_A)`` times the field of its coefficients.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.coils import sh
from fluxcal.errors import FluxcalError, InputError
from fluxcal.io.atomic import write_text
from fluxcal.io.tomlio import get_key, load_toml

__all__ = ["CoilModel", "builtin_coil_models", "load_coil_model"]


def builtin_coil_models() -> list[str]:
    """Names of the coil models shipped with fluxcal (``selene-samc-a``, ``selene-samc-b``)."""
    files = resources.files("fluxcal.data.coils")
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


@dataclass(frozen=True, eq=False)
class CoilModel:
    """Spherical-harmonic model of a coil's field (eq. 7), in Cartesian coil coordinates.

    Attributes
    ----------
    name : str
        A label (built-in name or file stem).
    reference_radius_m : float
        The reference radius a of eq. (7), m.
    current_A : float
        The current the coefficients refer to, A.
    degrees, orders : ndarray of int, shape (K,)
        n ≥ 1 and 0 ≤ m ≤ n of each coefficient (unique pairs).
    g, h : ndarray of float, shape (K,), nT
        Schmidt quasi-normalized Gauss coefficients; h = 0 where m = 0.
    g_sigma, h_sigma : ndarray, shape (K,), nT, or None
        One-standard-deviation uncertainties, when known (e.g. from :func:`fit_coil_model`).
    max_current_A : float or None
        The largest current the coil is run at, A (2.6 A for SAM-C in flight).
    covariance : ndarray, shape (P, P), nT², or None
        Full covariance of the fitted parameters in :attr:`parameter_names` order.
    source : str
        Where the model came from.

    Notes
    -----
    Points are Cartesian coil coordinates in metres (θ from +z, φ from +x toward +y);
    B = −∇V in nT; ``G[..., i, j] = ∂B_i/∂x_j`` in nT/m.  ``current=None`` means
    :attr:`current_A`; fields scale with ``current / current_A``.

    Examples
    --------
    >>> m = CoilModel.builtin("selene-samc-a")
    >>> m.field([11.724, 0.0, 0.0]).round(2).tolist()
    [-1.77, 0.0, -1.27]
    """

    name: str
    reference_radius_m: float
    current_A: float
    degrees: np.ndarray
    orders: np.ndarray
    g: np.ndarray
    h: np.ndarray
    g_sigma: np.ndarray | None = None
    h_sigma: np.ndarray | None = None
    max_current_A: float | None = None
    covariance: np.ndarray | None = field(default=None, repr=False)
    source: str = ""

    def __post_init__(self) -> None:
        n = np.asarray(self.degrees, dtype=np.int64).ravel()
        m = np.asarray(self.orders, dtype=np.int64).ravel()
        g = np.asarray(self.g, dtype=float).ravel()
        h = np.asarray(self.h, dtype=float).ravel()
        if not (n.shape == m.shape == g.shape == h.shape):
            raise FluxcalError(f"CoilModel {self.name!r}: degrees, orders, g and h must have one length")
        if n.size == 0:
            raise FluxcalError(f"CoilModel {self.name!r}: expected at least one coefficient, found none")
        bad = (n < 1) | (m < 0) | (m > n)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise FluxcalError(f"CoilModel {self.name!r}: expected n >= 1 and 0 <= m <= n, "
                               f"found (n, m) = ({n[i]}, {m[i]})")
        keys = n * (n + 1) // 2 + m
        if np.unique(keys).size != keys.size:
            raise FluxcalError(f"CoilModel {self.name!r}: each (n, m) may appear once")
        if not (np.all(np.isfinite(g)) and np.all(np.isfinite(h))):
            raise FluxcalError(f"CoilModel {self.name!r}: coefficients must be finite")
        h = np.where(m == 0, 0.0, h)
        for attr, val in (("reference_radius_m", self.reference_radius_m), ("current_A", self.current_A)):
            if not (_is_number(val) and math.isfinite(val) and val != 0) or (attr == "reference_radius_m" and val <= 0):
                raise FluxcalError(f"CoilModel {self.name!r}: {attr} must be a finite "
                                   f"{'positive' if attr == 'reference_radius_m' else 'non-zero'} number, "
                                   f"found {val!r}")
        object.__setattr__(self, "reference_radius_m", float(self.reference_radius_m))
        object.__setattr__(self, "current_A", float(self.current_A))
        for attr, arr in (("degrees", n), ("orders", m), ("g", g), ("h", h)):
            arr.setflags(write=False)
            object.__setattr__(self, attr, arr)
        for attr in ("g_sigma", "h_sigma"):
            v = getattr(self, attr)
            if v is not None:
                a = np.asarray(v, dtype=float).ravel().copy()
                if a.shape != n.shape:
                    raise FluxcalError(f"CoilModel {self.name!r}: {attr} must have one value per coefficient")
                a.setflags(write=False)
                object.__setattr__(self, attr, a)
        if self.covariance is not None:
            c = np.array(self.covariance, dtype=float)
            c.setflags(write=False)
            object.__setattr__(self, "covariance", c)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_toml(cls, path: str | os.PathLike[str], name: str | None = None) -> CoilModel:
        """Read a model file (CONTRACT.md section 3).

        Raises
        ------
        InputError
            Missing file or key, a row that is not ``[n, m, g, h]``, m > n, n < 1, a
            non-numeric or non-finite coefficient, a duplicated (n, m), h ≠ 0 for m = 0, or
            sigma rows that do not match the coefficients.
        """
        p = Path(path)
        data = load_toml(p)
        return cls._from_table(data, str(p), name or str(data.get("name", p.stem)))

    @classmethod
    def _from_table(cls, data: dict[str, Any], src: str, name: str) -> CoilModel:
        a = get_key(data, "reference_radius_m", src, float)
        if not (math.isfinite(a) and a > 0):
            raise InputError(src, "key 'reference_radius_m'", "a positive radius in metres", repr(a))
        cur = get_key(data, "current_A", src, float)
        if not (math.isfinite(cur) and cur != 0):
            raise InputError(src, "key 'current_A'", "a non-zero current in amperes", repr(cur))
        maxc = get_key(data, "max_current_A", src, float, default=None)
        if maxc is not None and not (math.isfinite(maxc) and maxc > 0):
            raise InputError(src, "key 'max_current_A'", "a positive current in amperes", repr(maxc))
        rows = _read_rows(data, "coefficients", src, sigma=False)
        if not rows:
            raise InputError(src, "key 'coefficients'", "at least one [n, m, g, h] row", "an empty list")
        gs = hs = None
        if "coefficients_sigma" in data:
            srows = _read_rows(data, "coefficients_sigma", src, sigma=True)
            have = {(r[0], r[1]): r for r in srows}
            want = [(r[0], r[1]) for r in rows]
            missing = [k for k in want if k not in have]
            extra = [k for k in have if k not in set(want)]
            if missing or extra:
                k = (missing or extra)[0]
                raise InputError(src, "key 'coefficients_sigma'", "one row for each (n, m) in 'coefficients'",
                                 f"(n, m) = {k} {'missing' if missing else 'without a coefficient'}")
            gs = [have[k][2] for k in want]
            hs = [have[k][3] for k in want]
        arr = np.array(rows, dtype=float)
        return cls(name=name, reference_radius_m=float(a), current_A=float(cur),
                   degrees=arr[:, 0].astype(int), orders=arr[:, 1].astype(int), g=arr[:, 2], h=arr[:, 3],
                   g_sigma=None if gs is None else np.array(gs), h_sigma=None if hs is None else np.array(hs),
                   max_current_A=None if maxc is None else float(maxc), source=src)

    @classmethod
    def builtin(cls, name: str) -> CoilModel:
        """A model shipped with fluxcal: ``selene-samc-a`` or ``selene-samc-b`` (Table 9)."""
        names = builtin_coil_models()
        if name not in names:
            raise InputError("coil model", None, f"a built-in model ({', '.join(names)}) or a path to a model "
                             "TOML file", repr(name))
        res = resources.files("fluxcal.data.coils").joinpath(f"{name}.toml")
        with resources.as_file(res) as p:
            data = load_toml(p)
            return cls._from_table(data, name, name)

    def to_toml(self, path: str | os.PathLike[str]) -> None:
        """Write the model file atomically (with ``coefficients_sigma`` when sigmas are known)."""
        write_text(path, self.to_toml_string())

    def to_toml_string(self) -> str:
        """The model file as text."""
        lines = [f"name = {_toml_str(self.name)}", f"reference_radius_m = {_num(self.reference_radius_m)}",
                 f"current_A = {_num(self.current_A)}"]
        if self.max_current_A is not None:
            lines.append(f"max_current_A = {_num(self.max_current_A)}")
        order = np.lexsort((self.orders, self.degrees))
        lines.append("coefficients = [")
        for i in order:
            lines.append(f"  [{self.degrees[i]}, {self.orders[i]}, {_num(self.g[i])}, {_num(self.h[i])}],")
        lines.append("]")
        if self.g_sigma is not None and self.h_sigma is not None:
            lines.append("coefficients_sigma = [")
            for i in order:
                lines.append(f"  [{self.degrees[i]}, {self.orders[i]}, {_num(self.g_sigma[i])}, "
                             f"{_num(self.h_sigma[i])}],")
            lines.append("]")
        return "\n".join(lines) + "\n"

    # ------------------------------------------------------------------ properties
    @property
    def degree(self) -> int:
        """The truncation degree N (largest n)."""
        return int(self.degrees.max())

    @property
    def parameter_names(self) -> list[str]:
        """``g_1_0, g_1_1, h_1_1, ...`` up to :attr:`degree` (the order of :attr:`covariance`)."""
        return sh.parameter_names(self.degree)

    def parameters(self) -> np.ndarray:
        """The coefficients as a vector in :attr:`parameter_names` order (absent ones are 0), nT."""
        lut = {(int(n), int(m)): (gv, hv) for n, m, gv, hv in zip(self.degrees, self.orders, self.g, self.h)}
        return np.array([lut.get((n, m), (0.0, 0.0))[0 if k == "g" else 1] for k, n, m in
                         sh.parameter_index(self.degree)])

    def coefficient(self, kind: str, n: int, m: int) -> float:
        """One coefficient, e.g. ``model.coefficient("g", 1, 0)`` (0 where absent), nT."""
        sel = np.flatnonzero((self.degrees == n) & (self.orders == m))
        if not sel.size:
            return 0.0
        return float((self.g if kind == "g" else self.h)[sel[0]])

    def rows(self) -> list[list[float]]:
        """``[[n, m, g, h], ...]`` sorted by n then m."""
        order = np.lexsort((self.orders, self.degrees))
        return [[int(self.degrees[i]), int(self.orders[i]), float(self.g[i]), float(self.h[i])] for i in order]

    def truncated(self, degree: int) -> CoilModel:
        """A copy keeping degrees n ≤ ``degree``."""
        keep = self.degrees <= degree
        if not np.any(keep):
            raise FluxcalError(f"truncation degree must be >= 1, got {degree!r}")

        def pick(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[keep]

        return replace(self, degrees=self.degrees[keep], orders=self.orders[keep], g=self.g[keep],
                       h=self.h[keep], g_sigma=pick(self.g_sigma), h_sigma=pick(self.h_sigma), covariance=None)

    def rotated_z(self, angle_rad: float) -> CoilModel:
        """The model of this coil turned by ``angle_rad`` about +z (counter-clockwise seen from +z).

        ``V_rot(r, θ, φ) = V(r, θ, φ − angle)``, i.e. for the fields
        ``B_rot(p) = Rz(angle) B(Rz(angle)ᵀ p)`` (the turntable of Fig. 7).  Sigmas are dropped.
        """
        ma = self.orders * float(angle_rad)
        c, s = np.cos(ma), np.sin(ma)
        g = self.g * c - self.h * s
        h = self.g * s + self.h * c
        return replace(self, g=g, h=np.where(self.orders == 0, 0.0, h), g_sigma=None, h_sigma=None,
                       covariance=None)

    # ------------------------------------------------------------------ evaluation
    def _scale(self, current: float | None) -> float:
        if current is None:
            return 1.0
        c = float(current)
        if not math.isfinite(c):
            raise InputError("current", None, "a finite current in amperes", repr(current))
        return c / self.current_A

    def _eval(self, what: str, points: Any, current: float | None, method: str) -> Any:
        cache = self.__dict__.setdefault("_functionals", {})
        if what not in cache:
            c, N = sh.packed_coefficients(self.degrees, self.orders, self.g, self.h)
            cache[what] = sh._functionals(c, N, what)
        coef, L = cache[what]
        return sh._synth_prepared(what, points, coef, L, self.reference_radius_m, scale=self._scale(current),
                                  method=method)

    def potential(self, points: Any, current: float | None = None, method: str = "fast") -> np.ndarray:
        """Potential V of eq. (7).

        Parameters
        ----------
        points : array_like, shape (..., 3), m
            Cartesian coil coordinates; none at the origin.
        current : float, optional, A
            Coil current (default :attr:`current_A`).
        method : {"fast", "numpy"}

        Returns
        -------
        ndarray, shape (...), nT·m
        """
        return self._eval("potential", points, current, method)

    def field(self, points: Any, current: float | None = None, method: str = "fast") -> np.ndarray:
        """Field B = −∇V at ``points`` (shape (..., 3), m): shape (..., 3), nT."""
        return self._eval("field", points, current, method)

    def field_and_gradient(self, points: Any, current: float | None = None, method: str = "fast",
                           ) -> tuple[np.ndarray, np.ndarray]:
        """Field (..., 3) nT and gradient tensor (..., 3, 3) nT/m, ``G[..., i, j] = ∂B_i/∂x_j``."""
        return self._eval("both", points, current, method)

    def gradient(self, points: Any, current: float | None = None) -> np.ndarray:
        """Gradient tensor only, shape (..., 3, 3), nT/m (eq. 14's Q_xyz at one point)."""
        return self.field_and_gradient(points, current)[1]


def _read_rows(data: dict[str, Any], key: str, src: str, sigma: bool) -> list[tuple[int, int, float, float]]:
    rows = get_key(data, key, src, list)
    out: list[tuple[int, int, float, float]] = []
    seen: set[tuple[int, int]] = set()
    for i, r in enumerate(rows):
        where = f"key {key!r}, row {i + 1}"
        if not isinstance(r, list) or len(r) != 4:
            raise InputError(src, where, "a row [n, m, sigma_g, sigma_h]" if sigma else "a row [n, m, g, h]",
                             repr(r))
        n, m, g, h = r
        for label, v in (("n", n), ("m", m)):
            if not (_is_number(v) and float(v).is_integer()):
                raise InputError(src, where, f"an integer {label}", repr(v))
        n, m = int(n), int(m)
        if n < 1:
            raise InputError(src, where, "a degree n >= 1", f"n = {n}")
        if not 0 <= m <= n:
            raise InputError(src, where, f"an order 0 <= m <= n = {n}", f"m = {m}")
        for label, v in (("sigma_g" if sigma else "g", g), ("sigma_h" if sigma else "h", h)):
            if not _is_number(v):
                raise InputError(src, where, f"a number for {label} (nT)", repr(v))
            if not math.isfinite(v):
                raise InputError(src, where, f"a finite number for {label} (nT)", repr(v))
            if sigma and v < 0:
                raise InputError(src, where, f"a non-negative {label}", repr(v))
        if m == 0 and h != 0 and not sigma:
            raise InputError(src, where, "h = 0 for m = 0 (there is no sin(0·φ) term)", repr(h))
        if (n, m) in seen:
            raise InputError(src, where, "each (n, m) once", f"(n, m) = ({n}, {m}) again")
        seen.add((n, m))
        out.append((n, m, float(g), float(h)))
    return out


def _num(v: float) -> str:
    f = float(v)
    if not math.isfinite(f):
        return "nan" if math.isnan(f) else ("inf" if f > 0 else "-inf")
    return repr(f)


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def load_coil_model(name_or_path: str | os.PathLike[str] | CoilModel) -> CoilModel:
    """A built-in model by name, or a model file by path (a :class:`CoilModel` passes through)."""
    if isinstance(name_or_path, CoilModel):
        return name_or_path
    s = str(name_or_path)
    if s in builtin_coil_models():
        return CoilModel.builtin(s)
    p = Path(s)
    if p.suffix.lower() != ".toml" and not p.exists():
        raise InputError("coil model", None, f"a built-in model ({', '.join(builtin_coil_models())}) or a "
                         "path to a model TOML file", repr(s))
    return CoilModel.from_toml(p)
