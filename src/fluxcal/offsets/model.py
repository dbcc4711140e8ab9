"""The shield (flip) experiment as a linear model: orientations, design, identifiability, blocks.

Observation model (eq. 2 of the seed paper with the shield's residual field as the only field)::

    A ⊙ M_i = Cε O_{o(i)} b_res + b_off + s ⊙ (T_i − T_ref) + noise

* ``M_i`` — axis readings (digits) of sample ``i``; ``A`` — sensitivities (nT/digit);
  ``A ⊙ M`` is the *axis-reading* (sensor) frame, in nT.
* ``O_o`` — orientation matrix of orientation ``o``: maps **shield-frame** vectors into the
  **sensor-mirror** frame (orthogonal, proper rotation).
* ``Cε`` — eq. (3): rows are the sensor axes in the sensor-mirror frame.  The readings are
  **not** corrected by ``Cε⁻¹``: Cε enters the design of the residual-field term instead, so
  that the offset ``b_off`` stays in the sensor (axis-reading) frame, exactly the quantity the
  telemetry chain ``B_mirror = Cε⁻¹ (A M − B_offset)`` subtracts.
* ``b_res`` — the shield's residual field, shield frame, nT.
* ``s`` — optional temperature slopes of the offsets, nT/°C, sensor frame.

The paper's "average of the four readings" (Fig. 4: 0° and 180° in two setups) is the
special case of a balanced design in which the residual field cancels in the mean.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluxcal.errors import IdentifiabilityError

__all__ = [
    "AXES",
    "PARAM_NAMES",
    "assign_blocks",
    "block_means",
    "design_matrix",
    "fig4_orientations",
    "flip_orientations",
    "null_combinations",
    "param_names",
    "rot180",
]

AXES = ("x", "y", "z")
#: Parameter names of the full model, in the order of :func:`design_matrix`'s columns.
PARAM_NAMES = (
    "offset_x_nT", "offset_y_nT", "offset_z_nT",
    "residual_x_nT", "residual_y_nT", "residual_z_nT",
    "slope_x_nT_per_C", "slope_y_nT_per_C", "slope_z_nT_per_C",
)


def param_names(slope_axes: Sequence[bool] | None = (True, True, True)) -> tuple[str, ...]:
    """Names of the free parameters when only the axes in ``slope_axes`` have a slope (None: none)."""
    if slope_axes is None:
        return PARAM_NAMES[:6]
    return PARAM_NAMES[:6] + tuple(n for n, use in zip(PARAM_NAMES[6:], slope_axes) if use)


def rot180(axis: str) -> NDArray[np.float64]:
    """The 180-degree turn about the ``axis`` ('x', 'y' or 'z') of the sensor-mirror frame."""
    d = -np.ones(3)
    d[AXES.index(axis)] = 1.0
    return np.diag(d)


def fig4_orientations(axis: str = "z") -> dict[str, NDArray[np.float64]]:
    """The four orientations of the paper's Fig. 4 that give the offset of ``axis``.

    Two setups, each read at 0° and after a 180° flip that reverses ``axis``.  Setup 2 is
    setup 1 turned by 90° about ``axis`` (the K3-like turn), so the flips of the two setups
    reverse the two other sensor axes as well and the four orientations together determine
    the whole offset vector and the whole residual field.  The average of the four readings
    of ``axis`` is its offset: the residual field cancels (eq. 2, section 2.2).

    Returns
    -------
    dict of str to ndarray, shape (3, 3)
        ``{"<axis>_s1_0", "<axis>_s1_180", "<axis>_s2_0", "<axis>_s2_180"}``: shield frame ->
        sensor-mirror frame.
    """
    if axis not in AXES:
        raise ValueError(f"axis must be one of x, y, z, got {axis!r}")
    k = AXES.index(axis)
    i, j = (k + 1) % 3, (k + 2) % 3
    turn = np.zeros((3, 3))        # 90 degrees about `axis`: sensor i <- shield j, sensor j <- -shield i
    turn[k, k] = 1.0
    turn[i, j] = 1.0
    turn[j, i] = -1.0
    flip = rot180(AXES[i])         # reverses axes j and k
    s1 = np.eye(3)
    return {f"{axis}_s1_0": s1, f"{axis}_s1_180": flip @ s1,
            f"{axis}_s2_0": turn, f"{axis}_s2_180": flip @ turn}


def flip_orientations() -> dict[str, NDArray[np.float64]]:
    """Fig. 4 for every axis (12 orientations, identity listed three times under three names)."""
    out: dict[str, NDArray[np.float64]] = {}
    for a in AXES:
        out.update(fig4_orientations(a))
    return out


def design_matrix(orientations: ArrayLike, temperature_C: ArrayLike, c_eps: ArrayLike | None = None,
                  reference_C: float = 20.0,
                  slope_axes: Sequence[bool] | None = (True, True, True)) -> NDArray[np.float64]:
    """Design of the flip model, one 3x(6+n_slope) block per observation.

    Parameters
    ----------
    orientations : array_like, shape (N, 3, 3)
        ``O``: shield frame -> sensor-mirror frame, per observation.
    temperature_C : array_like, shape (N,), °C
    c_eps : array_like, shape (3, 3), optional
        Cε of eq. (3); identity when omitted.
    reference_C : float, °C
        The temperature at which the offsets are given.
    slope_axes : sequence of 3 bool or None
        Which axes get a temperature slope; ``None`` for none.

    Returns
    -------
    ndarray, shape (N, 3, P)
        ``X[i] @ p`` is the model of ``A ⊙ M_i`` (nT, sensor frame) for the parameters ``p``
        ordered as :func:`param_names`.
    """
    o = np.asarray(orientations, dtype=float)
    t = np.asarray(temperature_C, dtype=float)
    c = np.eye(3) if c_eps is None else np.asarray(c_eps, dtype=float)
    n = o.shape[0]
    axes = (False, False, False) if slope_axes is None else tuple(bool(a) for a in slope_axes)
    ns = sum(axes)
    x = np.zeros((n, 3, 6 + ns))
    x[:, :, :3] = np.eye(3)
    x[:, :, 3:6] = np.einsum("ij,njk->nik", c, o)
    col = 6
    for k, use in enumerate(axes):
        if use:
            x[:, k, col] = t - reference_C
            col += 1
    return x


def _rref_rows(basis: NDArray[np.float64], tol: float = 1e-9) -> NDArray[np.float64]:
    """Reduced row-echelon form of the rows of ``basis`` (a sparse basis of the same span)."""
    m = basis.copy()
    rows, cols = m.shape
    r = 0
    for c in range(cols):
        if r >= rows:
            break
        piv = r + int(np.argmax(np.abs(m[r:, c])))
        if abs(m[piv, c]) < tol:
            continue
        m[[r, piv]] = m[[piv, r]]
        m[r] /= m[r, c]
        for i in range(rows):
            if i != r:
                m[i] -= m[i, c] * m[r]
        r += 1
    m[np.abs(m) < 1e-9] = 0.0
    return m[:r]


def _format_combination(coefs: NDArray[np.float64], names: Sequence[str]) -> str:
    terms = []
    for c, name in zip(coefs, names):
        if abs(c) < 1e-9:
            continue
        mag = f"{abs(c):.3g}"
        txt = name if mag == "1" else f"{mag}*{name}"
        terms.append(("- " if c < 0 else "+ ") + txt)
    s = " ".join(terms)
    return s[2:] if s.startswith("+ ") else "-" + s[2:]


def null_combinations(x: ArrayLike, names: Sequence[str], rtol: float = 1e-9) -> list[str]:
    """Parameter combinations that a stacked design cannot determine.

    Parameters
    ----------
    x : array_like, shape (M, P)
        A design matrix (rows = equations).
    names : sequence of str, length P
    rtol : float
        Singular values below ``rtol`` times the largest count as zero.

    Returns
    -------
    list of str
        One readable combination per null direction, e.g.
        ``"offset_z_nT - residual_z_nT"`` (empty when everything is determined).
    """
    a = np.asarray(x, dtype=float)
    scale = np.linalg.norm(a, axis=0)
    scale[scale == 0] = 1.0
    a = a / scale
    if a.shape[0] < a.shape[1]:
        a = np.vstack([a, np.zeros((a.shape[1] - a.shape[0], a.shape[1]))])
    _, s, vt = np.linalg.svd(a, full_matrices=False)
    smax = s[0] if s.size else 1.0
    rank = int(np.sum(s > rtol * smax))
    null = vt[rank:] / scale          # back to the parameters' own units
    if null.shape[0] == 0:
        return []
    return [_format_combination(row, names) for row in _rref_rows(null)]


def check_identifiable(x: ArrayLike, names: Sequence[str], context: str, used: Sequence[str]) -> None:
    """Raise :class:`IdentifiabilityError` when the design cannot determine every parameter.

    Parameters
    ----------
    x : array_like, shape (M, P)
    names : sequence of str
    context : str
        Where the design comes from (file and range), for the message.
    used : sequence of str
        Names of the orientations in the design, for the message.
    """
    combos = null_combinations(x, names)
    if not combos:
        return
    temp_only = all("slope" in c for c in combos) and not any("residual" in c for c in combos)
    if temp_only:
        what = "the readings cannot separate the offsets from their temperature slopes"
        fix = "record the orientations at two or more temperatures, or pass --no-temperature-fit"
    else:
        what = (f"the orientations {{{', '.join(sorted(used))}}} cannot separate the offset from the "
                "shield's residual field")
        fix = "add orientations that reverse each sensor axis (0 and 180 degree flips, Fig. 4)"
    raise IdentifiabilityError(
        f"{context}: {what}: undetermined combination(s): {'; '.join(combos)} ({fix})", combos)


def assign_blocks(orientation: ArrayLike, temperature_C: ArrayLike, labels: ArrayLike | None = None,
                  tolerance_C: float = 0.5) -> NDArray[np.int64]:
    """Group repeated readings into blocks (one orientation at one temperature step).

    Readings inside a block share correlated noise (the residual field's drift, thermal
    settling), so the fit uses block means and estimates the noise from their scatter.

    Parameters
    ----------
    orientation : array_like, shape (N,)
        Orientation labels or indices, in recording order.
    temperature_C : array_like, shape (N,), °C
    labels : array_like, shape (N,), optional
        Explicit block labels (a ``block`` column); a block is then one (label, orientation) pair.
    tolerance_C : float
        Without labels a new block starts where the orientation changes or the temperature
        jumps by more than this between consecutive readings.

    Returns
    -------
    ndarray of int, shape (N,)
        Block number of each reading, 0..n_blocks-1 in order of first appearance.
    """
    o = np.asarray(orientation)
    t = np.asarray(temperature_C, dtype=float)
    n = o.shape[0]
    if labels is not None:
        lab = np.asarray(labels).astype(str)
        keys = np.char.add(np.char.add(lab, "\x00"), o.astype(str))
        _, first, inv = np.unique(keys, return_index=True, return_inverse=True)
        order = np.argsort(np.argsort(first))
        return order[inv].astype(np.int64)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    new = np.ones(n, dtype=bool)
    new[1:] = (o[1:] != o[:-1]) | (np.abs(np.diff(t)) > tolerance_C)
    return (np.cumsum(new) - 1).astype(np.int64)


def block_means(block: ArrayLike, values: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Means of ``values`` (shape (N,) or (N, k)) per block; returns (means, counts)."""
    b = np.asarray(block, dtype=np.int64)
    v = np.asarray(values, dtype=float)
    nb = int(b.max()) + 1 if b.size else 0
    counts = np.bincount(b, minlength=nb)
    if v.ndim == 1:
        return np.bincount(b, weights=v, minlength=nb) / counts, counts
    out = np.stack([np.bincount(b, weights=v[:, j], minlength=nb) for j in range(v.shape[1])], axis=1)
    return out / counts[:, None], counts


def orientation_array(names: Sequence[str], table: Mapping[str, ArrayLike]) -> NDArray[np.float64]:
    """Stack the matrices of ``table`` for the orientation ``names`` (shape (N, 3, 3))."""
    return np.stack([np.asarray(table[n], dtype=float) for n in names])
