"""fluxcal: end-to-end calibration of spacecraft vector fluxgate magnetometers.

The package is organised by role: :mod:`fluxcal.geometry` (Cε, Cδ, R),
:mod:`fluxcal.profile` (instrument profiles), :mod:`fluxcal.coils` (coil field models),
:mod:`fluxcal.ground` (ground calibration), :mod:`fluxcal.offsets` (zero offsets and
temperature), :mod:`fluxcal.inflight` (SAM-C alignment), :mod:`fluxcal.pipeline`
(telemetry to calibrated field), :mod:`fluxcal.natural` (natural-field calibration),
:mod:`fluxcal.simulate` (simulators), :mod:`fluxcal.report` and :mod:`fluxcal.cli`.
"""

from typing import TYPE_CHECKING, Any

from fluxcal.errors import FluxcalError, IdentifiabilityError, InputError

if TYPE_CHECKING:
    from fluxcal.profile import InstrumentProfile, load_profile

__version__ = "0.1.0"  # the one place: pyproject.toml reads it (dynamic version); CHANGELOG.md lists it


def __getattr__(name: str) -> Any:
    """``InstrumentProfile`` and ``load_profile`` on first use: ``import fluxcal`` (and ``fluxcal --help``)
    stays free of numpy."""
    if name in ("InstrumentProfile", "load_profile"):
        from fluxcal import profile

        return getattr(profile, name)
    raise AttributeError(f"module 'fluxcal' has no attribute {name!r}")

__all__ = [
           "FluxcalError",
           "IdentifiabilityError",
           "InputError",
           "InstrumentProfile",
           "__version__",
           "load_profile",
]
