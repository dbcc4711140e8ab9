"""The linearized error budget of the in-flight alignment (seed paper, eqs. 13-23).

Frames and signs: the coil fields ``B_SAT`` and their gradients are in the spacecraft frame;
``B_mag = R(α, β, γ) B_SAT`` (eq. 12).  The parameters are the deviations
``(Δα, Δβ, Δγ, Δx, Δy, Δz)`` of eq. (17) from the nominal attitude and position (rad and m
inside the numerics).  The observed field of each coil, linearized (eq. 15), is

    B_OBS ≈ R B_SAT(r0) + Qαβγ Δ(α, β, γ) + R Qxyz Δr

with ``Qxyz[i, j] = ∂B_SAT,i/∂x_j`` (eq. 14) and ``Qαβγ[:, k] = ∂R/∂(α, β, γ)_k B_SAT`` (eq. 16).
Stacking coils A and B gives ``V`` (eq. 17); dropping Δy gives ``V_r`` (eqs. 20-22).  With
independent noise ``σ`` (nT, per component) on each reading and ``N`` repetitions, the
covariance of the least-squares solution (eq. 23) is ``σ² (VᵀV)⁻¹ / N``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluxcal.errors import InputError
from fluxcal.geometry import rotation_and_derivatives
from fluxcal.inflight.model import coil_fields, resolve_profile
from fluxcal.inflight.params import ALL_PARAMS, DEFAULT_FREE, PARAM_KEYS

__all__ = [
    "PAPER_NOISE_NT",
    "ErrorBudget",
    "budget_for_profile",
    "design_matrix",
    "error_budget",
    "q_abg",
    "q_xyz",
]

#: The per-component noise (nT) that reproduces the printed errors of eqs. (24)-(25):
#: 0.1 nT (Table 1) / √2.  See docs/paper-reproduction.md.
PAPER_NOISE_NT = 0.1 / np.sqrt(2.0)


def q_xyz(gradient: ArrayLike) -> NDArray[np.float64]:
    """Qxyz of eq. (14): the field gradient ``∂B_i/∂x_j`` (nT/m), shape (..., 3, 3), as given."""
    return np.asarray(gradient, dtype=float)


def q_abg(b_sat: ArrayLike, attitude: ArrayLike) -> NDArray[np.float64]:
    """Qαβγ of eq. (16): column ``k`` is ``∂R/∂(α, β, γ)_k · B_SAT`` (nT/rad).

    Parameters
    ----------
    b_sat : array_like, shape (..., 3), nT
        The coil field at the nominal position, spacecraft frame.
    attitude : array_like, shape (..., 3), rad
        The nominal (α, β, γ).

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    _, dr = rotation_and_derivatives(np.asarray(attitude, dtype=float))
    b = np.asarray(b_sat, dtype=float)
    return np.einsum("...kij,...j->...ik", dr, b)


def design_matrix(b_sat: Sequence[ArrayLike], gradients: Sequence[ArrayLike], attitude: ArrayLike,
                  free: Sequence[str] = DEFAULT_FREE) -> NDArray[np.float64]:
    """The matrix V of eq. (17) (all six parameters) or V_r of eq. (22) (a subset).

    Parameters
    ----------
    b_sat : sequence of array_like, shape (3,), nT
        The field of each coil (A, B, ...) at the nominal position, spacecraft frame.
    gradients : sequence of array_like, shape (3, 3), nT/m
        Qxyz of each coil (eq. 14).
    attitude : array_like, shape (3,), rad
        The nominal (α, β, γ).
    free : sequence of str
        Columns to keep, among ``alpha, beta, gamma, dx, dy, dz``.

    Returns
    -------
    ndarray, shape (3 * n_coils, len(free))
        Rows: x, y, z of coil A, then of coil B; columns per radian (angles) or metre.
    """
    att = np.asarray(attitude, dtype=float)
    r, _ = rotation_and_derivatives(att)
    blocks = []
    for b, g in zip(b_sat, gradients, strict=True):
        blocks.append(np.hstack([q_abg(b, att), r @ q_xyz(g)]))
    v = np.vstack(blocks)
    cols = [ALL_PARAMS.index(n) for n in free]
    return v[:, cols]


@dataclass(frozen=True)
class ErrorBudget:
    """The linearized error budget for one nominal geometry.

    Attributes
    ----------
    parameters : tuple of str
        The free parameters (internal names).
    design : ndarray, shape (3 * n_coils, n_free)
        V (eq. 17) or V_r (eq. 22) at ``current_A``: nT per rad and nT per m.
    singular_values : ndarray, shape (n_free,)
        Of ``design``, descending.
    condition_number : float
        Largest over smallest singular value (angles in rad, offsets in m; independent of the
        current, the noise and the number of samples).
    covariance : ndarray, shape (n_free, n_free)
        ``σ² (VᵀV)⁻¹ / N`` in rad and m.
    sigma : dict of str to float
        One standard deviation of each free parameter, keyed by the contract names
        (``alpha_deg`` ... in degrees, ``dx_m`` ... in metres).
    noise_nT, samples, current_A : float, int, float
        The assumptions.
    attitude_deg : tuple of float
        The nominal attitude.
    """

    parameters: tuple[str, ...]
    design: NDArray[np.float64] = field(repr=False)
    singular_values: NDArray[np.float64]
    condition_number: float
    covariance: NDArray[np.float64] = field(repr=False)
    sigma: dict[str, float]
    noise_nT: float
    samples: float
    current_A: float
    attitude_deg: tuple[float, float, float]

    def to_dict(self) -> dict[str, object]:
        """The contract's budget JSON (section 4), plus the assumptions."""
        return {"condition_number": self.condition_number,
                "singular_values": [float(s) for s in self.singular_values],
                "sigma": dict(self.sigma),
                "free": [PARAM_KEYS[p] for p in self.parameters],
                "noise_nT": self.noise_nT, "samples": self.samples, "current_A": self.current_A,
                "attitude_deg": list(self.attitude_deg),
                "singular_value_units": "nT per rad (angles) and nT per m (offsets), at current_A"}


