"""Monte Carlo of the ground linearity test under an ambient disturbance correlated in time (issue 24).

Perfectly linear (and, for the power, cubically non-linear) campaigns from
:func:`fluxcal.simulate.ground.simulate_ground`, with the disturbance's correlation time set per
case; each range is tested by :func:`fluxcal.ground.linearity.linearity_test` on the level means of
the loaded axis, once with white level errors (the test before issue 24) and once with the errors'
correlation in time estimated (:func:`fluxcal.ground.linearity.correlated_poly_fits`).  Only the
linearity part of the ground fit runs, so a few hundred campaigns take minutes.

Run ``python -m fluxcal.experiments.linearity [--runs 200]`` for the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fluxcal.ground.campaign import RangeData
from fluxcal.ground.linearity import ROUNDING_VARIANCE, LinearityTest, correlated_poly_fits, first_rows, linearity_test
from fluxcal.ground.solver import level_means
from fluxcal.simulate.ground import simulate_ground

__all__ = ["LinearityRate", "range_linearity", "linearity_rates"]


def range_linearity(rd: RangeData, ks: np.ndarray, correlated: bool = True, spec: float = 1e-3,
                    alpha: float = 0.05, quantum: float | None = None) -> LinearityTest | None:
    """The linearity test of one range from its samples (as the ground fit runs it).

    Parameters
    ----------
    rd : RangeData
        The range's samples, in acquisition order.
    ks : ndarray, shape (S, 3, 3)
        K of each setup (coil-mirror to sensor-mirror frame); the loaded axis of the run of coil
        axis ``j`` is ``argmax |K[:, j]|``.
    correlated : bool
        Estimate the level errors' correlation in time (True) or assume them white (False).
    spec, alpha : float
    quantum : float, optional
        Floor of the level-mean variance, digits² (default :data:`~fluxcal.ground.linearity.ROUNDING_VARIANCE`
        with ``correlated``, 0 without: the test before issue 24).

    Returns
    -------
    LinearityTest or None
        None when no run has enough levels.
    """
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
    q = (ROUNDING_VARIANCE if correlated else 0.0) if quantum is None else float(quantum)
    nu, cov, dof, _corr = correlated_poly_fits(b_runs, y_runs, o_runs, grp, correlated=correlated, quantum=q)
    use = [k for k in range(len(nu)) if nu[k].size]
    if not use or len({nu[k].size for k in use}) != 1:
        return None
    dof_test = float(min(dof[k] for k in use))
    return linearity_test(np.array([nu[k] for k in use]), np.array([cov[k] for k in use]), max(dof_test, 1.0),
                          spec=spec, alpha=alpha)


@dataclass(frozen=True)
class LinearityRate:
    """Rates over the campaigns of one case (correlation time, non-linearity), per range.

    Attributes
    ----------
    tau_s : float
        Correlation time of the ambient disturbance, s.
    nonlinearity : float
        Simulated relative cubic non-linearity at full applied field (0: linear sensor).
    runs : int
        Campaigns simulated.
    detected_white, detected : dict of int to float
        Fraction with "non-linearity detected", white level errors / correlation estimated.
    out_of_spec_white, out_of_spec : dict of int to float
        Fraction called "out of spec".
    """

    tau_s: float
    nonlinearity: float
    runs: int
    detected_white: dict[int, float]
    detected: dict[int, float]
    out_of_spec_white: dict[int, float]
    out_of_spec: dict[int, float]


def linearity_rates(tau_s: float, nonlinearity: float = 0.0, runs: int = 200, seed: int = 0,
                    samples_per_level: int = 16, ranges: list[int] | None = None,
                    profile: str = "selene-lmag", **simulate: object) -> LinearityRate:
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
    **simulate
        Further settings of :func:`~fluxcal.simulate.ground.simulate_ground` (e.g. ``noise_nT``).

    Returns
    -------
    LinearityRate
    """
    cnt: dict[str, dict[int, int]] = {k: {} for k in ("dw", "d", "ow", "o")}
    for s in range(seed, seed + runs):
        camp = simulate_ground(profile, seed=s, ranges=ranges, samples_per_level=samples_per_level,
                               disturbance_tau_s=tau_s, nonlinearity=nonlinearity,
                               **simulate).campaign()  # type: ignore[arg-type]
        for r, rd in camp.ranges.items():
            for corr, kd, ko in ((False, "dw", "ow"), (True, "d", "o")):
                t = range_linearity(rd, camp.ks, correlated=corr)
                cnt[kd][r] = cnt[kd].get(r, 0) + int(t is not None and t.detected)
                cnt[ko][r] = cnt[ko].get(r, 0) + int(t is not None and t.out_of_spec)

    def rate(k: str) -> dict[int, float]:
        return {r: v / runs for r, v in sorted(cnt[k].items())}

    return LinearityRate(tau_s, nonlinearity, runs, rate("dw"), rate("d"), rate("ow"), rate("o"))


def _main() -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--samples-per-level", type=int, default=16)
    ap.add_argument("--nonlinearity", type=float, nargs="*", default=[0.0, 1e-3])
    ap.add_argument("--tau", type=float, nargs="*", default=[1.0, 10.0, 60.0])
    a = ap.parse_args()
    print("tau_s  nonlin   range  detected(white)  detected(correlated)  out-of-spec(white)  out-of-spec(correlated)")
    for nl in a.nonlinearity:
        for tau in a.tau:
            res = linearity_rates(tau, nl, runs=a.runs, samples_per_level=a.samples_per_level)
            for r in res.detected:
                print(f"{tau:5g}  {nl:6.0e}  {r:5d}  {res.detected_white[r]:15.3f}  {res.detected[r]:20.3f}  "
                      f"{res.out_of_spec_white[r]:18.3f}  {res.out_of_spec[r]:23.3f}", flush=True)


if __name__ == "__main__":
    _main()
