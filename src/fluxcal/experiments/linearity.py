"""Monte Carlo of the ground linearity test under an ambient disturbance correlated in time (issue 24).

Perfectly linear (and, for the power, cubically non-linear) campaigns from
:func:`fluxcal.simulate.ground.simulate_ground`, with the disturbance's correlation time set per
case; each range is tested on the level means of the loaded axis as the ground fit does (the
sign-flip test over the repeated runs of each sensor axis,
:func:`fluxcal.ground.linearity.repeated_runs_test`), and for comparison by
:func:`fluxcal.ground.linearity.linearity_test` once with white level errors (the test before issue
24) and once with the errors' correlation in time estimated
(:func:`fluxcal.ground.linearity.correlated_poly_fits`): the least favourable point of its
confidence set referred to the F distribution (``bound``) or to a parametric bootstrap at two nulls
(``bootstrap``, the ground fit's before round 2 and its fallback), or the Wald statistic at the REML
estimate referred to the same bootstrap (``bootstrap-estimate``).  Only the linearity part of the
ground fit runs, so a few hundred campaigns take minutes.

Run ``python -m fluxcal.experiments.linearity [--runs 200] [--methods repeated-runs white]`` for the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fluxcal.ground.campaign import RangeData
from fluxcal.ground.linearity import (
    N_BOOT,
    ROUNDING_VARIANCE,
    LinearityTest,
    correlated_poly_fits,
    first_rows,
    linearity_test,
    repeated_runs_test,
)
from fluxcal.ground.solver import level_means
from fluxcal.simulate.ground import simulate_ground

__all__ = ["METHODS", "LinearityRate", "range_linearity", "linearity_rates"]


#: The methods compared: the sign-flip test over the repeated runs of each sensor axis (the ground
#: fit's, :func:`fluxcal.ground.linearity.repeated_runs_test`), white level errors (before issue 24),
#: the least favourable bound of the correlation's confidence set, that bound referred to a bootstrap
#: at two nulls (the ground fit's before round 2, and its fallback), and the Wald statistic at the
#: REML estimate referred to the same bootstrap (:func:`fluxcal.ground.linearity.correlated_poly_fits`).
METHODS = ("repeated-runs", "white", "bound", "bootstrap", "bootstrap-estimate")


def _range_runs(rd: RangeData, ks: np.ndarray) -> tuple[list, list, list, list[int]]:
    """Level means of the loaded axis per run (setup, coil axis), their acquisition order and noise group."""
    lm = level_means(rd.setup, rd.coil_axis, rd.applied_nT, rd.digits)
    first = first_rows(lm.sample_level, lm.n.size)
    b_runs, y_runs, o_runs, grp = [], [], [], []
    for s in range(ks.shape[0]):
        for j in range(3):
            i = int(np.argmax(np.abs(ks[s][:, j])))
            sel = lm.run == s * 3 + j
            b_runs.append(lm.b[sel])
            y_runs.append(lm.y[sel, i])
            o_runs.append(first[sel])
            grp.append(i)
    return b_runs, y_runs, o_runs, grp


def range_linearity(rd: RangeData, ks: np.ndarray, method: str = "repeated-runs", spec: float = 1e-3,
                    alpha: float = 0.05, quantum: float | None = None,
                    n_boot: int = N_BOOT) -> LinearityTest | None:
    """The linearity test of one range from its samples (as the ground fit runs it).

    Parameters
    ----------
    rd : RangeData
        The range's samples, in acquisition order.
    ks : ndarray, shape (S, 3, 3)
        K of each setup (coil-mirror to sensor-mirror frame); the loaded axis of the run of coil
        axis ``j`` is ``argmax |K[:, j]|``.
    method : {"repeated-runs", "bootstrap", "bootstrap-estimate", "bound", "white"}
        ``"repeated-runs"``: the sign-flip test over the runs of each sensor axis (the ground fit's,
        :func:`~fluxcal.ground.linearity.repeated_runs_test`; ``"bootstrap"`` where the runs cannot
        make it).  Otherwise how the level errors' correlation in time enters
        (:func:`~fluxcal.ground.linearity.correlated_poly_fits`): the least favourable member of the
        correlation's confidence set referred to a parametric bootstrap at two nulls or to the F
        distribution, the Wald statistic at the REML estimate referred to the same bootstrap, or
        none (white errors: the test before issue 24).
    spec, alpha : float
    quantum : float, optional
        Floor of the level-mean variance, digits² (default :data:`~fluxcal.ground.linearity.ROUNDING_VARIANCE`,
        0 for ``"white"``: the test before issue 24).
    n_boot : int
        Bootstrap replicates.

    Returns
    -------
    LinearityTest or None
        None when no run has enough levels.
    """
    if method not in METHODS:
        raise ValueError(f"The 'method' parameter of range_linearity must be one of {METHODS}. Got {method!r} instead.")
    b_runs, y_runs, o_runs, grp = _range_runs(rd, ks)
    if method == "repeated-runs":
        t = repeated_runs_test(b_runs, y_runs, grp, spec=spec, alpha=alpha,
                               quantum=ROUNDING_VARIANCE if quantum is None else float(quantum))
        if t is not None:
            return t
        method = "bootstrap"                          # too few repeated runs: the ground fit's fallback
    correlated = method != "white"
    q = (ROUNDING_VARIANCE if correlated else 0.0) if quantum is None else float(quantum)
    nu, cov, dof, _corr = correlated_poly_fits(b_runs, y_runs, o_runs, grp, correlated=correlated, quantum=q,
                                               method=method if correlated else "bootstrap", alpha=alpha,
                                               n_boot=n_boot)
    use = [k for k in range(len(nu)) if nu[k].size]
    if not use or len({nu[k].size for k in use}) != 1:
        return None
    dof_test = float(min(dof[k] for k in use))
    return linearity_test(np.array([nu[k] for k in use]), np.array([cov[k] for k in use]), max(dof_test, 1.0),
                          spec=spec, alpha=alpha)


@dataclass(frozen=True)
class LinearityRate:
    """Rates over the campaigns of one case (correlation time, non-linearity), per method and range.

    Attributes
    ----------
    tau_s : float
        Correlation time of the ambient disturbance, s.
    nonlinearity : float
        Simulated relative cubic non-linearity at full applied field (0: linear sensor).
    runs : int
        Campaigns simulated.
    detected : dict of str to dict of int to float
        Per method (:data:`METHODS`), per range: fraction with "non-linearity detected".
    out_of_spec : dict of str to dict of int to float
        Fraction called "out of spec".
    seconds : dict of str to float
        CPU seconds of the tests of each method over all campaigns and ranges.
    detected_any, out_of_spec_any : dict of str to float
        Per method, the fraction of campaigns with the verdict in at least one range (a campaign is
        judged as a whole: "is this sensor linear?").
    """

    tau_s: float
    nonlinearity: float
    runs: int
    detected: dict[str, dict[int, float]]
    out_of_spec: dict[str, dict[int, float]]
    seconds: dict[str, float]
    detected_any: dict[str, float] | None = None
    out_of_spec_any: dict[str, float] | None = None


def linearity_rates(tau_s: float, nonlinearity: float = 0.0, runs: int = 200, seed: int = 0,
                    samples_per_level: int = 16, ranges: list[int] | None = None,
                    profile: str = "selene-lmag", methods: tuple[str, ...] = METHODS, n_boot: int = N_BOOT,
                    **simulate: object) -> LinearityRate:
    """Seeded Monte Carlo of the detection and out-of-spec rates of one case.

    Parameters
    ----------
    tau_s : float
        Disturbance correlation time, s (the simulator's default 0.5 nT amplitude).
    nonlinearity : float
        Relative cubic non-linearity of every axis at full applied field.
    runs : int
        Campaigns (seeds ``seed … seed + runs − 1``).
    samples_per_level : int
        Samples per level (32 Hz; small keeps the study fast; the settling gap of 5 s is kept).
    ranges : list of int, optional
        Default all ranges of the profile.
    methods : tuple of str
        Subset of :data:`METHODS`, all tested on the same campaigns.
    n_boot : int
        Bootstrap replicates (the test's size does not depend on it when ``(n_boot + 1) alpha`` is an
        integer; fewer cost less power than time).
    **simulate
        Further settings of :func:`~fluxcal.simulate.ground.simulate_ground` (e.g. ``noise_nT``).

    Returns
    -------
    LinearityRate
    """
    import time

    det: dict[str, dict[int, int]] = {m: {} for m in methods}
    oos: dict[str, dict[int, int]] = {m: {} for m in methods}
    sec = dict.fromkeys(methods, 0.0)
    det_any = dict.fromkeys(methods, 0)
    oos_any = dict.fromkeys(methods, 0)
    for s in range(seed, seed + runs):
        camp = simulate_ground(profile, seed=s, ranges=ranges, samples_per_level=samples_per_level,
                               disturbance_tau_s=tau_s, nonlinearity=nonlinearity,
                               **simulate).campaign()  # type: ignore[arg-type]
        hit_d = dict.fromkeys(methods, False)
        hit_o = dict.fromkeys(methods, False)
        for r, rd in camp.ranges.items():
            for m in methods:
                t0 = time.process_time()
                t = range_linearity(rd, camp.ks, method=m, n_boot=n_boot)
                sec[m] += time.process_time() - t0
                det[m][r] = det[m].get(r, 0) + int(t is not None and t.detected)
                oos[m][r] = oos[m].get(r, 0) + int(t is not None and t.out_of_spec)
                hit_d[m] |= bool(t is not None and t.detected)
                hit_o[m] |= bool(t is not None and t.out_of_spec)
        for m in methods:
            det_any[m] += hit_d[m]
            oos_any[m] += hit_o[m]

    def rate(cnt: dict[int, int]) -> dict[int, float]:
        return {r: v / runs for r, v in sorted(cnt.items())}

    return LinearityRate(tau_s, nonlinearity, runs, {m: rate(det[m]) for m in methods},
                         {m: rate(oos[m]) for m in methods}, sec, {m: det_any[m] / runs for m in methods},
                         {m: oos_any[m] / runs for m in methods})


def _main() -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--samples-per-level", type=int, default=16)
    ap.add_argument("--nonlinearity", type=float, nargs="*", default=[0.0, 1e-3, 1e-2])
    ap.add_argument("--tau", type=float, nargs="*", default=[1.0, 10.0, 60.0])
    ap.add_argument("--ranges", type=int, nargs="*", default=None)
    ap.add_argument("--methods", nargs="*", default=list(METHODS), choices=METHODS)
    ap.add_argument("--n-boot", type=int, default=N_BOOT)
    a = ap.parse_args()
    ms = tuple(a.methods)
    print("tau_s  nonlin  range  " + "  ".join(f"detected({m})" for m in ms) + "  "
          + "  ".join(f"out-of-spec({m})" for m in ms), flush=True)
    for nl in a.nonlinearity:
        for tau in a.tau:
            res = linearity_rates(tau, nl, runs=a.runs, seed=a.seed, samples_per_level=a.samples_per_level,
                                  ranges=a.ranges, methods=ms, n_boot=a.n_boot)
            for r in res.detected[ms[0]]:
                cells = [f"{res.detected[m][r]:{len(m) + 10}.3f}" for m in ms]
                cells += [f"{res.out_of_spec[m][r]:{len(m) + 13}.3f}" for m in ms]
                print(f"{tau:5g}  {nl:6.0e}  {r:5d}  " + "  ".join(cells), flush=True)
            print("# campaigns with some range detected / out of spec: " + ", ".join(
                f"{m} {res.detected_any[m]:.3f} / {res.out_of_spec_any[m]:.3f}" for m in ms  # type: ignore[index]
            ), flush=True)
            print("# CPU s per range test: " + ", ".join(
                f"{m} {res.seconds[m] / (res.runs * len(res.detected[m])):.3f}" for m in ms), flush=True)


if __name__ == "__main__":
    _main()
