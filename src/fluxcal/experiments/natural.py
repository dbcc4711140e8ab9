"""Monte Carlo of in-flight offset accuracy (natural-field calibration, Davis-Smith family).

The rows are drawn by :func:`fluxcal.report.natural.figure_accuracy` and
:func:`fluxcal.report.natural.format_accuracy_markdown`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fluxcal.errors import InputError
from fluxcal.natural.davis_smith import estimate_offsets
from fluxcal.simulate.solarwind import simulate_solar_wind

__all__ = ["accuracy_table"]


def accuracy_table(compressibilities: tuple[float, ...] = (0.0, 0.02, 0.05, 0.1),
                   intervals_s: tuple[float, ...] = (300.0, 900.0, 1800.0, 3600.0),
                   methods: tuple[str, ...] = ("belcher", "davis-smith"), runs: int = 30,
                   hours: float = 12.0, rate_Hz: float = 1.0, max_compressibility: float = 0.25,
                   rotation: float = 0.6, min_rotation: float = 0.1, seed: int = 0) -> list[dict[str, Any]]:
    """Seeded Monte Carlo of in-flight offset accuracy against interval length and compressibility.

    Each run simulates ``hours`` of 1 Hz solar wind (5 nT, angular amplitude ``rotation``, 0.05 nT
    noise, 300 s correlation time, offsets (0.8, −0.5, 1.2) nT) and estimates the offsets.

    Returns
    -------
    list of dict
        ``method, compressibility, interval_s, runs, failed, intervals_used, rms_error_nT,
        mean_sigma_nT, z_std, within_3sigma, hours_for_0.1nT`` — the last scales the rms error as
        ``1/sqrt(duration)`` to the data volume that gives 0.1 nT (rms over the three axes).
    """
    rows = []
    for method in methods:
        for c in compressibilities:
            for t in intervals_s:
                err, sig, used, failed = [], [], [], 0
                for k in range(runs):
                    sw = simulate_solar_wind(duration_s=hours * 3600, rate_Hz=rate_Hz, compressibility=c,
                                             rotation=rotation, seed=seed + 7919 * k + int(1000 * c))
                    try:
                        r = estimate_offsets(sw.seconds, sw.b_meas, t, method=method, min_rotation=min_rotation,
                                             max_compressibility=max_compressibility)
                    except InputError:
                        failed += 1
                        continue
                    err.append(r.offset_nT - sw.offset_nT)
                    sig.append(r.sigma_nT)
                    used.append(r.intervals_used)
                e, s = np.array(err), np.array(sig)
                rms = float(np.sqrt(np.mean(e ** 2))) if e.size else float("nan")
                z = e / s if e.size else np.array([np.nan])
                rows.append({
                    "method": method, "rotation": rotation, "compressibility": c, "interval_s": t, "runs": runs,
                    "failed": failed,
                    "intervals_used": float(np.mean(used)) if used else 0.0,
                    "rms_error_nT": rms, "mean_sigma_nT": float(np.mean(s)) if s.size else float("nan"),
                    "z_std": float(np.std(z)), "within_3sigma": float(np.mean(np.abs(z) < 3)),
                    "hours_for_0.1nT": hours * (rms / 0.1) ** 2 if e.size else float("nan"),
                })
    return rows
