"""The transforms of the adjusted-matrix fit: weighted estimators of an affine map HEZ -> XYZ (private).

Every transform takes the variometer ordinates ``o`` (shape (N, 3): H magnetic north-ish, E east,
Z down, nT), the absolutes ``a`` (shape (N, 3): geographic X north, Y east, Z down, nT) and the
readings' weights ``w`` (shape (N,)), and returns the 4x4 affine matrix ``M`` with
``[X, Y, Z, 1] = M @ [H, E, Z, 1]`` (row-major; the last row ``[0, 0, 0, 1]``; the translation
column in nT). The family of each transform and the way it is estimated are those of USGS
geomag-algorithms' ``geomagio/adjusted/transform`` package (same names, same results to rounding);
the code is fluxcal's own:

* least-squares families (``least-squares``, ``zrotation-shear``, ``zrotation-hscale``,
  ``zrotation-hscale-zbaseline``, ``rescale-3d``, ``translate-origins``, ``shear-yz``): the
  parameters enter ``M`` linearly; minimise ``sum_i w_i |a_i - M o_i|^2`` (some families fit
  ``a - o`` for an axis: a pure translation of that axis).
* orthogonal Procrustes (``svd``: a 3-D rotation and a translation; ``rotation-translation-xy``: a
  rotation about Z in the horizontal plane, translations in X, Y, Z): the rotation from the SVD of the
  weighted cross-covariance of the centred ordinates and absolutes (a rotation, never a reflection),
  the translation from the weighted centroids.
* ``qr-factorization``: the horizontal 2x2 least-squares map of the centred data, factored as
  rotation x scale x shear; the scale is dropped (rotation with shear), the translation from the
  weighted centroids, Z translated only.

Rotations are active, right-handed about the axis named (Z down: a positive rotation about Z turns
X (north) towards Y (east)).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fluxcal.errors import IdentifiabilityError

__all__ = ["TRANSFORMS", "Transform", "apply_affine", "transform"]

Estimator = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Transform:
    """One transform: its fluxcal name, USGS's class name, what it fits, and the estimator.

    Attributes
    ----------
    name : str
        fluxcal's name (``--transform``).
    usgs : str
        The class name in USGS geomag-algorithms (``geomagio.adjusted.transform``).
    description : str
        The family of affine maps it fits, in one line.
    min_readings : int
        The fewest readings of non-zero weight it needs.
    estimate : callable
        ``estimate(o, a, w) -> M``: ``o`` and ``a`` of shape (..., N, 3) (leading axes broadcast: a
        batch of perturbed absolutes, say), ``w`` of shape (N,); ``M`` of shape (..., 4, 4).
    """

    name: str
    usgs: str
    description: str
    min_readings: int
    estimate: Estimator


def apply_affine(matrix: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """``M @ [v, 1]`` for every row ``v``: ``matrix`` (..., 4, 4), ``vectors`` (..., N, 3) -> (..., N, 3)."""
    m = np.asarray(matrix, dtype=float)
    return np.asarray(vectors, dtype=float) @ np.swapaxes(m[..., :3, :3], -1, -2) + m[..., None, :3, 3]


def _centroid(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted mean over the readings axis: (..., N, 3) -> (..., 3)."""
    return np.einsum("...nk,n->...k", x, w) / w.sum()


def _fail(name: str, rank: int, count: int) -> IdentifiabilityError:
    return IdentifiabilityError(
        f"adjusted matrix ({name}): the weighted readings determine only {rank} of the transform's "
        f"{count} parameters (too few readings of non-zero weight, or readings that do not vary)",
        [f"{count - rank} combination(s) of the {name} parameters"])


