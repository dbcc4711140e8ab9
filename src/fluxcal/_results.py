"""What every result class shares: covariance elements looked up by parameter name.

A fit result holds its estimates as an array with a list of parameter names and a covariance
matrix in the same order; :func:`covariance_by_name` is the one lookup they all use.

Examples
--------
>>> import numpy as np
>>> cov = np.array([[4.0, 1.0], [1.0, 9.0]])
>>> covariance_by_name(["x", "y"], cov, "x", "y")
1.0
>>> covariance_by_name(["x", "y"], cov, "y")
9.0
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["covariance_by_name"]


def covariance_by_name(names: Sequence[str], covariance: np.ndarray, a: str, b: str | None = None) -> float:
    """Covariance element of parameters ``a`` and ``b`` (the variance of ``a`` when ``b`` is omitted).

    Parameters
    ----------
    names : sequence of str
        Parameter names, in the order of the covariance's rows and columns.
    covariance : ndarray, shape (K, K)
        Covariance matrix, in the units of the parameters (squared).
    a, b : str
        Parameter names.

    Raises
    ------
    KeyError
        A name that is not a parameter (the message lists the parameters).
    """
    names = list(names)
    try:
        i, j = names.index(a), names.index(a if b is None else b)
    except ValueError:
        raise KeyError(f"no parameter {a if a not in names else b!r}; parameters: {', '.join(names)}") from None
    return float(np.asarray(covariance)[i, j])
