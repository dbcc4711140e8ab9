"""The main job: the whole SELENE calibration on the embedded default data, and its report.

:func:`run_demo` simulates every experiment with the paper's values as truth, writes the
simulated files in the contract's formats under ``OUT/inputs/``, runs every calibration
step on them with the library functions that the ``fluxcal`` commands call (the same
settings as the commands' defaults), and writes the calibrations (``OUT/calibrations/``), a
calibrated day of orbit telemetry as ISTP CDF (``OUT/l1/``) and the report
(``OUT/report.html`` with ``OUT/figures/*.png``).

The truth is one physical instrument throughout: the sensitivities of Table 6, the
average sensor and coil angles of Tables 3-4 for every range (the sensor axes do not move
between ranges), the offsets of Table 7, the SAM-C coils of Table 9, and a mast whose
alignment drifts with the orbit's thermal cycle.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal import __version__
from fluxcal.profile import COIL_ANGLE_KEYS, SENSOR_ANGLE_KEYS, InstrumentProfile, load_profile

__all__ = ["DemoResult", "run_demo"]


@dataclass
class _Ctx:
    out: Path
    seed: int
    quick: bool
    profile: InstrumentProfile
    summary: dict[str, Any] = field(default_factory=dict)
    truth: dict[str, Any] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)
    parts: dict[str, Any] = field(default_factory=dict)
    notes: dict[str, str] = field(default_factory=dict)
    seeds: dict[str, int] = field(default_factory=dict)
    inputs_used: dict[str, Path] = field(default_factory=dict)

    def inputs(self, name: str) -> Path:
        d = self.out / "inputs" / name
        d.mkdir(parents=True, exist_ok=True)
        return d

    @property
    def cal(self) -> Path:
        d = self.out / "calibrations"
        d.mkdir(parents=True, exist_ok=True)
        return d


@dataclass(frozen=True)
class DemoResult:
    """What the demo produced: the report path, the summary numbers and the output files."""

    report: Path
    summary: dict[str, Any]
    files: dict[str, Path]
    seconds: float


def _read(path: Path) -> dict[str, Any]:
    from fluxcal.calibration.documents import read_json

    return read_json(path)


def _truth_params(profile: InstrumentProfile) -> dict[int, np.ndarray]:
    """One physical sensor: Table 6 sensitivities per range, the average angles for every range."""
    sens = np.radians([profile.sensor_angles_deg[k] for k in SENSOR_ANGLE_KEYS])
    coil = np.radians([profile.coil_angles_deg[k] for k in COIL_ANGLE_KEYS])
    return {r: np.concatenate([spec.sensitivity, sens, coil]) for r, spec in profile.ranges.items()}


# ----------------------------------------------------------------------------- steps
def step_ground(ctx: _Ctx) -> None:
    """Ground campaign (section 2.1): simulate K1-K3 in all four ranges, fit, Tables 3-6, Fig. 3."""
    from fluxcal.calibration.documents import GroundDocument
    from fluxcal.ground import GroundFitter, load_campaign
    from fluxcal.simulate.ground import simulate_ground

    ctx.seeds["ground campaign"] = ctx.seed
    sim = simulate_ground(ctx.profile, seed=ctx.seed, truth=_truth_params(ctx.profile),
                          disturbance_nT=0.5, samples_per_level=32 if ctx.quick else 64)
    campaign_path = sim.write(ctx.inputs("ground"))
    campaign = load_campaign(campaign_path)
    out = ctx.cal / "RESULT.json"
    GroundDocument.from_result(GroundFitter(random_state=0).fit(campaign), str(out)).to_json(out)
    ctx.files["ground"] = out
    ctx.inputs_used["ground campaign"] = campaign_path
    doc = _read(out)
    ctx.parts.update(ground=doc, ground_campaign=campaign)
    ctx.notes["ground"] = (
        "Simulated coil campaign in setups K1-K3 (eq. 6) with the applied fields of Table 2, a facility "
        "residual field with slow disturbances, 16-bit quantization and noise, fitted jointly per range (15 "
        "parameters). The simulated sensor has the same axes in every range (the average angles of Tables "
        "3-4); the paper's per-range rows are printed beside ours for comparison.")
    ctx.summary["ground_ranges_used"] = doc["average"]["ranges_used"]


def step_offsets(ctx: _Ctx) -> None:
    """Shield flips and the cooled-box sensitivity sweep (section 2.2): Table 7, Figs. 5-6."""
    from fluxcal.calibration.documents import GroundDocument, OffsetsDocument
    from fluxcal.experiments.offsets import OffsetRefit
    from fluxcal.io import write_json
    from fluxcal.offsets.campaign import (
        analyse_sweep,
        fit_shield_campaign,
        load_sensitivities,
        read_shield_campaign,
        read_sweep_campaign,
        sweep_document,
    )
    from fluxcal.simulate.shield import (
        simulate_sensitivity,
        simulate_shield,
        write_shield_campaign,
        write_sweep_campaign,
    )

    ctx.seeds["shield flips"] = ctx.seed + 1
    ctx.seeds["sensitivity sweep"] = ctx.seed + 2
    data, truth = simulate_shield(ctx.profile, seed=ctx.seed + 1, samples_per_block=16 if ctx.quick else 32)
    camp_path = write_shield_campaign(ctx.inputs("shield"), data, truth)
    camp = read_shield_campaign(camp_path)
    ground = GroundDocument.from_json(ctx.files["ground"])
    cal = load_sensitivities(camp.profile, ground, sorted(set(camp.range.tolist())))
    fits = fit_shield_campaign(camp, cal)
    out = ctx.cal / "OFFSETS.json"
    OffsetsDocument.from_results(fits, camp.profile, cal, None, version=__version__, source=str(out)).to_json(out)
    ctx.files["offsets"] = out
    # the paper's Fig. 6 pattern: a small movement of the sensor in the box, not a gain change
    sweep_data, _ = simulate_sensitivity(ctx.profile, seed=ctx.seed + 2, rotation_deg=0.7)
    sweep_path = write_sweep_campaign(ctx.inputs("sensitivity"), sweep_data)
    sweep = read_sweep_campaign(sweep_path)
    sweep_cal = load_sensitivities(sweep.profile, ground, [sweep.range])
    sweep_res = analyse_sweep(sweep, sweep_cal)
    sens_out = ctx.cal / "SENSITIVITY.json"
    write_json(sens_out, sweep_document(sweep_res, sweep, sweep_cal, version=__version__))
    ctx.files["sensitivity"] = sens_out
    ctx.inputs_used.update({"shield campaign": camp_path, "sensitivity sweep": sweep_path})
    diagnosis = _read(sens_out).get("diagnosis")
    ctx.parts.update(offsets=_read(out), offset_refit=OffsetRefit(fits, sweep_res, diagnosis, {}))
    ctx.notes["offsets"] = (
        "Sensor flips in a shield (Fig. 4 orientations) at temperature steps from -35 to 33 °C; offsets and "
        "the shield's residual field fitted together per range, with a temperature slope per axis and its "
        "significance test (the simulated truth: Table 7 offsets, no temperature dependence).")
    ctx.notes["sweep"] = ("The simulated truth is a 0.7-degree movement of the sensor in the cooled box, the pattern "
                          "the paper reports (components change by about 1.7 %, the total by less than 0.34 %).")
    ctx.summary["sensitivity_diagnosis"] = diagnosis


def step_coils(ctx: _Ctx) -> None:
    """SAM-C field models (section 3.2): turntable maps fitted (Table 9), eqs. 8, 9, 19, Figs. 8-9."""
    from fluxcal.coils.fit import fit_coil_model
    from fluxcal.coils.model import CoilModel
    from fluxcal.coils.turntable import CoilMap
    from fluxcal.experiments.coils import nominal_field_comparison, run_truncation_study
    from fluxcal.experiments.results import CoilFitView
    from fluxcal.simulate.coilmap import simulate_coil_map

    models, views = {}, {}
    for coil, name in (("A", "selene-samc-a"), ("B", "selene-samc-b")):
        ctx.seeds[f"coil map {coil}"] = ctx.seed + 10 + ord(coil)
        sim = simulate_coil_map(name, seed=ctx.seed + 10 + ord(coil))
        paths = sim.write(ctx.inputs(f"coilmap-{coil.lower()}"))
        out = ctx.cal / f"SAMC-{coil}.toml"
        cmap = CoilMap.from_toml(paths["map"])
        fit = fit_coil_model(cmap, 4, name=out.stem)
        fit.model.to_toml(out)
        ctx.files[f"coil_{coil}"] = out
        ctx.inputs_used[f"coil map {coil}"] = Path(paths["map"])
        models[coil] = CoilModel.from_toml(out, name=coil)
        views[coil] = CoilFitView(fit.residuals_nT, cmap, fit.degree, fit.noise_sigma_nT, fit.rms_residual_nT,
                                  fit.dof, bool(fit.noise_estimated))
    ctx.seeds["truncation study"] = ctx.seed + 20
    ctx.parts.update(coil_models=models, coil_fits=views, coil_paper=nominal_field_comparison(),
                     truncation=run_truncation_study(seed=ctx.seed + 20, max_degree=6 if ctx.quick else 8),
                     field_map_points=31 if ctx.quick else 61)
    ctx.notes["coils"] = (
        "The Fig. 7 experiment simulated for each coil: the coil on a turntable (0-330 degrees in 30-degree "
        "steps), the 12 magnetometers of Table 8, +2 A and -2 A (the difference cancels the ambient field and "
        "the magnetometer offsets), sensor noise; the Table 9 coefficients are the truth, fitted at degree 4 "
        "by linear least squares with covariance. The truncation study (Fig. 8) uses a physical coil "
        "(current loops by Biot-Savart), which carries every degree.")


def step_inflight(ctx: _Ctx) -> None:
    """SAM-C in flight (section 3.3): error budget (eqs. 13-27) and a day of events fitted."""
    from fluxcal.calibration.documents import AlignmentDocument
    from fluxcal.experiments.inflight import budget_comparison
    from fluxcal.inflight import fit_events
    from fluxcal.inflight.model import resolve_profile
    from fluxcal.io import write_json
    from fluxcal.simulate.samc import simulate_samc

    n_events = 48 if ctx.quick else 144
    spacing = 86400.0 / n_events
    day0 = np.datetime64(ctx.truth.setdefault("start_utc", "2008-01-01T00:00:00"), "ns")
    # start half a spacing before the day, with one more event, so the day lies inside the validity intervals
    shift = np.timedelta64(int(spacing / 2 * 1e9), "ns")
    ctx.truth["samc_shift_ns"] = -int(shift.astype(np.int64))
    ctx.seeds["SAM-C events"] = ctx.seed + 3
    sim = simulate_samc(n_events=n_events + 1, seed=ctx.seed + 3, spacing_s=spacing, start_utc=str(day0 - shift))
    events = ctx.inputs("samc") / "EVENTS.csv"
    sim.write_csv(events)
    write_json(ctx.inputs("samc") / "truth.json", sim.truth.to_dict())
    prof = resolve_profile("selene-lmag")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_events(events, prof)
    out = ctx.cal / "ALIGNMENT.json"
    AlignmentDocument.from_fit(fit, prof.name, __version__, source=str(out)).to_json(out)
    ctx.files["alignment"] = out
    ctx.inputs_used["SAM-C events"] = events
    ctx.truth["samc"] = sim.truth
    doc = _read(out)
    ctx.parts.update(alignment=doc, alignment_truth=sim.truth.to_dict(), budget=budget_comparison())
    ctx.notes["alignment"] = (
        f"{n_events + 1} simulated SAM-C events over one day (coils A and B, 2.6 A triangle waveform, natural "
        "field 5-10 nT with its own variations, 0.1 nT sensor noise, range-0 quantization), with a mast "
        "alignment that drifts with the orbit's thermal cycle and jumps after eclipses; each event fitted "
        "alone and all jointly (five parameters). The truth column is the day's mean deviation.")
    ctx.summary["alignment_chi2_reduced"] = doc.get("chi2_reduced")


def orbit_field(t_s: np.ndarray, seed: int) -> np.ndarray:
    """A lunar-orbit field in the spacecraft frame, nT, shape (N, 3).

    The interplanetary field (5-8 nT, its direction turning over hours), turbulence of about
    0.4 nT with correlation times of seconds to half an hour, and on every 118-minute polar orbit a
    crustal anomaly signature of up to 1.5 nT lasting a few minutes.
    """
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


def _write_telemetry_truth(path: Path, t_ns: np.ndarray, b_sc: np.ndarray, b_seen: np.ndarray, align: Any,
                           noise_nT: float) -> None:
    """The telemetry day's truth beside its inputs (``truth.npz``, written atomically).

    Arrays: ``time_ns`` (int64, ns since 1970 UTC, the L0's sample times); ``b_sc_nT`` and
    ``b_sensor_nT`` (N, 3), the true field in the spacecraft frame and in the orthogonal
    sensor-mirror frame (the spacecraft field rotated by the true, drifting mast alignment; the
    L1's ``b_sensor`` frame), without sensor noise; ``b_sc_seen_nT`` and ``b_sensor_seen_nT``, the
    same plus the simulated white sensor noise (the field the sensor measured: an exact
    calibration returns it up to the 16-bit quantization); ``noise_nT``, that noise's one sigma.
    Fields are float32 (resolution about 1e-6 nT at 10 nT).  ``L1 − seen`` is the calibration-only
    error, ``L1 − truth`` the total one.
    """
    from fluxcal.io.atomic import atomic_write
    from fluxcal.simulate import rotation_truth

    ang, _ = align.angles_at(t_ns)
    rot = rotation_truth(ang)                                       # (N, 3, 3): spacecraft -> sensor mirror
    arrays = {"time_ns": np.asarray(t_ns, np.int64), "b_sc_nT": b_sc.astype(np.float32),
              "b_sensor_nT": np.einsum("nij,nj->ni", rot, b_sc).astype(np.float32),
              "b_sc_seen_nT": b_seen.astype(np.float32),
              "b_sensor_seen_nT": np.einsum("nij,nj->ni", rot, b_seen).astype(np.float32),
              "noise_nT": np.float64(noise_nT)}
    with atomic_write(path, "wb") as fh:
        _savez_fast(fh, arrays)


def _savez_fast(fh: Any, arrays: dict[str, np.ndarray]) -> None:
    """``numpy.savez_compressed``'s file (an .npz that ``numpy.load`` reads) at deflate level 1, not 6.

    On the demo's day (2.8 M samples, 157 MB of arrays) level 6 took 4x as long for the same size
    (89 vs 88 MiB; the float32 fields hardly compress at any level); plain ``savez`` is faster still
    but 148 MiB.
    """
    import zipfile

    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for name, a in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(a), allow_pickle=False)


def step_telemetry(ctx: _Ctx) -> None:
    """A day of orbit telemetry: raw digits from the true instrument, calibrated as ``fluxcal apply`` does."""
    from fluxcal.calibration.selene import load_calibration
    from fluxcal.experiments.telemetry import end_to_end_accuracy
    from fluxcal.pipeline.l1 import read_l1
    from fluxcal.pipeline.run import apply_file
    from fluxcal.simulate.telemetry import NEVER, Alignment, TelemetryTruth, digits_from_field, write_l0_cdf
    from fluxcal.store import CalibrationStore

    prof = ctx.profile
    rate = prof.sampling_rate_Hz
    duration = 3 * 3600.0 if ctx.quick else 86400.0
    n = int(duration * rate)
    t0 = np.datetime64(ctx.truth["start_utc"], "ns").astype(np.int64)
    t_s = np.arange(n) / rate
    t_ns = t0 + np.round(t_s * 1e9).astype(np.int64)
    ctx.seeds["telemetry noise and spikes"] = ctx.seed + 5
    ctx.seeds["orbit field"] = ctx.seed + 6
    g = np.random.default_rng(ctx.seed + 5)
    b_sc = orbit_field(t_s, ctx.seed + 6)
    # a commanded interval in range-1, and three short spikes that saturate range-0
    range_index = np.zeros(n, np.int64)
    range_index[int(0.25 * n): int(0.25 * n + (1200 if ctx.quick else 3600) * rate)] = 1
    for k in g.choice(np.arange(int(0.5 * n), n - 10), size=3, replace=False):
        b_sc[k:k + 3] *= 120.0 / np.linalg.norm(b_sc[k])
    # the true instrument: Table 6 sensitivities, average angles, Table 7 offsets, the SAM-C truth alignment
    samc = ctx.truth["samc"]
    nr = max(prof.ranges) + 1
    sens = np.array([prof.ranges[r].sensitivity for r in range(nr)])
    offs = np.array([prof.ranges[r].offset_nT for r in range(nr)])
    angles = np.radians([prof.sensor_angles_deg[k] for k in SENSOR_ANGLE_KEYS])
    ev_ns = t0 + np.round(samc.time_s * 1e9).astype(np.int64) + ctx.truth["samc_shift_ns"]
    k = len(ev_ns)
    truth_align = Alignment(np.radians(prof.attitude_deg), ev_ns, np.radians(samc.angles_deg), np.zeros((k, 3)),
                            np.full(k, NEVER[0]), np.full(k, NEVER[1]), False)
    truth_cal = TelemetryTruth(prof.name, sens, np.zeros((nr, 3, 3)), offs, np.zeros((nr, 3)), np.full(nr, np.nan),
                               np.zeros((nr, 3)), np.zeros((nr, 3)), angles, np.zeros((6, 6)), truth_align)
    noise_nT = 0.03
    temp = 20.0 * np.sin(2 * np.pi * t_s / 7080.0) - 5.0
    # white sensor noise (isotropic, so it may be added in the spacecraft frame)
    b_seen = b_sc + g.normal(0.0, noise_nT, b_sc.shape)
    digits, sat = digits_from_field(b_seen, range_index, temp, truth_cal, t_ns, prof.digit_min, prof.digit_max)
    _write_telemetry_truth(ctx.inputs("telemetry") / "truth.npz", t_ns, b_sc, b_seen, truth_align, noise_nT)
    l0 = ctx.inputs("telemetry") / "selene_lmag_l0_day.cdf"
    write_l0_cdf(l0, time_ns=t_ns, range_index=range_index, digits=digits, temperature_C=temp, instrument=prof.name)
    l1dir = ctx.out / "l1"
    l1dir.mkdir(parents=True, exist_ok=True)
    l1 = l1dir / "selene_lmag_l1_day.cdf"
    # the total sigma of the L1 adds the sensor's white noise level: the profile holds Table 1's upper bound
    # (< 0.1 nT); this simulated sensor's noise is known, so the demo states it (as a team would after measuring it)
    cal = load_calibration(ctx.files["ground"], ctx.files["offsets"], ctx.files["alignment"], None,
                           alignment_source="trend")
    sensor = cal.sensor()
    sets = [replace(cal, sensors={sensor.name: replace(sensor, noise_level_nT=noise_nT)})]
    apply_file(l0, l1, sets, progress=False)
    ctx.files["l1"] = l1
    ctx.inputs_used["L0 telemetry"] = l0
    store = ctx.cal / "calibrations.sqlite"
    with CalibrationStore(store) as st:
        st.import_files(ctx.files["ground"], ctx.files["offsets"], ctx.files["alignment"])
    ctx.files["store"] = store
    data = read_l1(l1)
    acc = end_to_end_accuracy(data, b_sc, rate_Hz=rate, seen_sc=b_seen)
    ctx.parts.update(l1=data, accuracy=acc)
    ctx.notes["telemetry"] = (
        f"{n:,} raw samples ({duration / 3600:.0f} h at {rate:g} Hz) simulated from a known lunar-orbit field "
        "through the true instrument (Table 6 sensitivities, the average Cε, Table 7 offsets, the drifting "
        f"mast of the SAM-C simulation), {noise_nT} nT sensor noise (also the noise level of the L1's total σ; "
        f"the profile's {prof.raw.get('noise_level_nT', 0.0)} nT is Table 1's upper bound), 16-bit quantization, "
        "a commanded "
        "interval in range-1 and three spikes that saturate range-0; calibrated as `fluxcal apply` does with "
        "the calibrations fitted above (the in-flight alignment's smoothed trend) and written as ISTP CDF.")
    ctx.summary["end_to_end_rms_nT"] = acc.rms_nT.tolist()
    ctx.summary["end_to_end_systematic_rms_nT"] = acc.systematic_rms_nT.tolist()
    ctx.summary["mean_reported_sigma_nT"] = acc.mean_reported_sigma_nT.tolist()
    ctx.summary["pull_std_total"] = acc.pull_std_total.tolist()
    ctx.summary["pull_std_calibration"] = acc.pull_std_calibration.tolist()
    ctx.summary["telemetry_samples"] = acc.samples
    ctx.summary["telemetry_flagged"] = data.flag_counts()
    ctx.summary["saturated_samples_simulated"] = int(sat.sum())


STEPS: list[tuple[str, Callable[[_Ctx], None]]] = [
    ("ground calibration", step_ground),
    ("zero offsets and temperature", step_offsets),
    ("SAM-C coil models", step_coils),
    ("in-flight alignment", step_inflight),
    ("calibrated telemetry", step_telemetry),
]


def run_demo(out: str | Path, seed: int = 2007, quick: bool = False, progress: bool = True,
             instrument: str = "selene-lmag") -> DemoResult:
    """Run the whole calibration on simulated data and write the report.

    Parameters
    ----------
    out : path
        Output folder, published whole or not at all: the demo is built in a hidden folder beside it
        (:func:`fluxcal.io.guard.building_folder`, the working directory while it runs, so that the
        documents name their files relative to the demo folder) and renamed into place at the end
        (:func:`fluxcal.io.guard.publish_folder`); a failed or interrupted demo removes it and leaves
        ``out`` as it was.
    seed : int
        Seed of every simulation (step k uses ``seed + k``-derived seeds).
    quick : bool
        Smaller simulations (for tests); the same steps and outputs.
    progress : bool
        Show a progress bar of the steps on stderr.
    """
    import os
    import shutil

    from fluxcal.io import guard

    t0 = time.perf_counter()
    final = Path(out)
    prof = load_profile(instrument)
    build = guard.building_folder(final)
    cwd = os.getcwd()
    try:
        os.chdir(build)
        page, ctx = _build(Path("."), seed, quick, progress, prof, t0)
        os.chdir(cwd)
        _relocate(build, final)
        guard.publish_folder(build, final)
    except BaseException:
        os.chdir(cwd)
        shutil.rmtree(build, ignore_errors=True)
        guard.forget_temporary(str(build))
        raise
    return DemoResult(final / page, ctx.summary, {k: final / v for k, v in ctx.files.items()},
                      time.perf_counter() - t0)


def _relocate(build: Path, final: Path) -> None:
    """Outputs that name the build folder by its absolute path (the report's provenance, the store's document
    sources) name ``final`` instead."""
    from fluxcal.store import CalibrationStore

    old, new = str(build.resolve()), str(final.resolve())
    for db in build.rglob("*.sqlite"):
        with CalibrationStore(db, create=False) as st:
            st.relocate_sources(old, new)
    for p in build.rglob("*"):
        if p.suffix.lower() == ".html" and p.is_file():  # (the documents name their files relative to it)
            text = p.read_text(encoding="utf-8")
            if old in text:
                p.write_text(text.replace(old, new), encoding="utf-8")


def _build(d: Path, seed: int, quick: bool, progress: bool, prof: InstrumentProfile, t0: float
           ) -> tuple[Path, _Ctx]:
    """Every step of the demo into the folder ``d``; returns the report page and the context."""
    from tqdm import tqdm

    from fluxcal.experiments.provenance import make_provenance
    from fluxcal.experiments.results import CalibrationResults, with_requirements
    from fluxcal.io import write_json
    from fluxcal.report.build import build_report

    ctx = _Ctx(d, seed, quick, prof)
    bar = tqdm(STEPS, desc="fluxcal demo", unit="step", disable=not progress)
    for name, fn in bar:
        bar.set_postfix_str(name)
        fn(ctx)
    ctx.summary["seconds"] = time.perf_counter() - t0
    settings = {"size": "quick (tests)" if quick else "full", "ground fit": "fluxcal ground fit defaults",
                "offset fit": "fluxcal offset fit defaults (alpha 0.05, reference the profile's 20 °C)",
                "coil fit": "degree 4, noise estimated from the residuals",
                "in-flight fit": "free a,b,g,x,z; background degree 3; noise estimated",
                "apply": "alignment source: the smoothed trend"}
    res = with_requirements(CalibrationResults(
        f"fluxcal {__version__}: calibration of {prof.name}", make_provenance(ctx.inputs_used, ctx.seeds, settings),
        instrument=prof.name, simulated=True, notes=ctx.notes, **ctx.parts))
    rep = build_report(res, "Every number below was computed by fluxcal from simulated experiments whose truth is "
                            "the seed paper's values; each is set beside the paper's printed value where one "
                            "exists.")
    write_json(d / "summary.json", ctx.summary)
    return rep.write(d), ctx
