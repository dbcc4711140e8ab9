"""Report pieces of the ground calibration: the Fig. 3 linearity plot and Tables 3-6 ours vs paper.

Figures are matplotlib Figures drawn with the Agg backend (never shown); table rows are lists of
dicts ``{"table", "row", "quantity", "ours", "ours_sigma", "paper", "difference", "difference_sigma"}``
built from a RESULT.json dictionary (:meth:`fluxcal.ground.GroundResult.to_dict`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fluxcal import geometry as geo
from fluxcal._optional import require
from fluxcal.ground.paper import TABLE3_SENSOR_DEG, TABLE4_COIL_DEG, TABLE5_INTERAXIS_DEG, TABLE6_SENSITIVITY
from fluxcal.profile import COIL_ANGLE_KEYS, SENSOR_ANGLE_KEYS

__all__ = ["linearity_figure", "paper_rows", "residual_figure", "table5_conventions"]


def _fig(*args: Any, **kw: Any):
    matplotlib = require("matplotlib", "the report's figures")
    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(*args, **kw)


def linearity_figure(campaign: Any, range_index: int = 1, setup: str | None = None):
    """Fig. 3 of the paper: output M (digits) against applied field B (nT) for one range and setup.

    One panel per coil axis; every sensor axis is drawn, with the straight-line fit of the axis that
    carries the field.  ``campaign`` is a :class:`fluxcal.ground.Campaign`.
    """
    rd = campaign.ranges[range_index]
    name = setup if setup is not None else campaign.setup_names[int(rd.setup[0])]
    s = campaign.setup_names.index(name)
    fig = _fig(figsize=(10, 3.4))
    axs = fig.subplots(1, 3, sharey=True)
    colors = {"x": "tab:blue", "y": "tab:orange", "z": "tab:green"}
    for j, ax in enumerate(axs):
        sel = (rd.setup == s) & (rd.coil_axis == j)
        b = rd.applied_nT[sel]
        for i, a in enumerate("xyz"):
            m = rd.digits[sel, i]
            ax.plot(b, m, ".", ms=3, color=colors[a], label=f"M{a}")
            if len(np.unique(b)) > 1 and np.std(m) > 0:
                coef = np.polyfit(b, m, 1)
                bb = np.linspace(b.min(), b.max(), 2)
                ax.plot(bb, np.polyval(coef, bb), "-", lw=0.8, color=colors[a])
        ax.set_title(f"coil {'xyz'[j]} axis")
        ax.set_xlabel("applied B (nT)")
        ax.grid(alpha=0.3)
    axs[0].set_ylabel("output M (digit)")
    axs[-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)  # outside the data
    fig.suptitle(f"Output M due to input B, range-{range_index}, setup {name} (cf. Fig. 3)")
    fig.tight_layout()
    return fig


def residual_figure(result: dict[str, Any]):
    """Non-linearity of every run against the Table 1 specification (1e-3), per range.

    Points: the larger relative polynomial coefficient ``|ν|`` of each run (deviation from a straight
    line at full field over the reading there), error bars its one sigma; open squares: each sensor
    axis's mean over its repeated runs with the between-run sigma (the repeated-runs test); the
    range's verdict of the calibrated test (:mod:`fluxcal.ground.linearity`: out of spec only above
    1e-3 with significance) in the legend.  Falls back to the max-residual bound for results written before issue 14.
    """
    fig = _fig(figsize=(6, 3.4))
    ax = fig.subplots()
    for k, (r, v) in enumerate(sorted(result["ranges"].items())):
        runs = v.get("linearity", [])
        test = v.get("linearity_test") or {}
        label = f"range-{r}" + (f": {test['verdict']}" if test.get("verdict") else "")
        if runs and all(x.get("poly_coefficients_rel") for x in runs):
            nu = [np.abs(np.asarray(x["poly_coefficients_rel"], float)) for x in runs]
            sg = [np.asarray(x["poly_coefficients_sigma_rel"], float) for x in runs]
            i = [int(np.argmax(a)) for a in nu]
            val = np.array([a[j] for a, j in zip(nu, i)])
            err = np.array([s_[j] for s_, j in zip(sg, i)])
            xs = np.full(len(val), k) + np.linspace(-0.2, 0.2, len(val))
            ax.errorbar(xs, np.maximum(val, 1e-7), yerr=err, fmt="o", ms=4, capsize=2, color=f"C{k}", label=label)
            axes = test.get("axes") or []
            if axes:      # the repeated-runs test: each sensor axis's mean over its runs, the between-run sigma
                nu_a = [np.abs(np.asarray(x_["coefficients_rel"], float)) for x_ in axes]
                sg_a = [np.asarray(x_["coefficients_sigma_rel"], float) for x_ in axes]
                j = [int(np.argmax(a)) for a in nu_a]
                ax.errorbar(np.full(len(axes), k + 0.32), np.maximum([a[i] for a, i in zip(nu_a, j)], 1e-7),
                            yerr=[s_[i] for s_, i in zip(sg_a, j)], fmt="s", ms=5, capsize=2, mfc="none",
                            color=f"C{k}", label="axis means, repeated runs (±1σ)" if k == 0 else None)
        else:
            nl = [x["nonlinearity"] for x in runs]
            ax.semilogy(np.full(len(nl), k) + np.linspace(-0.2, 0.2, len(nl)), nl, "o", ms=4, label=label)
    ax.set_yscale("log")
    ax.axhline(1e-3, color="k", ls="--", lw=0.8, label="spec 1e-3")
    ax.set_xticks(range(len(result["ranges"])), [f"range-{r}" for r in sorted(result["ranges"])])
    ax.set_ylabel("|quadratic or cubic| / reading at full field")
    ax.set_title("Non-linearity per run (±1σ); verdict: above spec with significance only")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)  # outside the data
    fig.tight_layout()
    return fig


def _row(table: str, row: str, q: str, ours: float | None, sig: float | None, paper: float | None) -> dict:
    diff = None if ours is None or paper is None else ours - paper
    return {"table": table, "row": row, "quantity": q, "ours": ours, "ours_sigma": sig, "paper": paper,
            "difference": diff, "difference_sigma": None if diff is None or not sig else diff / sig}


def paper_rows(result: dict[str, Any]) -> list[dict]:
    """Tables 3-6, ours beside the paper's printed values (degrees, nT/digit)."""
    rows = []
    for table, key, skey, names, printed in (
            ("3", "sensor_angles_deg", "sensor_angles_sigma_deg", SENSOR_ANGLE_KEYS, TABLE3_SENSOR_DEG),
            ("4", "coil_angles_deg", "coil_angles_sigma_deg", COIL_ANGLE_KEYS, TABLE4_COIL_DEG)):
        for r, v in sorted(result["ranges"].items()):
            p = printed.get(int(r))
            for i, n in enumerate(names):
                rows.append(_row(table, f"range-{r}", n, v[key][n], v[skey][n], None if p is None else p[i]))
        av = result["average"]
        for i, n in enumerate(names):
            rows.append(_row(table, "average", n, av[key][n], av.get(skey, {}).get(n), printed["avg"][i]))
    sig5 = result.get("interaxis_sigma_deg", {})
    for part in ("sensor", "coil"):
        for i, k in enumerate(("xy", "yz", "zx")):
            rows.append(_row("5", part, k, result["interaxis_deg"][part][k], sig5.get(part, {}).get(k),
                             TABLE5_INTERAXIS_DEG[part][i]))
    for r, v in sorted(result["ranges"].items()):
        p = TABLE6_SENSITIVITY.get(int(r))
        for i, a in enumerate("xyz"):
            rows.append(_row("6", f"range-{r}", f"A{a}", v["sensitivity_nT_per_digit"][a], v["sensitivity_sigma"][a],
                             None if p is None else p[0][i]))
    return rows


