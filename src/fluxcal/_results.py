"""What every result class shares: covariance elements looked up by parameter name, and the
acceptance limit of a reduced χ².

A fit result holds its estimates as an array with a list of parameter names and a covariance
matrix in the same order; :func:`covariance_by_name` is the one lookup they all use.
:func:`chi2_limit` is the upper acceptance of a fit's χ²/dof that the results report beside it.

Examples
--------
>>> import numpy as np
>>> cov = np.array([[4.0, 1.0], [1.0, 9.0]])
>>> covariance_by_name(["x", "y"], cov, "x", "y")
1.0
>>> covariance_by_name(["x", "y"], cov, "y")
9.0
>>> round(chi2_limit(200), 3)
1.3
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["chi2_limit", "covariance_by_name"]


def chi2_limit(dof: float, n_sigma: float = 3.0) -> float:
    """Upper acceptance of a reduced χ² with ``dof`` degrees of freedom: ``1 + n_sigma √(2/dof)``.

    χ²/dof of a fit whose model and noise are right has mean 1 and variance 2/dof; a value above this
    limit is ``n_sigma`` standard deviations too large (a model error, or noise underestimated).

    Parameters
    ----------
    dof : float
        Degrees of freedom (values below 1 count as 1).
    n_sigma : float
        Standard deviations of the reduced χ² above its mean (3 by default).

    Examples
    --------
    >>> round(chi2_limit(12), 3)
    2.225
    """
    return 1.0 + n_sigma * math.sqrt(2.0 / max(float(dof), 1.0))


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