def _wls(columns: list[np.ndarray], target: np.ndarray, w: np.ndarray, name: str) -> np.ndarray:
    """Weighted least squares over the stacked X, Y, Z of every reading.

    ``columns``: P arrays of shape (..., N, 3) (broadcast together), ``target`` (..., N, 3); returns the
    parameters, shape (..., P). Solved by a QR factorization of the weighted design (the condition
    number is not squared); a design of lower rank than P raises IdentifiabilityError.
    """
    sw = np.sqrt(w)[:, None]
    cols = np.broadcast_arrays(*columns)
    design = np.stack([c * sw for c in cols], axis=-1)
    design = design.reshape(*design.shape[:-3], -1, len(columns))
    rhs = (target * sw).reshape(*target.shape[:-2], -1)
    q, r = np.linalg.qr(design)
    d = np.abs(np.diagonal(r, axis1=-2, axis2=-1))
    tiny = d.max(axis=-1, keepdims=True) * max(design.shape[-2:]) * np.finfo(float).eps
    rank = int(np.min(np.sum(d > tiny, axis=-1)))
    if rank < len(columns):
        raise _fail(name, rank, len(columns))
    qty = np.einsum("...kp,...k->...p", q, rhs)
    return np.linalg.solve(r, qty[..., None])[..., 0]


def _on(axis: int, values: np.ndarray | float, like: np.ndarray) -> np.ndarray:
    """A design column acting on one output axis: ``values`` there, 0 on the other two (shape of ``like``)."""
    # a constant column does not depend on a batch of ordinates: it stays (N, 3) and broadcasts
    c = np.zeros(np.broadcast_shapes((*np.shape(values), 1), like.shape) if np.ndim(values) else like.shape[-2:])
    c[..., axis] = values
    return c


def _affine(rows: list[list[Any]], like: np.ndarray) -> np.ndarray:
    """A (..., 4, 4) matrix from rows of scalars or (...)-shaped arrays."""
    batch = like.shape[:-2]
    out = np.zeros((*batch, 4, 4))
    for i, row in enumerate(rows):
        for j, v in enumerate(row):
            out[..., i, j] = v
    out[..., 3, 3] = 1.0
    return out


def _least_squares(o: np.ndarray, a: np.ndarray, w: np.ndarray) -> np.ndarray:
    h, e, z = o[..., 0], o[..., 1], o[..., 2]
    cols = [_on(r, v, o) for r in range(3) for v in (h, e, z, 1.0)]
    p = _wls(cols, a, w, "least-squares")
    return _affine([[p[..., 4 * r + c] for c in range(4)] for r in range(3)], p[..., None])


def _zrotation_shear(o: np.ndarray, a: np.ndarray, w: np.ndarray) -> np.ndarray:
    h, e, z = o[..., 0], o[..., 1], o[..., 2]
    cols = [_on(0, h, o), _on(0, e, o), _on(0, 1.0, o), _on(1, h, o), _on(1, e, o), _on(1, 1.0, o),
            _on(2, z, o), _on(2, 1.0, o)]
    p = _wls(cols, a, w, "zrotation-shear")
    return _affine([[p[..., 0], p[..., 1], 0.0, p[..., 2]], [p[..., 3], p[..., 4], 0.0, p[..., 5]],
                    [0.0, 0.0, p[..., 6], p[..., 7]]], p[..., None])


def _hscale_columns(o: np.ndarray) -> list[np.ndarray]:
    """Columns of a rotation about Z with a uniform horizontal scale: X = c H + s E, Y = -s H + c E."""
    h, e = o[..., 0], o[..., 1]
    return [_on(0, h, o) + _on(1, e, o), _on(0, e, o) - _on(1, h, o)]


def _zrotation_hscale(o: np.ndarray, a: np.ndarray, w: np.ndarray) -> np.ndarray:
    cols = [*_hscale_columns(o), _on(0, 1.0, o), _on(1, 1.0, o), _on(2, o[..., 2], o), _on(2, 1.0, o)]
    p = _wls(cols, a, w, "zrotation-hscale")
    c, s = p[..., 0], p[..., 1]
    return _affine([[c, s, 0.0, p[..., 2]], [-s, c, 0.0, p[..., 3]], [0.0, 0.0, p[..., 4], p[..., 5]]],
                   p[..., None])


def _zrotation_hscale_zbaseline(o: np.ndarray, a: np.ndarray, w: np.ndarray) -> np.ndarray:
    target = np.array(np.broadcast_arrays(a, o)[0], dtype=float)
    target[..., 2] = a[..., 2] - o[..., 2]   # Z: a translation only
    p = _wls([*_hscale_columns(o), _on(2, 1.0, o)], target, w, "zrotation-hscale-zbaseline")
    c, s = p[..., 0], p[..., 1]
    return _affine([[c, s, 0.0, 0.0], [-s, c, 0.0, 0.0], [0.0, 0.0, 1.0, p[..., 2]]], p[..., None])


