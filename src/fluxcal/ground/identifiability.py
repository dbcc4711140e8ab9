"""What a set of setups can determine, checked before any fit (rank and conditioning of the design).

The slope matrices ``G_s = diag(1/A) Cε K_s Cδ`` are unchanged when the sensor axes and the coil
axes are turned together by a rotation ``U`` that commutes with every ``K_s K_tᵀ``
(``Cε → Cε U``, ``Cδ → K_sᵀ Uᵀ K_s Cδ``).  Two setups always share the axis of ``K_2 K_1ᵀ``, so
one common rotation about it is undetermined whatever the data (the paper's "two setups are
sufficient" counts 21 conditions but only 14 of the 15 are independent); three setups whose
relative rotations have different axes determine all 15.  One setup determines the
sensitivities and 9 − 3 = 6 combinations of the 12 angles.

The check is numerical: the singular values of the Jacobian of the weighted slope residuals
(sensitivities scaled to relative units, angles in rad).  A singular value below ``rtol`` times
the largest is a null direction, reported in parameter names.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fluxcal.errors import IdentifiabilityError
from fluxcal.ground.model import PARAM_NAMES, slope_jacobian

__all__ = ["DesignReport", "analyze_design", "format_combination", "require_identifiable"]

#: Relative singular value below which a direction counts as undetermined.
RTOL = 1e-8


@dataclass(frozen=True)
class DesignReport:
    """Rank and conditioning of a ground design.

    Attributes
    ----------
    rank : int
        Numerical rank (of 15).
    singular_values : ndarray, shape (15,)
        Of the scaled Jacobian, largest first.
    condition_number : float
        Largest over smallest singular value (inf when rank-deficient).
    null_space : ndarray, shape (15 - rank, 15)
        Undetermined directions (rows, in scaled units), in reduced row-echelon form.
    combinations : list of str
        The undetermined combinations in parameter names.
    """

    rank: int
    singular_values: NDArray[np.float64]
    condition_number: float
    null_space: NDArray[np.float64]
    combinations: list[str]

    @property
    def identifiable(self) -> bool:
        """Whether every parameter is determined."""
        return self.rank == len(PARAM_NAMES)


def format_combination(vec: NDArray[np.float64], names: tuple[str, ...] = PARAM_NAMES, tol: float = 0.02) -> str:
    """``"phi_x + varphi_y − 0.5·lambda_z"`` for a direction (largest |coefficient| scaled to 1).

    Coefficients within a relative 1e-6 of the largest count as tied, and the first of them (in
    ``names`` order) is scaled to +1: the name of a direction then does not depend on rounding
    (an SVD on another BLAS may return ``-v`` or break an exact tie the other way).
    """
    v = np.asarray(vec, dtype=float)
    a = np.abs(v)
    k = int(np.flatnonzero(a >= a.max() * (1.0 - 1e-6))[0])
    v = v / v[k]
    terms = []
    for c, n in zip(v, names):
        if abs(c) < tol:
            continue
        mag = abs(c)
        body = n if abs(mag - 1) < 5e-3 else f"{mag:.2f}·{n}"
        terms.append(("− " if c < 0 else "+ ") + body)
    s = " ".join(terms)
    return s[2:] if s.startswith("+ ") else "−" + s[2:]


def _rref(m: NDArray[np.float64], tol: float = 1e-9) -> NDArray[np.float64]:
    a = np.array(m, dtype=float)
    rows, cols = a.shape
    r = 0
    for c in range(cols):
        if r >= rows:
            break
        piv = r + int(np.argmax(np.abs(a[r:, c])))
        if abs(a[piv, c]) < tol:
            continue
        a[[r, piv]] = a[[piv, r]]
        a[r] /= a[r, c]
        for i in range(rows):
            if i != r:
                a[i] -= a[i, c] * a[r]
        r += 1
    a[np.abs(a) < 1e-12] = 0.0
    return a


def analyze_design(ks: NDArray[np.float64], p: NDArray[np.float64] | None = None,
                   weight: NDArray[np.float64] | None = None, rtol: float = RTOL) -> DesignReport:
    """Rank, singular values and undetermined combinations of a set of setups.

    Parameters
    ----------
    ks : ndarray, shape (S, 3, 3)
        K of each setup.
    p : ndarray, shape (15,), optional
        Where to linearize (default: unit sensitivities, zero angles; the rank does not depend
        on the point near the nominal alignment).
    weight : ndarray, shape (S, 3, 3), optional
        Residual weights (default 1).
    rtol : float
        Relative singular-value threshold of a null direction.
    """
    q = np.concatenate([np.ones(3), np.zeros(12)]) if p is None else np.asarray(p, dtype=float)
    k = np.asarray(ks, dtype=float)
    _g, jac = slope_jacobian(q, k)
    if weight is not None:
        jac = jac * np.asarray(weight, dtype=float)[..., None]
    j = jac.reshape(-1, 15) * np.concatenate([np.abs(q[:3]), np.ones(12)])
    _u, s, vt = np.linalg.svd(j, full_matrices=True)
    sv = np.zeros(15)
    sv[: s.size] = s
    rank = int(np.sum(sv > rtol * sv[0]))
    null = _rref(vt[rank:]) if rank < 15 else np.zeros((0, 15))
    null = null[np.any(null != 0, axis=1)]
    combos = [format_combination(v) for v in null]
    cond = float(sv[0] / sv[-1]) if sv[-1] > rtol * sv[0] else float("inf")
    return DesignReport(rank=rank, singular_values=sv, condition_number=cond, null_space=null, combinations=combos)


def _rotation_axis_note(ks: NDArray[np.float64]) -> str:
    """For two setups: the shared axis (sensor-mirror frame) of K_2 K_1ᵀ."""
    r = ks[1] @ ks[0].T
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if np.linalg.norm(w) < 1e-9:  # 180-degree or identity: axis from the symmetric part
        vals, vecs = np.linalg.eigh(r + r.T)
        w = vecs[:, int(np.argmax(vals))]
    w = w / np.linalg.norm(w)
    txt = ", ".join(f"{v:+.2f}" for v in w)
    return f"a common rotation of sensor and coil axes about ({txt}) in the sensor-mirror frame"


def require_identifiable(ks: NDArray[np.float64], setup_names: tuple[str, ...] | list[str], where: str,
                         p: NDArray[np.float64] | None = None,
                         weight: NDArray[np.float64] | None = None) -> DesignReport:
    """Raise :class:`~fluxcal.errors.IdentifiabilityError` when the setups cannot determine all 15 parameters.

    The message names the undetermined combination(s) of parameters and how to fix the design.
    """
    rep = analyze_design(ks, p=p, weight=weight)
    if rep.identifiable:
        return rep
    n_null = 15 - rep.rank
    setups = ", ".join(map(str, setup_names))
    if len(ks) == 2 and n_null == 1:
        why = f" ({_rotation_axis_note(np.asarray(ks, dtype=float))})"
    else:
        why = ""
    shown = "; ".join(rep.combinations[:6])
    msg = (f"{where}: setups {setups} determine only {rep.rank} of the 15 parameters; undetermined "
           f"combination{'s' if n_null > 1 else ''}: {shown}{why}; add a setup rotated about a different axis "
           "(e.g. K1, K2 and K3 of eq. 6)")
    raise IdentifiabilityError(msg, rep.combinations)
