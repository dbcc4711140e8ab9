"""Adjusted-data matrices (``fluxcal.observatory.adjusted``): USGS's published matrices, exact cross-checks
of the covariance, Monte Carlo honesty of the sigmas, the undetermined combinations, the block-spread check,
ADJUSTED.json and the command.

Reference values: USGS geomag-algorithms' own test data (``tests/data/observatory/usgs-bou``, CC0):
``synthetic.json`` (every transform, weights 0..N-1) and ``BOU_expected.json`` (the four schedules of
USGS's ``test/adjusted_test/adjusted_test.py`` on BOU20191001's readings, 2019-11-01 .. 2020-01-31T23:59),
compared as USGS compares them (``assert_array_almost_equal``, ``decimal=3``).
"""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_almost_equal

from fluxcal.errors import InputError
from fluxcal.observatory._transforms import TRANSFORMS, apply_affine, transform
from fluxcal.observatory._weights import baseline_screen, memory_weights, quartile_screen, weighted_quantile
from fluxcal.observatory.adjusted import (
    DAY_S,
    DEFAULT_STAGES,
    PARAMETER_NAMES,
    AdjustedInputs,
    Stage,
    block_spread,
    fit_adjusted,
    fit_to_dict,
    inputs_from_readings,
)
from fluxcal.observatory.readings import parse_readings, read_readings

DATA = Path(__file__).resolve().parents[1] / "data" / "observatory" / "usgs-bou"
START = datetime(2019, 11, 1, tzinfo=UTC).timestamp()
END = datetime(2020, 1, 31, 23, 59, tzinfo=UTC).timestamp()
INF = (Stage("rotation-translation-xy"), Stage("translate-origins"))
#: USGS's adjusted_test.py schedules: (stages, acausal, update interval).
SCHEDULES = {
    "short_causal": (DEFAULT_STAGES, False, 7 * DAY_S),
    "short_acausal": (DEFAULT_STAGES, True, 7 * DAY_S),
    "inf_weekly": (INF, True, 7 * DAY_S),
    "inf_one_interval": (INF, True, None),
}


@pytest.fixture(scope="module")
def bou() -> AdjustedInputs:
    return inputs_from_readings(read_readings(DATA / "BOU20191001.json"), "BOU20191001.json")


@pytest.fixture(scope="module")
def expected() -> dict:
    return json.loads((DATA / "BOU_expected.json").read_text())


def _synthetic() -> tuple[np.ndarray, np.ndarray, dict]:
    d = json.loads((DATA / "synthetic.json").read_text())
    v = d["variables"]
    o = np.array([v["h_ord"], v["e_ord"], v["z_ord"]]).T
    a = np.array([v["x_abs"], v["y_abs"], v["z_abs"]]).T
    return o, a, d["results"]


# --------------------------------------------------------------------------- USGS's published matrices

@pytest.mark.parametrize("name", sorted(_synthetic()[2]))
def test_synthetic_every_transform(name: str) -> None:
    """Every transform of USGS's synthetic.json with weights 0..N-1, ``decimal=3`` as USGS's own test."""
    o, a, results = _synthetic()
    m = transform(name).estimate(o, a, np.arange(o.shape[0], dtype=float))
    assert_array_almost_equal(m, np.array(results[name]), decimal=3)


def test_synthetic_covers_every_transform() -> None:
    """Every fluxcal transform has its USGS synthetic case, and every synthetic case maps to a transform."""
    names = {transform(k).name for k in _synthetic()[2]}
    assert names == set(TRANSFORMS)