def error_budget(b_sat: Sequence[ArrayLike], gradients: Sequence[ArrayLike], attitude_deg: ArrayLike = (0, 0, 0),
                 free: Sequence[str] = DEFAULT_FREE, noise_nT: float = 0.1, samples: float = 1,
                 current_A: float = 1.0) -> ErrorBudget:
    """Condition number, singular values and standard errors of eqs. (17)-(23).

    Parameters
    ----------
    b_sat, gradients : sequences of array_like, shapes (3,) and (3, 3)
        Each coil's field (nT) and gradient (nT/m) **per ampere** at the nominal position,
        spacecraft frame.
    attitude_deg : array_like, shape (3,), deg
        Nominal (α, β, γ).
    free : sequence of str
        Free parameters (default: the five of eq. 20).
    noise_nT : float
        One standard deviation of each field component of one reading, nT.
    samples : float
        Independent repetitions ``N`` of the pair of readings (eq. 26: 288).
    current_A : float
        Coil current; the field and gradient scale with it (eq. 26: 2.6 A gives 1/1.3 of the
        2.0 A errors).

    Returns
    -------
    ErrorBudget
    """
    free = tuple(free)
    if not free:
        raise InputError("--free", None, "at least one parameter", "none")
    for v, name in ((noise_nT, "--noise-nT"), (samples, "--samples"), (current_A, "--current")):
        if not (np.isfinite(v) and v > 0):
            raise InputError(name, None, "a positive number", repr(v))
    att = np.radians(np.asarray(attitude_deg, dtype=float))
    v = current_A * design_matrix(b_sat, gradients, att, free)
    sv = np.linalg.svd(v, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    # (VᵀV)⁻¹ from the SVD (stable even when V is ill-conditioned).
    _, s, vt = np.linalg.svd(v, full_matrices=False)
    with np.errstate(divide="ignore"):
        inv_s2 = np.where(s > 0, 1.0 / s**2, np.inf)
    cov = (vt.T * inv_s2) @ vt * noise_nT**2 / samples
    sig = np.sqrt(np.diag(cov))
    out = {}
    for i, n in enumerate(free):
        out[PARAM_KEYS[n]] = float(np.degrees(sig[i]) if n in ("alpha", "beta", "gamma") else sig[i])
    return ErrorBudget(free, v, sv, cond, cov, out, float(noise_nT), samples, float(current_A),
                       tuple(float(x) for x in np.asarray(attitude_deg, dtype=float)))


CoilFieldFn = Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], NDArray[np.float64]]]


def budget_for_profile(profile: object = "selene-lmag", current_A: float = 2.0, noise_nT: float | None = None,
                       samples: float = 1, free: Sequence[str] = DEFAULT_FREE,
                       attitude_deg: ArrayLike | None = None, coils: Sequence[str] | None = None) -> ErrorBudget:
    """:func:`error_budget` for an instrument profile's coils, nominal position and attitude.

    Parameters
    ----------
    profile : str, path or InstrumentProfile
        The instrument (default ``selene-lmag``).
    current_A : float
        Coil current, A (must not exceed the coils' ``max_current_A``).
    noise_nT : float, optional
        Per-component noise; default the profile's ``noise_level_nT`` (Table 1: 0.1 nT).
        The paper's eqs. (24)-(27) follow from :data:`PAPER_NOISE_NT`.
    samples, free : see :func:`error_budget`
    attitude_deg : array_like, shape (3,), optional
        Nominal attitude; default the profile's.
    coils : sequence of str, optional
        Coil names (default all of the profile's, in sorted order).

    Raises
    ------
    InputError
        A profile without ``[coils]`` or ``[mounting]``, a current above a coil's limit, or a bad
        noise/sample value (a profile without ``noise_level_nT`` needs ``noise_nT``).
    """
    prof = resolve_profile(profile).require("coils", "mounting", command="inflight budget")
    names = tuple(coils) if coils is not None else tuple(sorted(prof.coils))
    for c in names:
        lim = prof.coils[c].max_current_A
        if abs(current_A) > lim * (1 + 1e-12):
            raise InputError("--current", None, f"at most coil {c}'s limit of {lim:g} A", f"{current_A:g} A",
                             "the profile's coils.<name>.max_current_A")
    if noise_nT is None:
        if prof.noise_level_nT is None:
            raise InputError("--noise-nT", None, f"a noise level (the profile {prof.name!r} has no noise_level_nT)",
                             "none given")
        noise_nT = prof.noise_level_nT
    fns = coil_fields(prof, names)
    r0 = np.asarray(prof.position_m, dtype=float)
    bs, gs = [], []
    for c in names:
        b, g = fns[c](r0[None, :])
        bs.append(b[0])
        gs.append(g[0])
    att = prof.attitude_deg if attitude_deg is None else attitude_deg
    return error_budget(bs, gs, att, free, noise_nT, samples, current_A)