def _rescale_3d(o: np.ndarray, a: np.ndarray, w: np.ndarray) -> np.ndarray:
    p = _wls([_on(k, o[..., k], o) for k in range(3)], a, w, "rescale-3d")
    return _affine([[p[..., 0], 0.0, 0.0, 0.0], [0.0, p[..., 1], 0.0, 0.0], [0.0, 0.0, p[..., 2], 0.0]],
                   p[..., None])


def _translate_origins(o: np.ndarray, a: np.ndarray, w: np.ndarray) -> np.ndarray:
    t = _wls([_on(k, 1.0, o) for k in range(3)], a - o, w, "translate-origins")
    return _affine([[1.0, 0.0, 0.0, t[..., 0]], [0.0, 1.0, 0.0, t[..., 1]], [0.0, 0.0, 1.0, t[..., 2]]],
                   t[..., None])


def _shear_yz(o: np.ndarray, a: np.ndarray, w: np.ndarray) -> np.ndarray:
    # USGS's ShearYZ design, kept as it is (its results are the reference): the stacked design fits
    # X = p0 + (p1 + p2) H, Y = p1 + p2 E, Z = p2 to the absolutes, and the matrix takes the three
    # numbers as the shears M21 = p0, M31 = p1, M32 = p2 (unit diagonal, no translation). The design is
    # not the family the matrix describes; fluxcal reproduces it for comparison, not as a recommendation.
    h, e = o[..., 0], o[..., 1]
    cols = [_on(0, 1.0, o), _on(0, h, o) + _on(1, 1.0, o), _on(0, h, o) + _on(1, e, o) + _on(2, 1.0, o)]
    p = _wls(cols, a, w, "shear-yz")
    return _affine([[1.0, 0.0, 0.0, 0.0], [p[..., 0], 1.0, 0.0, 0.0], [p[..., 1], p[..., 2], 1.0, 0.0]],
                   p[..., None])


def _procrustes(o: np.ndarray, a: np.ndarray, w: np.ndarray, dims: int, name: str) -> np.ndarray:
    oc, ac = _centroid(o, w), _centroid(a, w)
    do = (o[..., :dims] - oc[..., None, :dims]) * w[:, None]
    cross = np.swapaxes(do, -1, -2) @ (a[..., :dims] - ac[..., None, :dims])
    u, s, vh = np.linalg.svd(cross)
    if not np.isfinite(s).all() or np.any(s[..., 0] <= 0) or np.any(s[..., dims - 2] <= s[..., 0] * 1e-12):
        raise IdentifiabilityError(
            f"adjusted matrix ({name}): the weighted readings do not determine the rotation (their "
            "ordinates do not vary, or fewer than two readings have non-zero weight)",
            [f"the rotation of {name}"])
    v, ut = np.swapaxes(vh, -1, -2), np.swapaxes(u, -1, -2)
    flip = np.ones(s.shape)
    det = np.sign(np.linalg.det(v @ ut))
    flip[..., -1] = np.where(det == 0, 1.0, det)
    rot = v @ (flip[..., :, None] * ut)                 # a rotation, never a reflection
    out = np.zeros((*rot.shape[:-2], 4, 4))
    out[..., :dims, :dims] = rot
    out[..., :dims, 3] = ac[..., :dims] - np.einsum("...ij,...j->...i", rot, oc[..., :dims])
    if dims == 2:
        out[..., 2, 2] = 1.0
        out[..., 2, 3] = ac[..., 2] - oc[..., 2]
    out[..., 3, 3] = 1.0
    return out


def _svd(o: np.ndarray, a: np.ndarray, w: np.ndarray) -> np.ndarray:
    return _procrustes(o, a, w, 3, "svd")


def _rotation_translation_xy(o: np.ndarray, a: np.ndarray, w: np.ndarray) -> np.ndarray:
    return _procrustes(o, a, w, 2, "rotation-translation-xy")


