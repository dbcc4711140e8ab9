"""pytest configuration for the doctests of ``src/fluxcal`` (``pytest --doctest-modules src/fluxcal``).

Not part of the installed package. Doctests run headless (matplotlib's Agg backend) with NumPy's
default print options, so that their expected output does not depend on the machine.
"""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")


@pytest.fixture(autouse=True)
def _doctest_defaults(doctest_namespace: dict) -> None:
    np.set_printoptions(precision=8, suppress=False, legacy=False)
    doctest_namespace["np"] = np
