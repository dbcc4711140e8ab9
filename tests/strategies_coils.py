"""Hypothesis strategies and helpers shared by the coil-model tests."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from fluxcal.coils import CoilModel


def random_model(rng: np.random.Generator, degree: int, radius: float = 2.1, current: float = 2.0,
                 scale: float = 100.0) -> CoilModel:
    """A full model to ``degree`` with coefficients ~ N(0, scale / n²) nT."""
    n, m = [], []
    for i in range(1, degree + 1):
        for j in range(i + 1):
            n.append(i)
            m.append(j)
    n_arr, m_arr = np.array(n), np.array(m)
    g = rng.normal(size=n_arr.size) * scale / n_arr**2
    h = rng.normal(size=n_arr.size) * scale / n_arr**2 * (m_arr > 0)
    return CoilModel("random", radius, current, n_arr, m_arr, g, h)


def random_points(rng: np.random.Generator, count: int, rmin: float = 0.5, rmax: float = 15.0) -> np.ndarray:
    """Points with isotropic directions and radii uniform in [rmin, rmax] m."""
    v = rng.normal(size=(count, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v * rng.uniform(rmin, rmax, size=(count, 1))


seeds = st.integers(0, 2**32 - 1)
degrees = st.integers(1, 13)