def _qr_factorization(o: np.ndarray, a: np.ndarray, w: np.ndarray) -> np.ndarray:
    oc, ac = _centroid(o, w), _centroid(a, w)
    sw = np.sqrt(w)[:, None]
    lhs = (o[..., :2] - oc[..., None, :2]) * sw
    rhs = (a[..., :2] - ac[..., None, :2]) * sw
    lhs, rhs = np.broadcast_arrays(lhs, rhs)
    q0, r0 = np.linalg.qr(lhs)
    d = np.abs(np.diagonal(r0, axis1=-2, axis2=-1))
    if np.any(d.min(axis=-1) <= d.max(axis=-1) * 1e-12):
        raise IdentifiabilityError(
            "adjusted matrix (qr-factorization): the weighted readings do not determine the horizontal map "
            "(their horizontal ordinates do not vary in two directions)", ["the horizontal 2x2 map"])
    b = np.linalg.solve(r0, np.swapaxes(q0, -1, -2) @ rhs)   # least squares: lhs @ b = rhs
    q, r = np.linalg.qr(np.swapaxes(b, -1, -2))             # b.T maps centred (H, E) to centred (X, Y)
    sign = np.where(np.diagonal(q, axis1=-2, axis2=-1) < 0, -1.0, 1.0)
    q = q * sign[..., None, :]                              # positive diagonal of Q: a rotation
    r = r * sign[..., :, None]
    shear = r / np.diagonal(r, axis1=-2, axis2=-1)[..., :, None]   # unit upper-triangular: scales removed
    qh = q @ shear
    out = np.zeros((*qh.shape[:-2], 4, 4))
    out[..., :2, :2] = qh
    out[..., :2, 3] = ac[..., :2] - np.einsum("...ij,...j->...i", qh, oc[..., :2])
    out[..., 2, 2] = 1.0
    out[..., 2, 3] = ac[..., 2] - oc[..., 2]
    out[..., 3, 3] = 1.0
    return out


#: Every transform by fluxcal name.
TRANSFORMS: dict[str, Transform] = {t.name: t for t in (
    Transform("least-squares", "LeastSq", "a general affine map (12 parameters, no constraints)", 4,
              _least_squares),
    Transform("zrotation-shear", "ZRotationShear",
              "a general 2x2 map in the horizontal plane with translations; Z scaled and translated", 3,
              _zrotation_shear),
    Transform("zrotation-hscale", "ZRotationHscale",
              "a rotation about Z with one horizontal scale, translations; Z scaled and translated", 2,
              _zrotation_hscale),
    Transform("zrotation-hscale-zbaseline", "ZRotationHscaleZbaseline",
              "a rotation about Z with one horizontal scale, no horizontal translation; Z translated", 1,
              _zrotation_hscale_zbaseline),
    Transform("svd", "SVD", "a 3-D rotation and a translation (RotationTranslation3D)", 3, _svd),
    Transform("rescale-3d", "Rescale3D", "a scale of each axis, nothing else", 1, _rescale_3d),
    Transform("translate-origins", "TranslateOrigins", "a translation only", 1, _translate_origins),
    Transform("shear-yz", "ShearYZ", "shears of Y by H and of Z by H and E (unit diagonal; USGS's design)", 1,
              _shear_yz),
    Transform("rotation-translation-xy", "RotationTranslationXY",
              "a rotation about Z in the horizontal plane, translations in X, Y and Z", 2,
              _rotation_translation_xy),
    Transform("qr-factorization", "QRFactorization",
              "a rotation with shear in the horizontal plane (scales removed), translations in X, Y, Z", 3,
              _qr_factorization),
)}

#: USGS class names (and aliases) -> fluxcal names.
_ALIASES = {t.usgs.lower(): t.name for t in TRANSFORMS.values()} | {
    "noconstraints": "least-squares", "rotationtranslation3d": "svd", "leastsq": "least-squares"}


def transform(name: str) -> Transform:
    """The transform of a fluxcal name or of USGS's class name (case-insensitive).

    Raises
    ------
    KeyError
        An unknown name (the CLI turns it into the contract's one-line error).
    """
    key = name.strip().lower()
    key = _ALIASES.get(key.replace("-", "").replace("_", ""), key)
    return TRANSFORMS[key]
