"""Hypothesis strategies for the zero-offset area."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from fluxcal.geometry import rotation

angle = st.floats(-np.pi, np.pi, allow_nan=False, allow_infinity=False)
half = st.floats(-1.4, 1.4, allow_nan=False, allow_infinity=False)
rotations = st.tuples(angle, half, angle).map(lambda t: rotation(*t))
field3 = st.lists(st.floats(-5.0, 5.0, allow_nan=False), min_size=3, max_size=3).map(np.array)
