"""Zero offsets and temperature dependence (section 2.2 of the seed paper).

* :func:`fit_offsets` — least squares over any set of shield orientations: offset (sensor
  frame), the shield's residual field (shield frame) and optional per-axis temperature slopes
  with a t test of significance; the paper's average of four readings is a special case.
* :func:`sensitivity_vs_temperature` — relative sensitivity per axis against temperature
  (Fig. 6) and the automatic diagnosis *gain change vs rotation of the sensor*.
* :mod:`fluxcal.offsets.campaign` — CONTRACT §2 files and OFFSETS.json.
"""

from fluxcal.offsets.campaign import (
    RangeOffsets,
    Sensitivities,
    ShieldCampaign,
    SweepCampaign,
    analyse_sweep,
    fit_shield_campaign,
    load_sensitivities,
    offsets_document,
    read_sensitivity_models,
    read_shield_campaign,
    read_sweep_campaign,
    sweep_document,
)
from fluxcal.offsets.fit import OffsetFit, fit_offsets
from fluxcal.offsets.model import (
    PARAM_NAMES,
    assign_blocks,
    block_means,
    design_matrix,
    fig4_orientations,
    flip_orientations,
    null_combinations,
    param_names,
    rot180,
)
from fluxcal.offsets.sensitivity import SensitivityTemperatureResult, sensitivity_vs_temperature

__all__ = [
    "PARAM_NAMES",
    "Sensitivities",
    "OffsetFit",
    "RangeOffsets",
    "SensitivityTemperatureResult",
    "ShieldCampaign",
    "SweepCampaign",
    "analyse_sweep",
    "assign_blocks",
    "block_means",
    "design_matrix",
    "fig4_orientations",
    "fit_offsets",
    "fit_shield_campaign",
    "flip_orientations",
    "load_sensitivities",
    "null_combinations",
    "offsets_document",
    "param_names",
    "read_sensitivity_models",
    "read_shield_campaign",
    "read_sweep_campaign",
    "rot180",
    "sensitivity_vs_temperature",
    "sweep_document",
]
