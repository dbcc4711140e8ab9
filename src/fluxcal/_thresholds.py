"""Condition-number thresholds, one constant per meaning, used by every fitter.

Every threshold here only *warns* (:class:`fluxcal.errors.IllConditionedWarning`) and marks the
result's status; none refuses a fit (a design that cannot determine its parameters is refused by
rank, :class:`fluxcal.errors.IdentifiabilityError`, not by a condition number).

The condition number is always the ratio of the largest to the smallest singular value of the
matrix named in each constant's docstring, after the columns are scaled to unit norm (or to the
parameter's magnitude), so that it measures the geometry of the design and not the units of the
parameters.
"""

from __future__ import annotations

__all__ = ["ILL_CONDITIONED_ALIGNMENT", "ILL_CONDITIONED_COILS", "ILL_CONDITIONED_DESIGN",
           "ILL_CONDITIONED_NORMAL"]

#: Column-normalised design matrix or Jacobian J of a linear or Gauss-Newton fit (offsets
#: :func:`fluxcal.offsets.fit_offsets`, scalar calibration :func:`fluxcal.natural.fit_scalar`):
#: above cond(J) = 1e6 a relative error ε in the data can move the estimates by up to 1e6 ε
#: relative to their size.
ILL_CONDITIONED_DESIGN = 1e6

#: The same meaning as :data:`ILL_CONDITIONED_DESIGN` for a fit that forms the normal matrix
#: JᵀJ (ground slopes fit, :func:`fluxcal.ground.fit_ground`): cond(JᵀJ) = cond(J)², so 1e12.
ILL_CONDITIONED_NORMAL = ILL_CONDITIONED_DESIGN ** 2

#: Column-scaled spherical-harmonic design matrix of a coil-field fit (:mod:`fluxcal.coils.fit`).
#: Solid harmonics of different degree n scale as r^n over the mapped volume, so a higher-degree
#: design is worse conditioned than :data:`ILL_CONDITIONED_DESIGN` allows for a well-posed map; 1e8
#: (the coil fitter's value, kept) flags a degree the map cannot carry.
ILL_CONDITIONED_COILS = 1e8

#: Jacobian of the in-flight alignment fit (:func:`fluxcal.inflight.fit_alignment`, eq. 17 of the
#: seed paper): the paper's 6-parameter problem has V ~2400 with y barely determined, the
#: 5-parameter default a few tens; 1000 separates the two.
ILL_CONDITIONED_ALIGNMENT = 1000.0
