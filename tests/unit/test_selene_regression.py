"""Regression pin of the SELENE demo's L1 (issue 12): the calibrated day must not change.

The demo (``fluxcal demo``, seed 2007) fits ground, offsets and alignment from its simulators and
calibrates a simulated day of orbit telemetry.  This test regenerates exactly those inputs (same
seeds, same code path: the demo's own ``fluxcal`` commands for the fits, its telemetry
simulation), calibrates the day with the library as ``fluxcal apply --alignment-source trend``
does, and compares with ``tests/data/selene_demo_l1_reference.npz``: every 331st sample plus every
flagged one of ``b_sensor``, ``b_sc``, ``sigma_sensor``, ``sigma_sc`` (nT) to 1e-6 of the sigma the
reference reports for that sample and axis (``sigma_sensor`` for ``b_sensor`` and itself, ``sigma_sc``
for ``b_sc`` and itself), and the whole ``quality`` column exactly.

Not bit for bit: the reference was computed on another machine, and the libm, BLAS and numba code of
another CPU round differently (on an AMD EPYC the largest difference is 4.7e-11 sigma, in ``sigma_sc``;
the sigmas here are 0.005 to 0.2 nT, so the bound is 5e-9 to 2e-7 nT).  A change of the calibration or
the pipeline that matters moves values by far more than 1e-6 sigma.

The reference was written by this module's ``__main__`` (``python -m tests.unit.test_selene_regression
--write``) *before* the pipeline was moved onto the calibration model, and checked against the
L1 CDF the demo itself wrote (agreement: exact).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "selene_demo_l1_reference.npz"
SEED = 2007
STRIDE = 331
TOL_SIGMA = 1e-6          # allowed change, in units of the reference's own sigma of the value
SIGMA_OF = {"b_sensor": "sigma_sensor", "sigma_sensor": "sigma_sensor", "b_sc": "sigma_sc", "sigma_sc": "sigma_sc"}


def cli(*argv: object) -> str:
    """One ``fluxcal`` command in-process (as the demo ran its steps); raises on a non-zero exit."""
    import contextlib
    import io

    from fluxcal.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    if code != 0:
        raise RuntimeError(f"fluxcal {' '.join(map(str, argv))}: {err.getvalue().strip()}")
    return out.getvalue()


def _truth_params(profile) -> dict[int, np.ndarray]:
    """The demo's ground truth: Table 6 sensitivities per range, the average angles for every range."""
    from fluxcal.profile import COIL_ANGLE_KEYS, SENSOR_ANGLE_KEYS

    sens = np.radians([profile.sensor_angles_deg[k] for k in SENSOR_ANGLE_KEYS])
    coil = np.radians([profile.coil_angles_deg[k] for k in COIL_ANGLE_KEYS])
    return {r: np.concatenate([spec.sensitivity, sens, coil]) for r, spec in profile.ranges.items()}


def orbit_field(t_s: np.ndarray, seed: int) -> np.ndarray:
    """The demo's lunar-orbit field in the spacecraft frame, nT, shape (N, 3) (a copy, so that the pin
    does not move with the demo's code)."""
    g = np.random.default_rng(seed)
    t = np.asarray(t_s, float)
    mag = 6.5 + 1.5 * np.sin(2 * np.pi * t / 43200.0 + g.uniform(0, 6.3))
    lon = 2 * np.pi * t / 21600.0 + g.uniform(0, 6.3)
    lat = 0.6 * np.sin(2 * np.pi * t / 30000.0 + g.uniform(0, 6.3))
    b = mag[:, None] * np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], axis=1)
    periods = np.exp(g.uniform(np.log(20.0), np.log(1800.0), 24))
    amp = 0.4 * np.sqrt(2.0 / periods.size)
    for k in range(3):
        ph = g.uniform(0, 2 * np.pi, periods.size)
        for p_, f_ in zip(periods, ph):
            b[:, k] += amp * np.sin(2 * np.pi * t / p_ + f_)
    period = 7080.0
    centre = (np.floor(t / period) + 0.37) * period
    bump = 1.5 * np.exp(-0.5 * ((t - centre) / 90.0) ** 2)
    b += bump[:, None] * np.array([0.3, -0.5, 0.81])
    return b