def table5_conventions() -> list[dict]:
    """Table 5 recomputed from the printed Table 3-4 averages under several conventions, beside the print.

    Shows that eq. (3)-(4) give sensor (89.70, 89.72, 89.90) and coil (89.88, 89.98, 89.91), that
    rows-vs-columns, the dual basis and the per-range mean do not reproduce the printed (89.61, 89.73,
    89.89) / (89.84, 89.98, 89.97) either.
    """
    def ang(m: np.ndarray) -> list[float]:
        return [float(np.degrees(geo.angle_between(m[a], m[b]))) for a, b in ((0, 1), (1, 2), (2, 0))]

    def mats(t3: list[float], t4: list[float]) -> tuple[np.ndarray, np.ndarray]:
        return (geo.c_epsilon(np.radians(t3[:3]), np.radians(t3[3:])),
                geo.c_delta(np.radians(t4[:3]), np.radians(t4[3:])))

    ce, cd = mats(TABLE3_SENSOR_DEG["avg"], TABLE4_COIL_DEG["avg"])
    out = [{"convention": "printed Table 5", "sensor": TABLE5_INTERAXIS_DEG["sensor"],
            "coil": TABLE5_INTERAXIS_DEG["coil"]},
           {"convention": "eq. 3 rows / eq. 4 columns of the averages", "sensor": ang(ce), "coil": ang(cd.T)},
           {"convention": "columns of Cε / rows of Cδ", "sensor": ang(ce.T), "coil": ang(cd)},
           {"convention": "dual basis (inverse matrices)", "sensor": ang(np.linalg.inv(ce).T),
            "coil": ang(np.linalg.inv(cd))}]
    for sel in ((1, 2, 3), (0, 1, 2, 3)):
        s, c = [], []
        for r in sel:
            e, d = mats(TABLE3_SENSOR_DEG[r], TABLE4_COIL_DEG[r])
            s.append(ang(e))
            c.append(ang(d.T))
        out.append({"convention": f"mean of per-range angles, ranges {sel}",
                    "sensor": np.mean(s, axis=0).tolist(), "coil": np.mean(c, axis=0).tolist()})
    return out