@pytest.mark.parametrize("schedule", sorted(SCHEDULES))
def test_bou_expected_schedules(schedule: str, bou: AdjustedInputs, expected: dict) -> None:
    """USGS's BOU matrices, one per week (or one for the interval), ``decimal=3``; the schedule's length as
    USGS's test asserts it."""
    stages, acausal, interval = SCHEDULES[schedule]
    fit = fit_adjusted(bou, stages, start_s=START, end_s=END, update_interval_s=interval, acausal=acausal,
                       uncertainty=False)
    want = np.array(expected[schedule])
    n = 1 if interval is None else int((END - START) // interval) + 1
    assert len(fit.matrices) == n == len(want)
    for i, (m, w) in enumerate(zip(fit.matrices, want, strict=True)):
        assert_array_almost_equal(m.matrix, w, decimal=3, err_msg=f"{schedule} matrix {i}")


def test_bou_readings_used(bou: AdjustedInputs) -> None:
    """72 of BOU20191001's 84 readings are valid (12 flagged invalid by the observers) and none marks an
    instrument change."""
    assert (bou.count, bou.skipped, bou.changes_s, bou.station) == (72, 12, (), "BOU")


# --------------------------------------------------------------------------- weights and the screen

def test_memory_weights() -> None:
    t = np.array([0.0, 10.0, 20.0])
    assert_allclose(memory_weights(t, 10.0, 10.0, True), [math.exp(-1), 1.0, math.exp(-1)])
    assert_allclose(memory_weights(t, 10.0, 10.0, False), [math.exp(-1), 1.0, 0.0])
    assert_allclose(memory_weights(t, 10.0, math.inf, False), [1.0, 1.0, 0.0])


def test_weighted_quantile_and_screen() -> None:
    x = np.array([1.0, 2.0, 3.0, 4.0])
    assert weighted_quantile(x, np.ones(4), 0.5) == pytest.approx(2.5)
    assert weighted_quantile(x, np.array([0.0, 0.0, 1.0, 1.0]), 0.5) == pytest.approx(3.5)
    series = np.array([10.0, 10.5, 9.8, 10.2, 9.9, 10.1, 60.0])
    keep = quartile_screen(series, np.ones(7))
    assert keep.tolist() == [True] * 6 + [False]
    b = np.column_stack([series, np.zeros(7), np.zeros(7)])
    assert baseline_screen(b, np.full(7, 2.0)).tolist() == [2.0] * 6 + [0.0]
    assert quartile_screen(series, np.array([1.0, 1, 1, 1, 1, 1, 0])).tolist() == [True] * 6 + [False]


def test_batched_estimators_equal_one_by_one() -> None:
    """The estimators broadcast over a batch of absolutes (the Jacobian's perturbations) exactly as one by one."""
    o, a, _ = _synthetic()
    w = np.arange(o.shape[0], dtype=float)
    rng = np.random.default_rng(3)
    batch = a + 0.01 * rng.standard_normal((4, *a.shape))
    for t in TRANSFORMS.values():
        one = np.array([t.estimate(o, b, w) for b in batch])
        assert_allclose(t.estimate(o, batch, w), one, rtol=0, atol=1e-12, err_msg=t.name)


# --------------------------------------------------------------------------- simulated observatories

def _sim(seed: int, n: int = 40, sigma: tuple[float, ...] = (1.0, 0.7, 0.5), spread=(60.0, 30.0, 20.0),
         theta_deg: float = 10.0) -> tuple[AdjustedInputs, np.ndarray]:
    """Readings of a BOU-like field with a known rotation about Z and translation, white noise ``sigma``."""
    rng = np.random.default_rng(seed)
    o = np.array([20800.0, -95.0, 46870.0]) + rng.standard_normal((n, 3)) * spread
    th = math.radians(theta_deg)
    m = np.eye(4)
    m[:2, :2] = [[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]]
    m[:3, 3] = [-1200.0, 30.0, 577.0]
    a = o @ m[:3, :3].T + m[:3, 3] + rng.standard_normal((n, 3)) * sigma
    return AdjustedInputs(np.arange(n) * 2 * DAY_S, o, a, np.zeros((n, 3)), np.full(n, -22.0), np.arange(n)), m


def _one(inputs: AdjustedInputs, stages=INF, **kw):
    fit = fit_adjusted(inputs, stages, start_s=0.0, end_s=1.0, update_interval_s=None, acausal=True, **kw)
    return fit.matrices[0]


@pytest.mark.slow
def test_sigma_honest_in_monte_carlo() -> None:
    """Seeded Monte Carlo: the z-scores of the free parameters of the default chain have unit spread (200
    seeds: 3-sigma band of a sample std is +-0.15), the residual sigma is unbiased per axis."""
    free = [PARAMETER_NAMES.index(n) for n in ("M11", "M12", "M14", "M24", "M34")]
    z, res = [], []
    for seed in range(200):
        inputs, truth = _sim(seed)
        m = _one(inputs)
        d = (m.matrix[:3].ravel() - truth[:3].ravel())[free]
        z.append(d / np.sqrt(np.diag(m.covariance)[free]))
        res.append(m.residual_sigma_nT)
    spread = np.std(z, axis=0)
    assert np.all((spread > 0.85) & (spread < 1.15)), spread
    assert_allclose(np.mean(res, axis=0), [1.0, 0.7, 0.5], rtol=0.05)


def test_covariance_equals_exact_linear_covariance() -> None:
    """least-squares is linear in the absolutes: the covariance is exactly (D'WD)^-1 D'W S W D (D'WD)^-1 with
    S the per-axis noise the fit reports (the sandwich of a weighted fit), here with unequal weights."""
    inputs, _ = _sim(7, n=30)
    stages = (Stage("least-squares", 20 * DAY_S),)
    fit = fit_adjusted(inputs, stages, start_s=30 * DAY_S, end_s=31 * DAY_S, update_interval_s=None, acausal=True)
    m = fit.matrices[0]
    w = memory_weights(inputs.times_s, 30 * DAY_S, 20 * DAY_S, True)
    aug = np.hstack([inputs.ordinates, np.ones((30, 1))])
    bread = np.linalg.inv(aug.T @ (w[:, None] * aug))
    meat = aug.T @ ((w ** 2)[:, None] * aug)
    for r in range(3):
        exact = m.residual_sigma_nT[r] ** 2 * bread @ meat @ bread
        block = m.covariance[4 * r:4 * r + 4, 4 * r:4 * r + 4]
        assert_allclose(block, exact, rtol=1e-6, atol=0)
    # rows do not covary (independent noise per axis)
    assert np.abs(m.covariance[:4, 4:8]).max() < 1e-9 * np.abs(m.covariance[:4, :4]).max()


def test_residual_sigma_exact_on_linear_fit() -> None:
    """With equal weights the per-axis noise is the residual sum of squares over N - 4 (least squares)."""
    inputs, _ = _sim(11, n=25)
    m = _one(inputs, (Stage("least-squares"),))
    aug = np.hstack([inputs.ordinates, np.ones((25, 1))])
    coef, *_ = np.linalg.lstsq(aug, inputs.absolutes, rcond=None)
    rss = ((inputs.absolutes - aug @ coef) ** 2).sum(axis=0)
    assert_allclose(m.residual_sigma_nT ** 2, rss / (25 - 4), rtol=1e-8)
    assert_allclose(m.matrix[:3], coef.T, rtol=1e-9, atol=1e-7)


def test_undetermined_rotation_about_the_field() -> None:
    """A 3-D rotation (svd) from readings whose field changes in strength but hardly in direction: the
    rotation about the field direction is the undetermined combination, named so."""
    rng = np.random.default_rng(5)
    n = 40
    b = np.array([20800.0, -95.0, 46870.0])
    u = b / np.linalg.norm(b)
    perp1 = np.cross(u, [0.0, 1.0, 0.0])
    perp1 /= np.linalg.norm(perp1)
    perp2 = np.cross(u, perp1)
    o = b + np.outer(rng.standard_normal(n) * 200.0, u) + np.outer(rng.standard_normal(n) * 60.0, perp1) \
        + np.outer(rng.standard_normal(n) * 2.0, perp2)
    a = o + [10.0, -20.0, 30.0] + rng.standard_normal((n, 3)) * 0.5
    inputs = AdjustedInputs(np.arange(n) * DAY_S, o, a, np.zeros((n, 3)), np.zeros(n), np.arange(n))
    m = _one(inputs, (Stage("svd"),), tolerance_nT=5.0)
    names = [c.name for c in m.undetermined]
    assert names and "rotation about the mean field direction" in names[0], names
    assert m.undetermined[0].match > 0.9
    assert m.fixed == ()


def test_bou_undetermined_and_fixed(bou: AdjustedInputs) -> None:
    """BOU, default chain over the whole interval: the rotation about Z (with the translation that keeps the
    mean reading) is the one undetermined combination; the chain holds the five parameters it cannot move;
    adjusted data at the readings' own field are determined to below a nT."""
    fit = fit_adjusted(bou, INF, start_s=START, end_s=END, update_interval_s=None, acausal=True)
    m = fit.matrices[0]
    assert [c.name for c in m.undetermined] == [
        "rotation about Z with the translation that keeps the mean reading"]
    assert m.undetermined[0].sigma_nT > 100.0
    assert m.fixed == ("M13", "M23", "M31", "M32", "M33")
    assert np.all(m.adjusted_sigma_nT < 1.0)
    assert m.sigma["M34"] < 1.0 < m.sigma["M24"]
    assert m.covariance_of("M12", "M24") / (m.sigma["M12"] * m.sigma["M24"]) == pytest.approx(1.0, abs=0.01)


def test_bou_general_affine_determines_only_the_mean(bou: AdjustedInputs) -> None:
    """A general affine map (least-squares) from BOU's readings, whose field changes by tens of nT only: every
    one of the nine 3x3 directions is undetermined (hundreds of nT at F0), each with the translation that keeps
    the mean reading; the mean reading's adjusted field is determined to about a nT or better."""
    m = _one(bou, (Stage("least-squares"),))
    assert len(m.undetermined) == 9
    assert all(c.name.endswith("with the translation that keeps the mean reading") and c.match > 0.99
               for c in m.undetermined)
    assert min(c.sigma_nT for c in m.undetermined) > 100.0
    assert np.all(m.adjusted_sigma_nT < 1.0) and m.fixed == ()


def test_block_spread_near_one_on_white_noise() -> None:
    """Blocks of white-noise readings scatter as their sigma says: the pooled ratio squared averages 1 over
    seeds (30 seeds x 5 parameters x 3 dof: 3-sigma band about +-0.25)."""
    ratios = [block_spread(_sim(seed, n=48)[0], INF, 4).pooled_ratio ** 2 for seed in range(30)]
    assert 0.75 < float(np.mean(ratios)) < 1.25


def test_block_spread_on_bou(bou: AdjustedInputs) -> None:
    """BOU's 72 valid readings in 4 blocks of 18: the blocks scatter by more than their white-noise sigma
    (baseline drift over the months; Z most), which the check reports rather than hides. Were the sigma honest,
    a pooled ratio above 2 (a mean chi2/dof above 4 over 3-dof parameters) would have a probability below 1e-2
    even for a single parameter (chi2_3 > 12: 0.007); the upper bound pins the finding (2.85)."""
    bs = block_spread(bou, INF, 4)
    assert bs.readings_per_block == (18, 18, 18, 18)
    assert set(bs.ratio) == {"M11", "M12", "M14", "M21", "M22", "M24", "M34"}
    assert 2.0 < bs.pooled_ratio < 4.0
    assert max(bs.ratio, key=bs.ratio.get) == "M34"


def test_sigmas_inflated_where_the_blocks_scatter_more(bou: AdjustedInputs) -> None:
    """ADJUSTED.json's sigmas survive the real scatter: on BOU (pooled ratio 2.85, above the 5 % threshold
    sqrt(chi2_3(0.95)/3) = 1.61) every sigma, the covariance and the adjusted field's sigma are multiplied by the
    pooled ratio, and the document says so; without the check they stay white and say that."""
    fit = fit_adjusted(bou, INF, start_s=START, end_s=END, update_interval_s=None, acausal=True)
    white = fit_to_dict(fit, "9.9")
    assert white["sigma_method"] == "white (not checked)" and "sigma_inflation" not in white
    bs = block_spread(bou, INF, 4)
    doc = fit_to_dict(fit, "9.9", None, bs)
    assert doc["block_spread"]["threshold_ratio"] == pytest.approx(math.sqrt(7.814727903 / 3), rel=1e-6)
    assert doc["sigma_method"] == "block-spread" and doc["sigma_inflation"] == pytest.approx(bs.pooled_ratio)
    f = bs.pooled_ratio
    assert_allclose(np.array(doc["covariance"]), np.array(white["covariance"]) * f ** 2, rtol=1e-12)
    for k, v in white["sigma"].items():
        assert doc["sigma"][k] == pytest.approx(v * f, rel=1e-12)
    for k, v in white["adjusted_sigma_nT"].items():
        assert doc["adjusted_sigma_nT"][k] == pytest.approx(v * f, rel=1e-12)


def test_sigmas_not_inflated_on_white_noise() -> None:
    """White-noise readings: the inflation fires at about its nominal 5 % (30 seeds: at most 5 by the
    binomial 99.8 % bound), and never by much."""
    fired = []
    for seed in range(30):
        inputs, _ = _sim(seed, n=48)
        fit = fit_adjusted(inputs, INF, start_s=0.0, end_s=1.0, update_interval_s=None, acausal=True)
        doc = fit_to_dict(fit, "9.9", None, block_spread(inputs, INF, 4))
        fired.append(doc.get("sigma_inflation", 1.0))
    assert sum(f > 1.0 for f in fired) <= 5
    assert max(fired) < 2.5


# --------------------------------------------------------------------------- schedules, segments, refusals

def test_causal_schedule_starts_without_readings() -> None:
    """A causal matrix before the first reading cannot be made: it is recorded without a matrix, the rest are."""
    inputs, _ = _sim(2, n=20)
    fit = fit_adjusted(inputs, DEFAULT_STAGES, start_s=-7 * DAY_S, end_s=35 * DAY_S, update_interval_s=14 * DAY_S)
    assert fit.matrices[0].matrix is None and "no matrix" in fit.matrices[0].status
    assert all(m.matrix is not None for m in fit.matrices[1:])
    assert fit.latest is fit.matrices[-1]


def test_instrument_change_splits_the_readings() -> None:
    """A reading with H absolute 0 marks an instrument change: a matrix uses the readings of its own segment,
    and its validity stops at the change."""
    inputs, _ = _sim(4, n=30)
    change = 30 * DAY_S
    inputs = AdjustedInputs(inputs.times_s, inputs.ordinates, inputs.absolutes.copy(), inputs.baselines,
                            inputs.pier_correction, inputs.reading_index, (change,))
    inputs.absolutes[inputs.times_s > change] += [50.0, 0.0, 0.0]   # a new instrument: another translation
    fit = fit_adjusted(inputs, INF, start_s=0.0, end_s=60 * DAY_S, update_interval_s=20 * DAY_S, acausal=True)
    first, second, third = fit.matrices
    assert second.endtime_s == change and third.starttime_s == 40 * DAY_S
    field = np.array([[20800.0, -95.0, 46870.0]])
    jump = apply_affine(third.matrix, field) - apply_affine(first.matrix, field)
    assert_allclose(jump[0], [50.0, 0.0, 0.0], atol=2.0)


def test_refusals() -> None:
    inputs, _ = _sim(1, n=10)
    with pytest.raises(InputError, match="--transform"):
        fit_adjusted(inputs, (Stage("spline"),), start_s=0, end_s=1)
    with pytest.raises(InputError, match="--memory"):
        fit_adjusted(inputs, (Stage("svd", -1.0),), start_s=0, end_s=1)
    with pytest.raises(InputError, match="start before the end"):
        fit_adjusted(inputs, start_s=2, end_s=1)
    with pytest.raises(InputError, match="determine at least one matrix"):
        fit_adjusted(inputs, DEFAULT_STAGES, start_s=-10 * DAY_S, end_s=-9 * DAY_S)


def test_readings_without_absolutes_refused() -> None:
    doc = json.loads((DATA / "BOU20190702.json").read_text())
    doc[0]["absolutes"] = [a for a in doc[0]["absolutes"] if a["element"] != "Z"]
    with pytest.raises(InputError, match=r"reading 0, absolutes.*observatory absolutes"):
        inputs_from_readings(parse_readings(doc, "r.json"), "r.json")
    for reading in doc:
        reading["absolutes"] = []
    with pytest.raises(InputError, match="at least one valid reading"):
        inputs_from_readings(parse_readings(doc, "r.json"), "r.json")


def test_from_fluxcal_absolutes_the_determined_part_agrees(expected: dict) -> None:
    """End to end: fluxcal's own DI reduction of BOU20191001 (D baselines within 5e-5 deg of USGS's) then the
    default schedule. The matrices move by up to a few nT along the undetermined rotation, but the adjusted
    field at each matrix's mean reading agrees with USGS's matrices to 0.01 nT, far inside its sigma."""
    from dataclasses import replace

    from fluxcal.observatory.absolutes import reduce_readings

    reduced = reduce_readings(read_readings(DATA / "BOU20191001.json"), "BOU20191001.json")
    readings = [replace(rr.reading, absolutes=rr.absolutes) if rr.status == "reduced" else rr.reading
                for rr in reduced]
    fit = fit_adjusted(inputs_from_readings(readings, "fluxcal absolutes"), DEFAULT_STAGES, start_s=START,
                       end_s=END, update_interval_s=7 * DAY_S)
    for m, usgs in zip(fit.matrices, expected["short_causal"], strict=True):
        at = np.append(m.mean_ordinate_nT, 1.0)
        diff = (m.matrix - np.array(usgs)) @ at
        assert np.all(np.abs(diff[:3]) < 0.01), diff
        assert np.all(np.abs(diff[:3]) < 0.1 * m.adjusted_sigma_nT)


# --------------------------------------------------------------------------- ADJUSTED.json

def test_document(bou: AdjustedInputs) -> None:
    fit = fit_adjusted(bou, DEFAULT_STAGES, start_s=START, end_s=END, update_interval_s=7 * DAY_S)
    doc = json.loads(json.dumps(fit_to_dict(fit, "9.9", None, block_spread(bou, DEFAULT_STAGES, 4))))
    assert doc["kind"] == "observatory-adjusted" and doc["instrument"] == "BOU"
    assert np.array(doc["matrix"]).shape == (4, 4) and doc["matrix"][3] == [0.0, 0.0, 0.0, 1.0]
    assert doc["matrix"] == doc["schedule"][-1]["matrix"] and len(doc["schedule"]) == 14
    assert doc["pier_correction"] == pytest.approx(-22.0)
    assert np.array(doc["covariance"]).shape == (12, 12) and doc["parameters"] == list(PARAMETER_NAMES)
    assert doc["transform"]["stages"][0] == {"name": "rotation-translation-xy", "usgs": "RotationTranslationXY",
                                             "memory_days": 100.0}
    assert doc["transform"]["acausal"] is False and doc["transform"]["update_interval_days"] == 7.0
    assert doc["undetermined"][0]["combination"].startswith("rotation about Z")
    assert doc["block_spread"]["blocks"] == 4 and doc["starttime"] == "2020-01-31T00:00:00Z"
    assert doc["endtime"] == "2020-01-31T23:59:00Z"


# --------------------------------------------------------------------------- the command

def test_command_reproduces_usgs_one_interval(tmp_path: Path, expected: dict, capsys) -> None:
    """``fluxcal observatory adjusted fit`` with USGS's inf_one_interval settings writes USGS's matrix into
    ADJUSTED.json's state keys; ``--json`` prints that document."""
    from fluxcal.cli.main import main

    out = tmp_path / "ADJUSTED.json"
    argv = ["observatory", "adjusted", "fit", str(DATA / "BOU20191001.json"), "--out", str(out), "--start",
            "2019-11-01", "--end", "2020-01-31T23:59:00Z", "--acausal", "--memory", "inf", "--update-interval",
            "none", "--json"]
    assert main(argv) == 0
    doc = json.loads(out.read_text())
    assert json.loads(capsys.readouterr().out) == doc
    assert_array_almost_equal(doc["matrix"], expected["inf_one_interval"][0], decimal=3)
    assert "schedule" not in doc and doc["transform"]["update_interval_days"] is None
    assert doc["block_spread"]["blocks"] == 4 and doc["readings"]["valid"] == 72


def test_command_default_schedule_summary(tmp_path: Path, expected: dict, capsys) -> None:
    """The default (USGS's) causal weekly chain: the schedule's matrices are USGS's short_causal ones; the
    summary names the undetermined rotation."""
    from fluxcal.cli.main import main

    out = tmp_path / "ADJUSTED.json"
    argv = ["observatory", "adjusted", "fit", str(DATA / "BOU20191001.json"), "--out", str(out), "--start",
            "2019-11-01", "--end", "2020-01-31T23:59:00", "--blocks", "0"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "14 matrix(es)" in text and "undetermined: rotation about Z" in text
    doc = json.loads(out.read_text())
    assert_array_almost_equal([e["matrix"] for e in doc["schedule"]], expected["short_causal"], decimal=3)
    assert "block_spread" not in doc


def test_info_describes_adjusted_and_usgs_states(tmp_path: Path) -> None:
    """``fluxcal info`` names ADJUSTED.json (not as a scalar calibration, whose keys it shares) and USGS's states."""
    from fluxcal.cli._describe import describe

    out = tmp_path / "ADJUSTED.json"
    fit = fit_adjusted(_sim(0)[0], INF, start_s=0.0, end_s=20 * DAY_S, update_interval_s=10 * DAY_S, acausal=True)
    out.write_text(json.dumps(fit.to_dict("9.9")))
    d = describe(out)
    assert d["kind"] == "observatory adjusted matrices (ADJUSTED.json)"
    assert d["summary"]["matrices"] == 2 and d["summary"]["transform"] == ["rotation-translation-xy",
                                                                           "translate-origins"]
    for name in ("adjbou_state_.json", "adjbou_state_HE_.json"):
        assert describe(DATA / name)["kind"] == "USGS adjusted-matrix state"


def test_adjusted_file_from_the_fit_is_usgs_matrix_applied(tmp_path: Path, expected: dict) -> None:
    """Fit -> ADJUSTED.json -> ``apply`` (observatory.apply) on USGS's BOU variation minutes: the adjusted X, Y, Z
    are our matrix applied to the ordinates to the file's rounding (0.005 nT), and USGS's inf_one_interval matrix
    applied to them within that rounding plus the two matrices' difference on these ordinates; F gets the pier
    correction."""
    from fluxcal.io.iaga2002 import read_iaga2002
    from fluxcal.observatory.apply import apply_adjusted_file

    stages, acausal, interval = SCHEDULES["inf_one_interval"]
    fit = fit_adjusted(inputs_from_readings(read_readings(DATA / "BOU20191001.json"), "BOU20191001.json"), stages,
                       start_s=START, end_s=END, update_interval_s=interval, acausal=acausal)
    cal = tmp_path / "ADJUSTED.json"
    cal.write_text(json.dumps(fit.to_dict("9.9")))
    vario = DATA.parent / "usgs-bou-2016" / "BOU201601vmin_head.min"
    out = tmp_path / "adj.min"
    apply_adjusted_file(vario, cal, out, "9.9")
    v, a = read_iaga2002(vario), read_iaga2002(out)
    hez1 = np.vstack([v.elements["H"], v.elements["E"], v.elements["Z"], np.ones(v.time.size)])
    want = (np.array(expected["inf_one_interval"][0]) @ hez1)[:3]
    ours = (fit.matrices[0].matrix @ hez1)[:3]
    got = np.vstack([a.elements[k] for k in ("X", "Y", "Z")])
    assert np.abs(got - ours).max() <= 0.005 + 1e-9
    assert np.abs(got - want).max() <= 0.005 + np.abs(ours - want).max() + 1e-9
    assert_allclose(a.elements["F"], v.elements["F"] - 22.0, atol=0.005 + 1e-9)