def demo_inputs(folder: Path, seed: int = SEED, fit: bool = False, at: np.ndarray | None = None) -> dict:
    """The demo's calibration files and day of L0 telemetry, regenerated as ``fluxcal demo`` made them
    when the reference was written (its fits through the ``fluxcal`` commands, its telemetry simulation).

    ``fit``: run the fits (else write the documents stored with the reference); ``at``: only these sample
    indices of the day (sorted; default all 2 764 800).
    """
    from fluxcal.profile import SENSOR_ANGLE_KEYS, load_profile
    from fluxcal.simulate.ground import simulate_ground
    from fluxcal.simulate.samc import simulate_samc
    from fluxcal.simulate.shield import simulate_shield, write_shield_campaign
    from fluxcal.simulate.telemetry import NEVER, Alignment, TelemetryTruth, digits_from_field

    prof = load_profile("selene-lmag")
    folder.mkdir(parents=True, exist_ok=True)
    files = {k: folder / n for k, n in (("ground", "RESULT.json"), ("offsets", "OFFSETS.json"),
                                         ("alignment", "ALIGNMENT.json"))}
    n_events = 144
    spacing = 86400.0 / n_events
    day0 = np.datetime64("2008-01-01T00:00:00", "ns")
    shift = np.timedelta64(int(spacing / 2 * 1e9), "ns")
    sim_samc = simulate_samc(n_events=n_events + 1, seed=seed + 3, spacing_s=spacing, start_utc=str(day0 - shift))
    samc = sim_samc.truth
    shift_ns = -int(shift.astype(np.int64))
    if fit:
        # step_ground
        sim = simulate_ground(prof, seed=seed, truth=_truth_params(prof), disturbance_nT=0.5, samples_per_level=64)
        cli("ground", "fit", sim.write(folder / "ground"), "--out", files["ground"])
        # step_offsets (the sensitivity sweep does not enter the L1)
        data, truth = simulate_shield(prof, seed=seed + 1, samples_per_block=32)
        cli("offset", "fit", write_shield_campaign(folder / "shield", data, truth), "--ground", files["ground"],
            "--out", files["offsets"])
        # step_inflight
        (folder / "samc").mkdir(exist_ok=True)
        sim_samc.write_csv(folder / "samc" / "EVENTS.csv")
        cli("inflight", "fit", folder / "samc" / "EVENTS.csv", "--out", files["alignment"])
    else:  # the calibration documents the demo's fits gave when the reference was written
        docs = json.loads(str(np.load(REFERENCE)["calibration_json"]))
        for k, f in files.items():
            f.write_text(json.dumps(docs[k]))
    # step_telemetry (the simulation part; every quantity is pointwise in time, so ``at`` may pick samples)
    rate = prof.sampling_rate_Hz
    duration = 86400.0
    n = int(duration * rate)
    at = np.arange(n) if at is None else np.asarray(at, np.int64)
    t0 = day0.astype(np.int64)
    t_s = at / rate
    t_ns = t0 + np.round(t_s * 1e9).astype(np.int64)
    g = np.random.default_rng(seed + 5)
    b_sc = orbit_field(t_s, seed + 6)
    rng_idx = np.zeros(n, np.int64)
    rng_idx[int(0.25 * n): int(0.25 * n + 3600 * rate)] = 1
    spikes = g.choice(np.arange(int(0.5 * n), n - 10), size=3, replace=False)
    assert np.all(np.diff(np.sort(spikes)) > 3)  # the spikes do not overlap (so the order of scaling is moot)
    for k in spikes:
        scale = 120.0 / np.linalg.norm(orbit_field(np.array([k / rate]), seed + 6)[0])
        b_sc[(at >= k) & (at < k + 3)] *= scale
    nr = max(prof.ranges) + 1
    sens = np.array([prof.ranges[r].sensitivity for r in range(nr)])
    offs = np.array([prof.ranges[r].offset_nT for r in range(nr)])
    angles = np.radians([prof.sensor_angles_deg[k] for k in SENSOR_ANGLE_KEYS])
    ev_ns = t0 + np.round(samc.time_s * 1e9).astype(np.int64) + shift_ns
    k = len(ev_ns)
    truth_align = Alignment(np.radians(prof.attitude_deg), ev_ns, np.radians(samc.angles_deg), np.zeros((k, 3)),
                            np.full(k, NEVER[0]), np.full(k, NEVER[1]), False)
    truth_cal = TelemetryTruth(prof.name, sens, np.zeros((nr, 3, 3)), offs, np.zeros((nr, 3)), np.full(nr, np.nan),
                               np.zeros((nr, 3)), np.zeros((nr, 3)), angles, np.zeros((6, 6)), truth_align)
    temp = 20.0 * np.sin(2 * np.pi * t_s / 7080.0) - 5.0
    b_seen = b_sc + g.normal(0.0, 0.03, (n, 3))[at]
    digits, _sat = digits_from_field(b_seen, rng_idx[at], temp, truth_cal, t_ns, prof.digit_min, prof.digit_max)
    return {"files": files, "index": at, "time_ns": t_ns, "range": rng_idx[at], "digits": digits,
            "temperature_C": temp}


