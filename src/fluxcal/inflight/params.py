"""The six alignment parameters of eq. (17) and the ``--free`` selection.

Internally angles are radians and offsets metres, in the order ``(Δα, Δβ, Δγ, Δx, Δy, Δz)``;
files use the contract's keys ``alpha_deg, beta_deg, gamma_deg, dx_m, dy_m, dz_m``.
"""

from __future__ import annotations

from fluxcal.errors import InputError

__all__ = ["ALL_PARAMS", "DEFAULT_FREE", "PARAM_KEYS", "parse_free"]

#: Internal parameter names, in the order of eq. (17).
ALL_PARAMS: tuple[str, ...] = ("alpha", "beta", "gamma", "dx", "dy", "dz")
#: The contract's JSON keys of each parameter (degrees and metres).
PARAM_KEYS: dict[str, str] = {"alpha": "alpha_deg", "beta": "beta_deg", "gamma": "gamma_deg",
                              "dx": "dx_m", "dy": "dy_m", "dz": "dz_m"}
#: The reduced problem of eqs. (20)-(23): Δy fixed at the nominal position.
DEFAULT_FREE: tuple[str, ...] = ("alpha", "beta", "gamma", "dx", "dz")

_ALIASES = {"a": "alpha", "alpha": "alpha", "b": "beta", "beta": "beta", "g": "gamma", "gamma": "gamma",
            "x": "dx", "dx": "dx", "y": "dy", "dy": "dy", "z": "dz", "dz": "dz"}


def parse_free(text: str | None, option: str = "--free") -> tuple[str, ...]:
    """Parse a ``--free`` list such as ``"a,b,g,x,z"`` into internal names, in canonical order.

    Accepts the letters ``a b g x y z`` or the names ``alpha beta gamma dx dy dz``.
    ``None`` gives :data:`DEFAULT_FREE`.

    Raises
    ------
    InputError
        Unknown or repeated names, or an empty list.
    """
    if text is None:
        return DEFAULT_FREE
    parts = [p.strip().lower() for p in str(text).split(",") if p.strip()]
    if not parts:
        raise InputError(option, None, "a comma-separated list of a,b,g,x,y,z", repr(text))
    names = []
    for p in parts:
        if p not in _ALIASES:
            raise InputError(option, None, "parameters among a,b,g,x,y,z (or alpha,beta,gamma,dx,dy,dz)",
                             repr(p), "for example --free a,b,g,x,z")
        if _ALIASES[p] in names:
            raise InputError(option, None, "each parameter once", f"{p!r} repeated")
        names.append(_ALIASES[p])
    return tuple(n for n in ALL_PARAMS if n in names)
