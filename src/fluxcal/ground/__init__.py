"""Ground calibration (section 2.1 of the seed paper): sensitivities A, sensor non-orthogonality Cε and
coil alignment Cδ per range from coil runs in several rotated setups (eqs. 1-6), with identifiability
checks, honest covariances, linearity and the Table 3-6 summary.

Public API
----------
load_campaign(path) -> Campaign
GroundFitter(...).fit(campaign) -> GroundResult;  fit_campaign(campaign, **kw);  fit_range(campaign, r)
analyze_design(ks) -> DesignReport;  require_identifiable(ks, names, where)
PARAM_NAMES, slope_matrices, slope_jacobian (the model of eqs. 1-4)
"""

from fluxcal.ground.campaign import Campaign, RangeData, load_campaign, make_campaign
from fluxcal.ground.fit import GroundFitter, GroundResult, Linearity, RangeFit, fit_campaign, fit_range
from fluxcal.ground.identifiability import DesignReport, analyze_design, require_identifiable
from fluxcal.ground.model import PARAM_NAMES, slope_jacobian, slope_matrices

__all__ = [
    "PARAM_NAMES",
    "Campaign",
    "DesignReport",
    "GroundFitter",
    "GroundResult",
    "Linearity",
    "RangeData",
    "RangeFit",
    "analyze_design",
    "fit_campaign",
    "fit_range",
    "load_campaign",
    "make_campaign",
    "require_identifiable",
    "slope_jacobian",
    "slope_matrices",
]