def calibrate_day(inp: dict, chunk_size: int = 1 << 18) -> dict:
    """``fluxcal apply L0 --ground --offsets --alignment --alignment-source trend`` in memory (same chunks)."""
    from fluxcal.pipeline import load_calibration
    from fluxcal.pipeline.readers import L0Chunk
    from fluxcal.pipeline.run import iter_calibrated

    f = inp["files"]
    cal = load_calibration(f["ground"], f["offsets"], f["alignment"], alignment_source="trend")
    n = inp["time_ns"].size
    chunks = (L0Chunk(i, inp["time_ns"][i:i + chunk_size], inp["range"][i:i + chunk_size].astype(float),
                      inp["digits"][i:i + chunk_size].astype(float), inp["temperature_C"][i:i + chunk_size])
              for i in range(0, n, chunk_size))
    parts = list(iter_calibrated(chunks, [cal]))
    keys = ("b_sensor", "b_sc", "sigma_sensor", "sigma_sc", "quality")
    return {k: np.concatenate([np.asarray(p[k]) for p in parts]) for k in keys}


def _subsample(out: dict) -> np.ndarray:
    q = np.asarray(out["quality"])
    return np.union1d(np.arange(0, q.size, STRIDE), np.flatnonzero(q))


@pytest.fixture(scope="module")
def sparse_day(tmp_path_factory):
    """The day at the reference's samples and their neighbours (range switches look one sample each way),
    calibrated as one stream: every compared sample sees exactly the neighbours it has in the full day."""
    ref = np.load(REFERENCE)
    n = ref["quality"].size
    idx = ref["index"]
    at = np.unique(np.clip(np.concatenate([idx - 1, idx, idx + 1]), 0, n - 1))
    inp = demo_inputs(tmp_path_factory.mktemp("demo"), at=at)
    out = calibrate_day(inp)
    pos = np.searchsorted(at, idx)
    return {k: np.asarray(v)[pos] for k, v in out.items()}


def test_demo_l1_unchanged(sparse_day):
    """The pipeline reproduces the pinned demo L1 to 1e-6 sigma (fields and sigmas) and its quality exactly."""
    ref = np.load(REFERENCE)
    np.testing.assert_array_equal(sparse_day["quality"], ref["quality"][ref["index"]])
    for k, s in SIGMA_OF.items():
        got = sparse_day[k]
        np.testing.assert_array_equal(np.isnan(got), np.isnan(ref[k]), err_msg=k)
        ok = ~np.isnan(ref[k])
        assert np.all(ref[s][ok] > 0), s
        moved = np.abs(got[ok] - ref[k][ok]) / ref[s][ok]
        assert np.all(moved <= TOL_SIGMA), f"{k}: {np.count_nonzero(moved > TOL_SIGMA)} moved, max {moved.max():.3g} σ"


def test_reference_is_meaningful():
    """The pin covers what matters: both ranges, saturated spikes, range switches, real sigmas."""
    from fluxcal.pipeline import quality

    ref = np.load(REFERENCE)
    q = ref["quality"]
    assert q.size == 86400 * 32
    assert np.count_nonzero(q & quality.SATURATED) >= 3
    assert np.count_nonzero(q & quality.RANGE_SWITCH) == 4
    ok = ~np.isnan(ref["b_sc"]).any(axis=1)
    assert ok.sum() > 8000
    assert np.all(ref["sigma_sc"][ok] > 0.0)
    assert 5.0 < np.median(np.linalg.norm(ref["b_sc"][ok], axis=1)) < 9.0


def _write_reference(folder: Path) -> None:
    inp = demo_inputs(folder, fit=True)
    out = calibrate_day(inp)
    idx = _subsample(out)
    docs = {k: json.loads(Path(f).read_text()) for k, f in inp["files"].items()}
    REFERENCE.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(REFERENCE, index=idx, quality=np.asarray(out["quality"]),
                        calibration_json=np.array(json.dumps(docs, separators=(",", ":"))),
                        **{k: np.asarray(out[k])[idx] for k in ("b_sensor", "b_sc", "sigma_sensor", "sigma_sc")})
    print(f"wrote {REFERENCE} ({REFERENCE.stat().st_size} bytes, {idx.size} samples)")


if __name__ == "__main__":  # pragma: no cover - regenerates the reference (only on purpose)
    import tempfile

    if "--write" not in sys.argv:
        raise SystemExit("use --write to regenerate the reference")
    with tempfile.TemporaryDirectory() as d:
        _write_reference(Path(d))
