"""Pure kernels of the internal Schmidt quasi-normalized expansion of eq. (7).

The potential of eq. (7) of the seed paper,

.. math::

    V(r, θ, φ) = a \\sum_{n=1}^{N} \\sum_{m=0}^{n} (g_n^m \\cos mφ + h_n^m \\sin mφ)
                 (a/r)^{n+1} P_n^m(\\cos θ),

with :math:`P_n^m` Schmidt quasi-normalized (no Condon-Shortley phase), θ from +z and φ
from +x toward +y, and the field :math:`B = -∇V`.  Units: g, h in nT, a and points in
metres, V in nT·m, B in nT, the gradient in nT/m.

Method (analytic, no finite differences, regular on the z axis)
--------------------------------------------------------------
Everything is written in Cartesian *irregular solid harmonics* normalised as

.. math::

    R_n^m(\\mathbf ρ) = \\frac{(∂_x + i∂_y)^m ∂_z^{n-m} (1/ρ)}{\\sqrt{(n-m)!\\,(n+m)!}},
    \\qquad \\mathbf ρ = \\mathbf r / a ,

for which :math:`P_n^m(\\cos θ) e^{imφ} / ρ^{n+1} = (-1)^n ε_m R_n^m` (ε_0 = 1, ε_m = √2),
so that :math:`V = a\\,\\mathrm{Re}\\sum c_n^m R_n^m` with
:math:`c_n^m = (-1)^n ε_m (g_n^m - i h_n^m)`.  Derivatives of degree-n harmonics are
degree-(n+1) ones (Hobson):

* :math:`∂_z R_n^m = \\sqrt{(n+1-m)(n+1+m)}\\,R_{n+1}^m`
* :math:`(∂_x + i∂_y) R_n^m = \\sqrt{(n+m+1)(n+m+2)}\\,R_{n+1}^{m+1}`
* :math:`(∂_x - i∂_y) R_n^m = -\\sqrt{(n-m+1)(n-m+2)}\\,R_{n+1}^{m-1}` (m ≥ 1), and the
  complex conjugate of the second rule for m = 0 (R_n^0 is real).

A derivative of ``Re Σ c R`` is therefore again ``Re Σ c' R`` with coefficients one degree
higher (:func:`derivative_coefficients`): the field needs the harmonics to degree N + 1, the
gradient tensor to degree N + 2.  The harmonics follow from the recurrences

* :math:`R_0^0 = 1/ρ`, :math:`R_m^m = -\\sqrt{(2m-1)/(2m)}\\,(x+iy)\\,R_{m-1}^{m-1}/ρ^2`
* :math:`R_{n+1}^m = -[(2n+1) z R_n^m / \\sqrt{(n+1)^2-m^2}
  + \\sqrt{(n^2-m^2)/((n+1)^2-m^2)}\\,R_{n-1}^m] / ρ^2`

which are stable to high degree.  This module is the readable NumPy reference
(vectorized over points, chunked); :mod:`fluxcal.coils._fast` runs the same recurrence
fused per point with numba.

Coefficient vectors are packed as ``k = n (n + 1) / 2 + m`` (0 ≤ m ≤ n ≤ L); the fitting
parameters are ordered g_1^0, g_1^1, h_1^1, g_2^0, g_2^1, h_2^1, g_2^2, h_2^2, ...
(:func:`parameter_index`).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from fluxcal.errors import FluxcalError, InputError

__all__ = [
    "derivative_coefficients",
    "design_matrix",
    "field",
    "field_and_gradient",
    "packed_coefficients",
    "parameter_index",
    "parameter_names",
    "potential",
    "solid_harmonics",
]

#: Points per chunk in the NumPy reference (keeps the harmonic table in cache-ish memory).
CHUNK = 8192


def ntri(L: int) -> int:
    """Number of packed (n, m) pairs with 0 ≤ m ≤ n ≤ L."""
    return (L + 1) * (L + 2) // 2


def packed_coefficients(degrees: np.ndarray, orders: np.ndarray, g: np.ndarray, h: np.ndarray,
                        ) -> tuple[np.ndarray, int]:
    """Complex packed coefficients ``c`` of ``V / a = Re Σ c_k R_k``.

    Parameters
    ----------
    degrees, orders : array_like of int, shape (K,)
        n ≥ 1 and 0 ≤ m ≤ n of each coefficient (any order, no duplicates).
    g, h : array_like of float, shape (K,), nT
        Gauss coefficients; h is ignored where m = 0.

    Returns
    -------
    c : ndarray of complex, shape (ntri(N),)
        ``(-1)^n ε_m (g - i h)`` at ``k = n(n+1)/2 + m``.
    N : int
        The largest degree.
    """
    n = np.asarray(degrees, dtype=np.int64).ravel()
    m = np.asarray(orders, dtype=np.int64).ravel()
    gg = np.asarray(g, dtype=float).ravel()
    hh = np.asarray(h, dtype=float).ravel()
    if not (n.shape == m.shape == gg.shape == hh.shape):
        raise FluxcalError(f"degrees, orders, g and h must have one shape; got {n.shape}, {m.shape}, "
                           f"{gg.shape}, {hh.shape}")
    if n.size and (np.any(n < 1) or np.any(m < 0) or np.any(m > n)):
        i = int(np.flatnonzero((n < 1) | (m < 0) | (m > n))[0])
        raise FluxcalError(f"coefficient {i}: expected n >= 1 and 0 <= m <= n, found (n, m) = ({n[i]}, {m[i]})")
    N = int(n.max()) if n.size else 1
    c = np.zeros(ntri(N), dtype=complex)
    eps = np.where(m == 0, 1.0, np.sqrt(2.0))
    sign = np.where(n % 2 == 0, 1.0, -1.0)
    k = n * (n + 1) // 2 + m
    np.add.at(c, k, sign * eps * (gg - 1j * np.where(m == 0, 0.0, hh)))
    return c, N


@lru_cache(maxsize=64)
def _derivative_tables(L: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = np.concatenate([np.full(i + 1, i) for i in range(L + 1)]).astype(float)
    m = np.concatenate([np.arange(i + 1) for i in range(L + 1)]).astype(float)
    alpha = np.sqrt((n + 1 - m) * (n + 1 + m))
    beta = np.sqrt((n + m + 1) * (n + m + 2))
    gamma = np.sqrt((n - m + 1) * (n - m + 2))
    return alpha, beta, gamma


def derivative_coefficients(c: np.ndarray, L: int, axis: int) -> np.ndarray:
    """Coefficients of ``∂/∂ρ_axis Re Σ c R`` (one degree higher).

    Parameters
    ----------
    c : ndarray of complex, shape (ntri(L),) or (ntri(L), P)
        Packed coefficients up to degree L (extra trailing axis: several at once).
    L : int
        Degree of ``c``.
    axis : {0, 1, 2}
        x, y or z (dimensionless ρ = r / a).

    Returns
    -------
    ndarray of complex, shape (ntri(L + 1), ...)
        Packed coefficients up to degree L + 1; m = 0 entries are real.
    """
    c = np.asarray(c, dtype=complex)
    alpha, beta, gamma = _derivative_tables(L)
    out = np.zeros((ntri(L + 1), *c.shape[1:]), dtype=complex)
    ext = (slice(None),) + (None,) * (c.ndim - 1)
    idx = np.arange(ntri(L))
    n = np.concatenate([np.full(i + 1, i) for i in range(L + 1)])
    m = idx - n * (n + 1) // 2
    base = (n + 1) * (n + 2) // 2  # start of degree n + 1
    cc = c.copy()
    cc[m == 0] = cc[m == 0].real
    if axis == 2:
        np.add.at(out, base + m, alpha[ext] * cc)
        return _real_m0(out, L + 1)
    up = base + m + 1
    pos = m >= 1
    if axis == 0:
        w_up = np.where(m == 0, beta, beta / 2)
        np.add.at(out, up, w_up[ext] * cc)
        np.add.at(out, (base + m - 1)[pos], (-gamma[pos] / 2)[ext] * cc[pos])
    elif axis == 1:
        w_up = np.where(m == 0, -1j * beta, -0.5j * beta)
        np.add.at(out, up, w_up[ext] * cc)
        np.add.at(out, (base + m - 1)[pos], (-0.5j * gamma[pos])[ext] * cc[pos])
    else:
        raise ValueError(f"axis must be 0, 1 or 2, got {axis!r}")
    return _real_m0(out, L + 1)


def _real_m0(c: np.ndarray, L: int) -> np.ndarray:
    k0 = np.array([n * (n + 1) // 2 for n in range(L + 1)])
    c[k0] = c[k0].real
    return c


def solid_harmonics(rho: np.ndarray, L: int) -> np.ndarray:
    """The irregular solid harmonics R_n^m at dimensionless points ``rho``.

    Parameters
    ----------
    rho : ndarray, shape (P, 3)
        Points divided by the reference radius; none at the origin.
    L : int
        Largest degree.

    Returns
    -------
    ndarray of complex, shape (P, ntri(L))
    """
    x, y, z = rho[:, 0], rho[:, 1], rho[:, 2]
    u = 1.0 / (x * x + y * y + z * z)
    w = x + 1j * y
    R = np.zeros((rho.shape[0], ntri(L)), dtype=complex)
    sect = np.sqrt(u)
    for m in range(L + 1):
        if m > 0:
            sect = -np.sqrt((2 * m - 1) / (2 * m)) * w * u * sect
        R[:, m * (m + 1) // 2 + m] = sect
        prev, cur = 0.0, sect
        for n in range(m, L):
            a_nm = (2 * n + 1) / np.sqrt((n + 1) ** 2 - m * m)
            b_nm = np.sqrt((n * n - m * m) / ((n + 1) ** 2 - m * m))
            nxt = -u * (a_nm * z * cur + b_nm * prev)
            R[:, (n + 1) * (n + 2) // 2 + m] = nxt
            prev, cur = cur, nxt
    return R


def _check_points(points: np.ndarray, source: str = "points") -> tuple[np.ndarray, tuple[int, ...]]:
    p = np.asarray(points, dtype=float)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise InputError(source, None, "an array of shape (..., 3) in metres", f"shape {p.shape}")
    shape = p.shape[:-1]
    flat = p.reshape(-1, 3)
    if not np.all(np.isfinite(flat)):
        i = int(np.flatnonzero(~np.all(np.isfinite(flat), axis=1))[0])
        raise InputError(source, f"point {i}", "finite coordinates", f"{flat[i].tolist()}")
    r2 = np.einsum("ij,ij->i", flat, flat)
    if np.any(r2 == 0.0):
        i = int(np.flatnonzero(r2 == 0.0)[0])
        raise InputError(source, f"point {i}", "a point away from the coil centre (r > 0); the internal "
                         "expansion of eq. (7) is singular at the origin", f"{flat[i].tolist()}")
    return flat, shape


def _functionals(c: np.ndarray, N: int, what: str) -> tuple[np.ndarray, int]:
    """Stack the packed coefficients of V/a, -∂_j (V/a) and -∂_j∂_i (V/a), padded to one degree.

    Returns coefficients of shape (F, ntri(L)) and L, where the rows are
    ``what == "potential"``: [V/a]; ``"field"``: [Bx, By, Bz];
    ``"both"``: [Bx, By, Bz, Gxx, Gxy, Gxz, Gyy, Gyz] (each ∂ in units of ρ).
    """
    if what == "potential":
        return c[None, :], N
    d = [-derivative_coefficients(c, N, j) for j in range(3)]
    if what == "field":
        return np.stack(d), N + 1
    L = N + 2
    pad = [np.concatenate([x, np.zeros(ntri(L) - x.size, dtype=complex)]) for x in d]
    dd = {}
    for i in range(3):
        for j in range(i, 3):
            dd[i, j] = derivative_coefficients(d[i], N + 1, j)
    rows = [*pad, dd[0, 0], dd[0, 1], dd[0, 2], dd[1, 1], dd[1, 2]]
    return np.stack(rows), L


def _evaluate_numpy(coef: np.ndarray, L: int, rho: np.ndarray) -> np.ndarray:
    out = np.empty((rho.shape[0], coef.shape[0]))
    for s in range(0, rho.shape[0], CHUNK):
        R = solid_harmonics(rho[s:s + CHUNK], L)
        out[s:s + CHUNK] = (R @ coef.T).real
    return out


def _assemble(vals: np.ndarray, radius: float, what: str) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    if what == "potential":
        return vals[:, 0] * radius
    B = vals[:, :3]
    if what == "field":
        return B
    gxx, gxy, gxz, gyy, gyz = (vals[:, 3 + i] / radius for i in range(5))
    G = np.empty((vals.shape[0], 3, 3))
    G[:, 0, 0], G[:, 0, 1], G[:, 0, 2] = gxx, gxy, gxz
    G[:, 1, 0], G[:, 1, 1], G[:, 1, 2] = gxy, gyy, gyz
    G[:, 2, 0], G[:, 2, 1], G[:, 2, 2] = gxz, gyz, -(gxx + gyy)
    return B, G


METHODS = ("fast", "numpy")


def _synth(what: str, points, degrees, orders, g, h, radius: float, scale: float = 1.0,
           method: str = "fast"):
    radius = _check_radius(radius)
    c, N = packed_coefficients(degrees, orders, g, h)
    coef, L = _functionals(c, N, what)
    return _synth_prepared(what, points, coef, L, radius, scale, method)


def _synth_prepared(what: str, points, coef: np.ndarray, L: int, radius: float, scale: float = 1.0,
                    method: str = "fast"):
    """Evaluate prepared functionals (from :func:`_functionals`) at ``points``, times ``scale``."""
    if scale != 1.0:
        coef = coef * scale
    p = np.asarray(points, dtype=float)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise InputError("points", None, "an array of shape (..., 3) in metres", f"shape {p.shape}")
    shape = p.shape[:-1]
    if method == "fast":
        from fluxcal.coils._fast import evaluate

        flat = p.reshape(-1, 3)
        bad, res = evaluate(coef, L, flat, radius, what)
        if bad >= 0:
            _check_points(flat)  # raises the descriptive error
    elif method == "numpy":
        flat, shape = _check_points(p)
        res = _assemble(_evaluate_numpy(coef, L, flat / radius), radius, what)
    else:
        raise FluxcalError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if what == "potential":
        return res.reshape(shape)
    if what == "field":
        return res.reshape(*shape, 3)
    return res[0].reshape(*shape, 3), res[1].reshape(*shape, 3, 3)


def _check_radius(radius: float) -> float:
    r = float(radius)
    if not (np.isfinite(r) and r > 0):
        raise FluxcalError(f"reference radius must be a positive number of metres, got {radius!r}")
    return r


def potential(points: np.ndarray, degrees: np.ndarray, orders: np.ndarray, g: np.ndarray, h: np.ndarray,
              radius: float, method: str = "fast") -> np.ndarray:
    """Potential V of eq. (7).

    Parameters
    ----------
    points : ndarray, shape (..., 3), m
        Cartesian coil coordinates, none at the origin.
    degrees, orders : ndarray of int, shape (K,)
    g, h : ndarray, shape (K,), nT
    radius : float, m
        The reference radius a.
    method : {"fast", "numpy"}
        The fused numba kernel (default) or the NumPy reference; they agree to rounding.

    Returns
    -------
    ndarray, shape (...), nT·m
    """
    return _synth("potential", points, degrees, orders, g, h, radius, method=method)


def field(points: np.ndarray, degrees: np.ndarray, orders: np.ndarray, g: np.ndarray, h: np.ndarray,
          radius: float, method: str = "fast") -> np.ndarray:
    """Field B = −∇V of eq. (7); parameters as :func:`potential`.

    Returns
    -------
    ndarray, shape (..., 3), nT
        Cartesian (Bx, By, Bz) in the coil frame.
    """
    return _synth("field", points, degrees, orders, g, h, radius, method=method)


def field_and_gradient(points: np.ndarray, degrees: np.ndarray, orders: np.ndarray, g: np.ndarray,
                       h: np.ndarray, radius: float, method: str = "fast") -> tuple[np.ndarray, np.ndarray]:
    """Field and its full gradient tensor; parameters as :func:`potential`.

    Returns
    -------
    B : ndarray, shape (..., 3), nT
    G : ndarray, shape (..., 3, 3), nT/m
        ``G[..., i, j] = ∂B_i/∂x_j``; symmetric and traceless (curl- and divergence-free).
    """
    return _synth("both", points, degrees, orders, g, h, radius, method=method)


def parameter_index(degree: int) -> list[tuple[str, int, int]]:
    """The fitting parameters up to ``degree``: ``[("g", 1, 0), ("g", 1, 1), ("h", 1, 1), ...]``."""
    out: list[tuple[str, int, int]] = []
    for n in range(1, degree + 1):
        for m in range(n + 1):
            out.append(("g", n, m))
            if m > 0:
                out.append(("h", n, m))
    return out


def parameter_names(degree: int) -> list[str]:
    """Names such as ``g_1_0``, ``h_1_1`` in :func:`parameter_index` order."""
    return [f"{k}_{n}_{m}" for k, n, m in parameter_index(degree)]


def design_matrix(points: np.ndarray, degree: int, radius: float) -> np.ndarray:
    """Design matrix of the field with respect to the Gauss coefficients (eq. 10, Ã(r, N)).

    Parameters
    ----------
    points : ndarray, shape (P, 3), m
    degree : int
        Truncation degree N ≥ 1.
    radius : float, m

    Returns
    -------
    ndarray, shape (P, 3, K), nT per nT
        ``B[p, i] = Σ_k A[p, i, k] q_k`` with q in :func:`parameter_index` order,
        ``K = degree (degree + 2)``.
    """
    if int(degree) != degree or degree < 1:
        raise FluxcalError(f"degree must be an integer >= 1, got {degree!r}")
    degree = int(degree)
    flat, _ = _check_points(points)
    radius = _check_radius(radius)
    params = parameter_index(degree)
    K = len(params)
    cols = np.zeros((ntri(degree), K), dtype=complex)
    for j, (kind, n, m) in enumerate(params):
        eps = 1.0 if m == 0 else np.sqrt(2.0)
        cols[n * (n + 1) // 2 + m, j] = (-1) ** n * eps * (1.0 if kind == "g" else -1j)
    d = [-derivative_coefficients(cols, degree, i) for i in range(3)]  # each (ntri(N+1), K)
    A = np.empty((flat.shape[0], 3, K))
    rho = flat / radius
    for s in range(0, flat.shape[0], CHUNK):
        R = solid_harmonics(rho[s:s + CHUNK], degree + 1)
        for i in range(3):
            A[s:s + CHUNK, i, :] = (R @ d[i]).real
    return A
