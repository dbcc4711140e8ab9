"""In-flight calibration of a spinning spacecraft from the spin (CONTRACT §8).

* :mod:`fluxcal.spin.model` — the model ``m = K s + O`` with ``s = Rz(−φ) B``, the spin phase, the
  per-bin harmonic fits (pure numerics).
* :mod:`fluxcal.spin.fit` — spin-plane offsets, relative gain, non-orthogonality and spin-axis
  pick-up from the spin tones, ``O_z`` from the natural field, honest sigmas, per interval.
* :mod:`fluxcal.spin.gradiometry` — the spacecraft-field factor κ from two sensors on one boom.
"""

from fluxcal.spin._data import SpinData, read_spin_data
from fluxcal.spin.fit import K_NAMES, NAMES, SpinFit, SpinInterval, fit_spin, fit_spin_interval
from fluxcal.spin.gradiometry import Gradiometry, apply_gradiometry, fit_gradiometry
from fluxcal.spin.model import apply_spin, correct_spin, despin, harmonic_bins, k_matrix, spin_frame, unwrap_phase

__all__ = [
    "K_NAMES",
    "NAMES",
    "Gradiometry",
    "SpinData",
    "SpinFit",
    "SpinInterval",
    "apply_gradiometry",
    "apply_spin",
    "correct_spin",
    "despin",
    "fit_gradiometry",
    "fit_spin",
    "fit_spin_interval",
    "harmonic_bins",
    "k_matrix",
    "read_spin_data",
    "spin_frame",
    "unwrap_phase",
]
