"""The in-flight alignment's error budget against the paper (eqs. 24-27) and its Monte Carlo.

:func:`budget_comparison` recomputes the condition numbers and eqs. (24)-(27) and tests which
noise assumption reproduces the printed errors; :func:`background_leakage_rows` measures how a
natural-field variation leaks into the separated coil signal; :func:`error_vs_events_study` is the
1/√N Monte Carlo of the joint fit (its end-to-end run with figures: :func:`fluxcal.capability.inflight_capability`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fluxcal.inflight import (
    ALL_PARAMS,
    DEFAULT_FREE,
    PAPER_NOISE_NT,
    budget_for_profile,
    coil_fields,
    events_from_columns,
    fit_groups,
    separate_runs,
)
from fluxcal.profile import load_profile
from fluxcal.simulate.samc import samc_waveform, simulate_samc

__all__ = ["NOISE_CANDIDATES", "PAPER", "BudgetComparison", "background_leakage_rows", "budget_comparison",
           "budget_rows", "error_vs_events_study", "noise_candidate_rows"]

#: Printed values of section 3.3 of the seed paper.
PAPER: dict[str, Any] = {
    "condition_number_6": 2400.0, "condition_number_5": 17.0,
    "eq24_25": {"dx_m": 8.8e-2, "dz_m": 3.7e-1, "alpha_deg": 1.59, "beta_deg": 3.86, "gamma_deg": 2.22},
    "eq26_27": {"dx_m": 4.0e-3, "dz_m": 1.6e-2, "alpha_deg": 6.9e-2, "beta_deg": 1.8e-1, "gamma_deg": 1.0e-1},
}

#: Candidate noise assumptions for eqs. (24)-(25), nT per component.
NOISE_CANDIDATES: dict[str, float] = {
    "0.1 nT (Table 1 noise level)": 0.1,
    "0.1/sqrt(2) nT (0.1 nT readings, +I/-I pair averaged)": 0.1 / np.sqrt(2),
    "0.1/sqrt(3) nT (0.1 nT as the noise vector length)": 0.1 / np.sqrt(3),
    "0.05 nT (calibration-coil accuracy)": 0.05,
    "0.002 nT (range-0 resolution)": 0.002,
}

_UNITS = {"dx_m": "m", "dz_m": "m", "alpha_deg": "deg", "beta_deg": "deg", "gamma_deg": "deg"}



@dataclass(frozen=True)
class BudgetComparison:
    """Condition numbers and eqs. (24)-(27), ours beside the printed values.

    Attributes
    ----------
    rows : tuple of dict
        ``quantity, unit, paper, ours, ratio, agrees`` (within the printed rounding + 1 %), ``note``.
    noise_candidates : tuple of dict
        ``assumption, noise_nT, max_rel_deviation, reproduces`` for each candidate noise level.
    implied_noise_nT : dict of str to float
        The per-component noise each printed value of eqs. (24)-(25) implies (nT).
    noise_nT : float
        The noise per component used for the rows (nT, one sigma).
    """

    rows: tuple[dict[str, Any], ...]
    noise_candidates: tuple[dict[str, Any], ...]
    implied_noise_nT: dict[str, float]
    noise_nT: float


def budget_comparison(noise_nT: float | None = None) -> BudgetComparison:
    """The error budget of the linearized inversion at the nominal attitude with the Table 9 models."""
    cand = noise_candidate_rows()
    implied = dict(cand[0]["implied_noise_nT"]) if cand else {}
    return BudgetComparison(tuple(budget_rows(noise_nT)),
                            tuple({k: v for k, v in r.items() if k != "implied_noise_nT"} for r in cand),
                            implied, PAPER_NOISE_NT if noise_nT is None else noise_nT)


def _half_ulp(paper: float) -> float:
    """Half a unit in the last printed digit of ``paper`` (as printed with its significant digits)."""
    mant, exp = f"{paper:.6e}".split("e")
    digits = mant.rstrip("0").rstrip(".").replace("-", "").replace(".", "")
    return 0.5 * 10 ** (int(exp) - max(len(digits) - 1, 0))


def _agrees(ours: float, paper: float) -> bool:
    """Within rounding of the printed digits plus 1 % (our Table 9 field differs ~1 % from eq. 19)."""
    return abs(ours - paper) <= _half_ulp(paper) + 0.01 * abs(paper)


def budget_rows(noise_nT: float | None = None) -> list[dict[str, Any]]:
    """Condition numbers and eqs. (24)-(27), ours against the printed values.

    Parameters
    ----------
    noise_nT : float, optional
        Per-component noise (default :data:`fluxcal.inflight.PAPER_NOISE_NT`, 0.1/√2 nT).

    Returns
    -------
    list of dict
        ``quantity, unit, paper, ours, ratio, agrees`` (within the printed rounding + 1 %) and ``note``.
    """
    s = PAPER_NOISE_NT if noise_nT is None else noise_nT
    rows: list[dict[str, Any]] = []
    for g in (0.0, 45.0):
        for n, free, key in ((6, ALL_PARAMS, "condition_number_6"), (5, DEFAULT_FREE, "condition_number_5")):
            c = budget_for_profile(current_A=2.0, free=free, attitude_deg=(0, 0, g)).condition_number
            p = PAPER[key]
            rows.append({"quantity": f"condition number, {n} parameters, gamma={g:g} deg", "unit": "",
                         "paper": p, "ours": c, "ratio": c / p, "agrees": abs(c / p - 1) < 0.02,
                         "note": "'about'; Table 9 models, 2.0 A, alpha=beta=0"})
    b1 = budget_for_profile(current_A=2.0, noise_nT=s, samples=1).sigma
    b2 = budget_for_profile(current_A=2.6, noise_nT=s, samples=288).sigma
    for eq, b, key, note in (("24-25", b1, "eq24_25", "one measurement, 2.0 A"),
                             ("26-27", b2, "eq26_27", "one set: 2.6 A (1/1.3), 288 samples (1/sqrt 288)")):
        for k, p in PAPER[key].items():
            ok = _agrees(b[k], p)
            extra = ""
            if not ok and key == "eq26_27":
                extra = f"; eq. 25 x 1/(1.3 sqrt 288) = {PAPER['eq24_25'][k] / (1.3 * np.sqrt(288)):.3g}: misprint"
            rows.append({"quantity": f"eq. {eq} sigma {k}", "unit": _UNITS[k], "paper": p, "ours": b[k],
                         "ratio": b[k] / p, "agrees": ok, "note": f"{note}; noise {s:.4f} nT{extra}"})
    return rows


def background_leakage_rows(periods_s: tuple[float, ...] = (1.0, 1 / 3, 2.0, 5.0, 10.0, 30.0, 60.0, 300.0),
                            degree: int = 3, current_A: float = 2.6) -> list[dict[str, Any]]:
    """How a natural-field variation leaks into the separated coil signal (worst phase).

    For a 1 nT sinusoidal variation of the given period during one SAM-C run, the bias of the
    separated field per ampere times the current: the equivalent coil-field error in nT per nT
    of natural variation.  Power at the 1 Hz drive and its odd harmonics passes almost fully;
    variations slower than about 30 s are absorbed by the background polynomial.
    """
    t, cur = samc_waveform(current_A)
    rows = []
    for p in periods_s:
        worst = 0.0
        for ph in np.linspace(0, 2 * np.pi, 24, endpoint=False):
            b = np.sin(2 * np.pi * t / p + ph)[:, None] * np.ones(3)
            worst = max(worst, abs(float(separate_runs([0], t, cur, b, degree=degree).s[0, 0])))
        rows.append({"period_s": p, "leakage_nT_per_nT": worst * current_A, "degree": degree})
    return rows


def noise_candidate_rows() -> list[dict[str, Any]]:
    """Each candidate noise level against the five printed values of eqs. (24)-(25).

    Returns
    -------
    list of dict
        ``assumption, noise_nT, max_rel_deviation, reproduces`` and the implied noise of each
        printed value (``implied_noise_nT``: printed σ over our σ at 1 nT).
    """
    unit = budget_for_profile(current_A=2.0, noise_nT=1.0, samples=1).sigma
    implied = {k: v / unit[k] for k, v in PAPER["eq24_25"].items()}
    rows = []
    for label, s in NOISE_CANDIDATES.items():
        dev = max(abs(s * unit[k] / v - 1) for k, v in PAPER["eq24_25"].items())
        rows.append({"assumption": label, "noise_nT": s, "max_rel_deviation": dev, "reproduces": dev < 0.015,
                     "implied_noise_nT": implied})
    return rows


def error_vs_events_study(seed: int = 0, n_events: int = 400,
                          group_sizes: tuple[int, ...] = (1, 2, 4, 8, 16, 25)) -> dict[str, Any]:
    """The 1/√N Monte Carlo: joint fits of groups of N events against the eqs. (13)-(23) budget.

    Simulates ``n_events`` SAM-C events of the nominal mast at the Table 1 noise (0.1 nT, no drift, no
    jumps), fits them jointly in consecutive groups of each size N, and compares the rms error of the
    group estimates (against the groups' mean true angles) with the budget's σ for N events.

    Parameters
    ----------
    seed : int
        Seed of the simulated events.
    n_events : int
        Number of events; a multiple of every group size.
    group_sizes : tuple of int
        The N of the groups.

    Returns
    -------
    dict
        ``n`` (the group sizes), ``achieved_deg`` and ``predicted_deg`` ({``alpha_deg``, ``beta_deg``,
        ``gamma_deg``: a list per N}, degrees, one standard deviation), ``effective_samples`` (samples of
        one event at 2.6 A that carry its information).
    """
    if any(n_events % n for n in group_sizes):
        raise ValueError(f"n_events {n_events} is not a multiple of every group size {group_sizes}")
    prof = load_profile("selene-lmag")
    fields = coil_fields(prof)
    mc = simulate_samc(n_events, seed=seed, drift_pp_deg=(0, 0, 0), jump_probability=0.0)
    ev = events_from_columns(mc.columns, prof)
    truth = mc.truth.angles_deg
    achieved: dict[str, list[float]] = {k: [] for k in ("alpha_deg", "beta_deg", "gamma_deg")}
    predicted: dict[str, list[float]] = {k: [] for k in achieved}
    n_eff = float(ev.signals.information.mean() / 2.6**2)
    for n in group_sizes:
        est, _, _ = fit_groups(ev, fields, prof.position_m, np.arange(n_events) // n)
        err = np.degrees(est[:, :3]) - truth.reshape(-1, n, 3).mean(axis=1)
        sigma = budget_for_profile(prof, current_A=2.6, noise_nT=0.1, samples=n_eff * n).sigma
        for i, k in enumerate(achieved):
            achieved[k].append(float(np.sqrt(np.mean(err[:, i] ** 2))))
            predicted[k].append(sigma[k])
    return {"n": list(group_sizes), "achieved_deg": achieved, "predicted_deg": predicted,
            "effective_samples": n_eff}
