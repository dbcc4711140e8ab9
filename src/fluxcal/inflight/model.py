"""The nonlinear forward model of the SAM-C readings (seed paper, eqs. 10-12 without linearization).

For coil ``c`` the reading per ampere in the magnetometer frame is

    f_c(p) = R(α0 + Δα, β0 + Δβ, γ0 + Δγ) · b_c(r0 + Δr)

with ``b_c`` the coil's field per ampere in the spacecraft (= coil) frame, ``r0`` and
``(α0, β0, γ0)`` the nominal position and attitude of the profile, and ``p`` the six deviations
``(Δα, Δβ, Δγ, Δx, Δy, Δz)`` in rad and m.  Coil fields are callables
``fn(points (N, 3) m) -> (B (N, 3) nT/A, G (N, 3, 3) nT/(A m))``, ``G[..., i, j] = ∂B_i/∂x_j``,
normally built from :mod:`fluxcal.coils` by :func:`coil_fields`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluxcal.coils import load_coil_model
from fluxcal.geometry import rotation_and_derivatives
from fluxcal.profile import InstrumentProfile, load_profile

__all__ = ["CoilFieldFn", "coil_fields", "forward", "resolve_profile"]

CoilFieldFn = Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]]


def resolve_profile(profile: Any) -> Any:
    """An :class:`~fluxcal.profile.InstrumentProfile` from a name, a path or a profile."""
    return profile if isinstance(profile, InstrumentProfile) else load_profile(profile)


def coil_fields(profile: Any, names: Sequence[str] | None = None) -> dict[str, CoilFieldFn]:
    """Per-ampere field-and-gradient callables of a profile's coils (from :mod:`fluxcal.coils`).

    Parameters
    ----------
    profile : str, path or InstrumentProfile
    names : sequence of str, optional
        Coil names (default: all).

    Returns
    -------
    dict of str to callable
        ``fn(points (N, 3) m) -> (B (N, 3) nT/A, G (N, 3, 3) nT/(A m))`` in the coil frame,
        which is the spacecraft frame for the profiles fluxcal ships.
    """
    prof = resolve_profile(profile).require("coils", command="the in-flight coil fields")
    out: dict[str, CoilFieldFn] = {}
    for c in (names if names is not None else sorted(prof.coils)):
        model = load_coil_model(prof.coil_model_path(c))

        def fn(points: NDArray[np.float64], _m: Any = model) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            b, g = _m.field_and_gradient(np.asarray(points, dtype=float), current=1.0)
            return np.asarray(b, dtype=float), np.asarray(g, dtype=float)

        out[c] = fn
    return out


def forward(params: ArrayLike, fields: Mapping[str, CoilFieldFn], coils: Sequence[str], position_m: ArrayLike,
            attitude_rad: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-ampere readings of each coil and their Jacobian for a batch of parameter vectors.

    Parameters
    ----------
    params : array_like, shape (E, 6), rad and m
        ``(Δα, Δβ, Δγ, Δx, Δy, Δz)`` per row.
    fields : mapping of str to callable
        Coil field-and-gradient callables (per ampere).
    coils : sequence of str
        Coil order of the output.
    position_m : array_like, shape (3,), m
        Nominal position ``r0`` in the spacecraft frame.
    attitude_rad : array_like, shape (3,), rad
        Nominal attitude.

    Returns
    -------
    f : ndarray, shape (E, n_coils, 3), nT/A
        Magnetometer-frame field per ampere of each coil.
    jac : ndarray, shape (E, n_coils, 3, 6)
        ``∂f/∂p`` (nT/A per rad and per m): columns ``∂R/∂α_k b`` (eq. 16) and ``R G`` (eq. 15).
    """
    p = np.atleast_2d(np.asarray(params, dtype=float))
    r, dr = rotation_and_derivatives(p[:, :3] + np.asarray(attitude_rad, dtype=float))
    pts = np.asarray(position_m, dtype=float) + p[:, 3:]
    f = np.empty((p.shape[0], len(coils), 3))
    jac = np.empty((p.shape[0], len(coils), 3, 6))
    for ci, c in enumerate(coils):
        b, g = fields[c](pts)
        f[:, ci] = np.einsum("eij,ej->ei", r, b)
        jac[:, ci, :, :3] = np.einsum("ekij,ej->eik", dr, b)
        jac[:, ci, :, 3:] = r @ g
    return f, jac
