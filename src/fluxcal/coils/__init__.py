"""Coil field models: the spherical-harmonic potential of eq. (7) for calibration coils (SAM-C).

Public interface
----------------
:class:`CoilModel`
    Gauss coefficients with ``from_toml``/``builtin``/``to_toml`` and the analytic
    ``potential``, ``field`` and ``field_and_gradient`` (Cartesian coil frame, metres, nT, nT/m).
:func:`load_coil_model`, :func:`builtin_coil_models`
    A built-in model name (``selene-samc-a``, ``selene-samc-b``) or a path.
:mod:`fluxcal.coils.sh`
    The pure kernels (synthesis and design matrix); :mod:`fluxcal.coils._fast` the fused
    numba kernel behind ``method="fast"``.
:class:`CoilMap`
    A turntable map (CONTRACT §3 MAP.toml + map.csv).
:func:`fit_coil_model`, :class:`CoilFit`, :func:`truncation_study`
    Linear least-squares Gauss coefficients from a map, with covariance; Fig. 8.
:class:`LoopCoil`, :class:`CurrentLoop`, :func:`samc_loop_coil`
    Physical coils (Biot–Savart), carrying every degree.
"""

from fluxcal.coils.fit import CoilFit, fit_coil_model, pair_differences, truncation_study
from fluxcal.coils.loops import CurrentLoop, LoopCoil, loop_field, samc_loop_coil
from fluxcal.coils.model import CoilModel, builtin_coil_models, load_coil_model
from fluxcal.coils.turntable import CoilMap

__all__ = [
    "CoilFit",
    "CoilMap",
    "CoilModel",
    "CurrentLoop",
    "LoopCoil",
    "builtin_coil_models",
    "fit_coil_model",
    "load_coil_model",
    "loop_field",
    "pair_differences",
    "samc_loop_coil",
    "truncation_study",
]
