"""Everything one calibration report shows, as one frozen object.

:class:`CalibrationResults` holds the contract's documents (RESULT.json, OFFSETS.json,
ALIGNMENT.json, SCALAR.json ...), the result objects of the studies and the provenance. The demo
builds one from its own runs; :func:`load_user_results` builds one from a user's files for
``fluxcal report``. :func:`fluxcal.report.build.build_report` draws it.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from fluxcal import __version__
from fluxcal.calibration.documents import read_json
from fluxcal.experiments.provenance import Provenance, make_provenance
from fluxcal.experiments.requirements import Requirement, requirements_of

if TYPE_CHECKING:
    from fluxcal.coils.model import CoilModel
    from fluxcal.coils.turntable import CoilMap
    from fluxcal.experiments.coils import NominalFieldComparison, TruncationStudy
    from fluxcal.experiments.inflight import BudgetComparison
    from fluxcal.experiments.offsets import OffsetRefit
    from fluxcal.experiments.telemetry import EndToEndAccuracy
    from fluxcal.ground.campaign import Campaign
    from fluxcal.pipeline.l1 import L1Data

__all__ = ["CalibrationResults", "CoilFitView", "load_user_results", "with_requirements"]

PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class CoilFitView:
    """What the report shows of one coil-map fit: its residuals and noise.

    Attributes
    ----------
    residuals_nT : ndarray, shape (N, 3)
        Observed minus fitted field per map sample, lab frame (nT).
    coil_map : CoilMap
        The fitted map.
    degree : int
        Truncation degree.
    noise_sigma_nT : float
        Noise per component used for the sigmas (nT).
    rms_residual_nT : float
        RMS residual per component (nT).
    dof : int
        Degrees of freedom of the fit.
    noise_estimated : bool
        The noise was estimated from the residuals (then χ²/dof is 1 by construction).
    """

    residuals_nT: np.ndarray
    coil_map: CoilMap
    degree: int
    noise_sigma_nT: float
    rms_residual_nT: float
    dof: int
    noise_estimated: bool

    @property
    def chi2_reduced(self) -> float:
        """χ²/dof of the residuals against the noise sigma."""
        r = np.asarray(self.residuals_nT, float)
        return float(np.sum((r / self.noise_sigma_nT) ** 2) / max(self.dof, 1))


@dataclass(frozen=True)
class CalibrationResults:
    """The inputs of one report (every field optional but the provenance).

    Documents are the parsed contract files (dicts with the contract's keys); the other
    fields are result objects of :mod:`fluxcal.experiments`.
    """

    title: str
    provenance: Provenance
    instrument: str = "selene-lmag"
    simulated: bool = False
    ground: dict[str, Any] | None = None
    ground_campaign: Campaign | None = None
    offsets: dict[str, Any] | None = None
    offset_refit: OffsetRefit | None = None
    coil_models: dict[str, CoilModel] = field(default_factory=dict)
    coil_fits: dict[str, CoilFitView] = field(default_factory=dict)
    coil_paper: NominalFieldComparison | None = None
    truncation: TruncationStudy | None = None
    field_map_points: int = 61
    alignment: dict[str, Any] | None = None
    alignment_truth: dict[str, Any] | None = None
    budget: BudgetComparison | None = None
    inflight_offsets: dict[str, Any] | None = None
    scalar: dict[str, Any] | None = None
    l1: L1Data | None = None
    accuracy: EndToEndAccuracy | None = None
    requirements: tuple[Requirement, ...] = ()
    notes: dict[str, str] = field(default_factory=dict)


def with_requirements(res: CalibrationResults) -> CalibrationResults:
    """The same results with the pass/fail overview computed from them."""
    reqs = requirements_of(ground=res.ground, offsets=res.offsets, truncation=res.truncation,
                           alignment=res.alignment, inflight_offsets=res.inflight_offsets, scalar=res.scalar,
                           l1=res.l1, accuracy=res.accuracy)
    return dataclasses.replace(res, requirements=reqs)


def _doc(path: PathLike | None) -> dict[str, Any] | None:
    if path is None:
        return None

    return read_json(path)


def load_user_results(*, ground: PathLike | None = None, ground_campaign: PathLike | None = None,
                      offsets: PathLike | None = None, shield_campaign: PathLike | None = None,
                      sweep: PathLike | None = None, sensitivity: PathLike | None = None,
                      coil_models: Mapping[str, PathLike] | None = None, alignment: PathLike | None = None,
                      budget: bool = False, inflight_offsets: PathLike | None = None,
                      scalar: PathLike | None = None, l1: PathLike | None = None,
                      title: str = "") -> CalibrationResults:
    """Read a user's calibration files into one :class:`CalibrationResults`.

    Every path is optional. The shield campaign and the sweep (for Figs. 5-6) are refitted with
    the settings recorded in OFFSETS.json (:func:`fluxcal.experiments.offsets.refit_for_figures`);
    nothing else is fitted. ``budget`` adds the in-flight error budget beside eqs. 24-27.

    Raises
    ------
    InputError
        A file that cannot be read as what its option says.
    """
    gdoc, odoc, adoc = _doc(ground), _doc(offsets), _doc(alignment)
    camp = None
    if ground_campaign is not None:
        from fluxcal.ground import load_campaign

        camp = load_campaign(ground_campaign)
    refit = None
    if odoc is not None and (shield_campaign is not None or sweep is not None):
        from fluxcal.experiments.offsets import refit_for_figures

        refit = refit_for_figures(odoc, ground, shield_campaign, sweep, _doc(sensitivity))
    models = {}
    for label, p in (coil_models or {}).items():
        from fluxcal.coils.model import CoilModel

        models[label] = CoilModel.from_toml(p, name=label)
    bud = None
    if budget:
        from fluxcal.experiments.inflight import budget_comparison

        bud = budget_comparison()
    l1data = None
    if l1 is not None:
        from fluxcal.pipeline.l1 import read_l1

        l1data = read_l1(l1)
    files: dict[str, PathLike | None] = {"ground result": ground, "ground campaign": ground_campaign,
                                         "offsets": offsets, "shield campaign": shield_campaign, "sweep": sweep,
                                         "sensitivity": sensitivity, "alignment": alignment,
                                         "in-flight offsets": inflight_offsets, "scalar": scalar, "L1": l1}
    files.update({f"coil model {k}": v for k, v in (coil_models or {}).items()})
    settings: dict[str, Any] = {}
    if refit is not None:
        settings["Figs. 5-6 refit"] = refit.settings
    instrument = next((d["instrument"] for d in (gdoc, odoc, adoc) if d and "instrument" in d), "selene-lmag")
    res = CalibrationResults(title or f"fluxcal {__version__}: calibration report", make_provenance(files, {},
                             settings), instrument=str(instrument), ground=gdoc, ground_campaign=camp,
                             offsets=odoc, offset_refit=refit, coil_models=models, alignment=adoc, budget=bud,
                             inflight_offsets=_doc(inflight_offsets), scalar=_doc(scalar), l1=l1data)
    return with_requirements(res)

