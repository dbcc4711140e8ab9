"""Coil field models against the paper (eqs. 8, 9, 19) and the truncation study of Fig. 8.

Every function returns a frozen result object (or rows of one); the report draws them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fluxcal.coils import CoilModel
from fluxcal.coils.fit import truncation_study
from fluxcal.simulate.coilmap import simulate_coil_map

__all__ = ["NOMINAL", "PAPER", "NominalFieldComparison", "TruncationStudy",
           "nominal_field_comparison", "nominal_field_rows", "run_truncation_study", "truncation_rows"]

#: Printed values of the seed paper (eqs. 8, 9, 19), +2 A, at (11.724, 0, 0) m.
PAPER = {
    "selene-samc-a": {"B": (-1.79, 0.00, -1.27), "F": 2.19,
                      "Q": ((4.569e-1, -9.909e-4, 3.248e-1), (-9.909e-4, -2.280e-1, -1.977e-4),
                            (3.248e-1, -1.977e-4, -2.288e-1))},
    "selene-samc-b": {"B": (1.83, 0.03, -1.31), "F": 2.33},
}
#: The nominal MGF-S position of the paper's section 3.2, spacecraft frame, m.
NOMINAL = (11.724, 0.0, 0.0)


@dataclass(frozen=True)
class NominalFieldComparison:
    """Eqs. (8), (9) and (19) from the Table 9 models against the printed values.

    Attributes
    ----------
    rows : tuple of dict
        ``quantity, unit, paper, ours, difference, agrees`` (to the printed digits) and ``note``.
    position_m : tuple of float
        Where the fields are evaluated, spacecraft frame (m).
    """

    rows: tuple[dict[str, Any], ...]
    position_m: tuple[float, float, float] = NOMINAL

    @property
    def disagreements(self) -> int:
        """Printed values that do not follow from Table 9."""
        return sum(1 for r in self.rows if not r["agrees"])


def nominal_field_rows() -> list[dict[str, Any]]:
    """Eqs. (8), (9) and (19) from Table 9 against the printed values (rows of :class:`NominalFieldComparison`)."""
    rows: list[dict[str, Any]] = []
    for name, eq in (("selene-samc-a", "8"), ("selene-samc-b", "9")):
        m = CoilModel.builtin(name)
        b, g = m.field_and_gradient(np.array(NOMINAL))
        pub = PAPER[name]
        for i, comp in enumerate("xyz"):
            agrees = round(float(b[i]), 2) == pub["B"][i]
            note = "" if agrees else "follows with g_2^0 = +4.2798 (Table 9: -4.2798)"
            rows.append({"quantity": f"eq. ({eq}) B{comp}, {name}", "unit": "nT", "paper": pub["B"][i],
                         "ours": float(b[i]), "difference": float(b[i]) - pub["B"][i], "agrees": agrees,
                         "note": note})
        F = float(np.linalg.norm(b))
        agrees = round(F, 2) == pub["F"]
        f_printed = float(np.linalg.norm(pub["B"]))
        note = "" if agrees else (f"the printed components give F = {f_printed:.2f}" +
                                  (" (printed F is a misprint)" if round(f_printed, 2) != pub["F"] else
                                   "; consistent with g_2^0 = +4.2798"))
        rows.append({"quantity": f"eq. ({eq}) F, {name}", "unit": "nT", "paper": pub["F"], "ours": F,
                     "difference": F - pub["F"], "agrees": agrees, "note": note})
        if "Q" in pub:
            for i in range(3):
                for j in range(3):
                    p = pub["Q"][i][j]
                    ok = f"{g[i, j]:.3e}" == f"{p:.3e}"
                    rows.append({"quantity": f"eq. (19) dB{'xyz'[i]}/d{'xyz'[j]}, {name}", "unit": "nT/m",
                                 "paper": p, "ours": float(g[i, j]), "difference": float(g[i, j]) - p,
                                 "agrees": ok, "note": "" if ok else "follows with g_2^0 = +4.2798"})
    return rows


def nominal_field_comparison() -> NominalFieldComparison:
    """Eqs. (8), (9) and (19) recomputed from the built-in Table 9 models."""
    return NominalFieldComparison(tuple(nominal_field_rows()))


@dataclass(frozen=True)
class TruncationStudy:
    """The truncation study of Fig. 8 on a simulated Fig. 7 map.

    Attributes
    ----------
    rows : tuple of dict
        One per (degree, magnetometer): ``degree, magnetometer, rms_misfit_percent,
        max_misfit_percent, rms_truth_misfit_percent, status`` (percent of |B|).
    truth : str
        The simulated coil (``loops-a``: current loops by Biot–Savart, which carry every degree).
    seed : int
        Seed of the simulation.
    noise_nT : float
        Sensor noise of the simulated map, one sigma per component.
    """

    rows: tuple[dict[str, Any], ...]
    truth: str
    seed: int
    noise_nT: float

    @property
    def degrees(self) -> list[int]:
        """The truncation degrees fitted, ascending."""
        return sorted({int(r["degree"]) for r in self.rows})

    def misfit(self, degree: int, magnetometer: str, key: str = "rms_misfit_percent") -> float | None:
        """One cell of the study (None when that degree could not be fitted)."""
        for r in self.rows:
            if int(r["degree"]) == degree and str(r["magnetometer"]) == magnetometer:
                return r.get(key)
        return None


def truncation_rows(seed: int = 0, max_degree: int = 8, truth: str = "loops-a",
                    noise_nT: float = 0.05) -> list[dict[str, Any]]:
    """The rows of :func:`run_truncation_study`."""
    return list(run_truncation_study(seed, max_degree, truth, noise_nT).rows)


def run_truncation_study(seed: int = 0, max_degree: int = 8, truth: str = "loops-a",
                         noise_nT: float = 0.05) -> TruncationStudy:
    """Simulate a Fig. 7 map of ``truth`` and fit it at degrees 1..``max_degree`` (Fig. 8)."""
    sim = simulate_coil_map(truth, seed=seed, noise_nT=noise_nT)
    rows = truncation_study(sim.map, range(1, max_degree + 1), truth=sim.truth)
    return TruncationStudy(tuple(rows), truth, seed, noise_nT)
