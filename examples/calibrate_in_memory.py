# %% [markdown]
# # SELENE LMAG calibrated end to end in memory
#
# A notebook-style script (``# %%`` cells: open it in Jupyter/VS Code as a notebook, or run it with
# ``python examples/calibrate_in_memory.py``).  Every step is a library call on objects in memory —
# no command line, **no file is written**:
#
# 1. the ground campaign (section 2.1 of the seed paper) simulated and fitted: ``GroundResult``;
# 2. the sensor flips in a shield (section 2.2) simulated and fitted: the per-range offsets;
# 3. a day of SAM-C in-flight events (section 3) simulated and fitted: ``AlignmentFit``;
# 4. the three fits turned into one instrument-agnostic calibration with ``Calibration.from_results``;
# 5. a day of raw telemetry simulated from a known field through the *true* instrument, calibrated as
#    numpy arrays (``calibrate_arrays``) and as an ``xarray.Dataset`` (``calibrate``), compared with the
#    truth, and plotted with matplotlib (into an in-memory buffer; ``--figure PATH`` or the environment
#    variable ``FLUXCAL_EXAMPLE_FIGURE`` saves the PNG where you want it).
#
# Frames: ``b_sensor`` is the orthogonal sensor-mirror frame (``Cε⁻¹ (A M − O)``), ``b_sc`` the spacecraft
# frame (``R(α, β, γ)ᵀ b_sensor``, eq. 12, with the in-flight alignment's smoothed trend).  Units nT.
#
# The script prints ``end-to-end rms error: X nT`` (per component and total) and exits 1 if the total
# is not below 0.1 nT (the simulated sensor noise is 0.03 nT).

# %%
from __future__ import annotations

import argparse
import io
import os
import sys
import warnings
from pathlib import Path

import numpy as np

from fluxcal.calibration import Calibration, GroundDocument
from fluxcal.demo import orbit_field
from fluxcal.ground import GroundFitter
from fluxcal.inflight import fit_events
from fluxcal.offsets import Sensitivities, ShieldCampaign, fit_shield_campaign
from fluxcal.pipeline import quality
from fluxcal.pipeline.chain import calibrate, calibrate_arrays
from fluxcal.profile import COIL_ANGLE_KEYS, SENSOR_ANGLE_KEYS, load_profile
from fluxcal.simulate.ground import simulate_ground
from fluxcal.simulate.samc import simulate_samc
from fluxcal.simulate.shield import simulate_shield
from fluxcal.simulate.telemetry import NEVER, Alignment, TelemetryTruth, digits_from_field

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
parser.add_argument("--figure", default=os.environ.get("FLUXCAL_EXAMPLE_FIGURE"),
                    help="save the figure as this PNG (default: keep it in memory)")
parser.add_argument("--seed", type=int, default=2007)
args = parser.parse_args()
SEED = args.seed

profile = load_profile("selene-lmag")
print(f"instrument {profile.name}, sensor {profile.sensors[0]}, {profile.adc_bits}-bit ADC, "
      f"{len(profile.ranges)} ranges")

# %% [markdown]
# ## 1. Ground calibration
# The truth is one physical sensor: the sensitivities of Table 6 in every range and the *average* sensor
# and coil angles of Tables 3-4 (the axes do not move between ranges).

# %%
sensor_angles = np.radians([profile.sensor_angles_deg[k] for k in SENSOR_ANGLE_KEYS])
coil_angles = np.radians([profile.coil_angles_deg[k] for k in COIL_ANGLE_KEYS])
ground_truth = {r: np.concatenate([spec.sensitivity, sensor_angles, coil_angles]) for r, spec in profile.ranges.items()}
ground_sim = simulate_ground(profile, seed=SEED, truth=ground_truth, disturbance_nT=0.5, samples_per_level=32)
ground = GroundFitter(random_state=0).fit(ground_sim.campaign())         # a GroundResult, in memory
ground_doc = GroundDocument.from_result(ground)                           # RESULT.json's content, parsed
for r, rg in ground_doc.ranges.items():
    print(f"ground range {r}: sensitivity {np.array2string(rg.sensitivity, precision=6)} nT/digit")

# %% [markdown]
# ## 2. Zero offsets (sensor flips in a shield)
# The offsets fit needs the sensitivities and Cε of the ground fit: taken from the document in memory.

# %%
shield, shield_truth = simulate_shield(profile, seed=SEED + 1, samples_per_block=16)
campaign = ShieldCampaign(path=Path("<simulated shield>"), profile=profile, orientations=shield.orientations,
                          orientation=shield.orientation, range=shield.range, temperature_C=shield.temperature_C,
                          digits=shield.digits, block=None, data_path=Path("<simulated shield>"))
offsets_cal = Sensitivities(sensitivity={r: np.array(g.sensitivity) for r, g in ground_doc.ranges.items()},
                            sensitivity_sigma={r: np.array(g.sensitivity_sigma) for r, g in ground_doc.ranges.items()},
                            c_eps=np.array(ground_doc.c_epsilon), source="ground fit in memory")
offsets = fit_shield_campaign(campaign, offsets_cal)                      # {range: RangeOffsets}
for r, fit in offsets.items():
    err = fit.reported.offset_nT - shield_truth.offset_nT[r]
    print(f"offsets range {r}: {np.array2string(fit.reported.offset_nT, precision=3)} nT "
          f"(truth - fit max {np.abs(err).max():.3f} nT)")

# %% [markdown]
# ## 3. In-flight alignment (SAM-C events over one day)
# The events start half a spacing before the day so that the day lies inside the events' validity.

# %%
n_events = 24
spacing_s = 86400.0 / n_events
day0_ns = int(np.datetime64("2008-01-01T00:00:00", "ns").astype(np.int64))
shift_ns = int(spacing_s / 2 * 1e9)
samc = simulate_samc(n_events=n_events + 1, seed=SEED + 3, spacing_s=spacing_s,
                     start_utc=str(np.datetime64(day0_ns - shift_ns, "ns")))
with warnings.catch_warnings():
    warnings.simplefilter("ignore")                                     # per-event conditioning notes
    alignment = fit_events(samc.columns, profile)                         # an AlignmentFit, in memory
print(f"alignment: {len(alignment.event_estimates)} events fitted, joint chi2_red "
      f"{alignment.chi2_reduced:.2f}")

# %% [markdown]
# ## 4. One calibration from the three fits

# %%
cal = Calibration.from_results(ground, offsets, alignment, profile, alignment_source="trend")
sensor = cal.sensor()
print(f"calibration: instrument {cal.instrument}, sensor {sensor.name}, ranges {sorted(sensor.ranges)}, "
      f"frames {sensor.frame} -> {sensor.rotations[0].to_frame}")

# %% [markdown]
# ## 5. A day of telemetry: simulated through the true instrument, calibrated, compared
# The true instrument: Table 6 sensitivities, the average Cε, Table 7 offsets and the drifting mast of the
# SAM-C simulation.  1 Hz here (the instrument samples at 32 Hz) to keep the example fast.

# %%
rate_Hz = 1.0
t_s = np.arange(int(86400 * rate_Hz)) / rate_Hz
t_ns = day0_ns + np.round(t_s * 1e9).astype(np.int64)
b_true = orbit_field(t_s, SEED + 6)                                       # spacecraft frame, nT (N, 3)
range_index = np.zeros(t_s.size, np.int64)
range_index[20000:23600] = 1                                                      # one commanded hour in range 1
temperature = 20.0 * np.sin(2 * np.pi * t_s / 7080.0) - 5.0

nr = max(profile.ranges) + 1
events_ns = day0_ns - shift_ns + np.round(samc.truth.time_s * 1e9).astype(np.int64)
k = events_ns.size
true_alignment = Alignment(np.radians(profile.attitude_deg), events_ns, np.radians(samc.truth.angles_deg),
                           np.zeros((k, 3)), np.full(k, NEVER[0]), np.full(k, NEVER[1]), False)
true_instrument = TelemetryTruth(
    profile.name, np.array([profile.ranges[r].sensitivity for r in range(nr)]), np.zeros((nr, 3, 3)),
    np.array([profile.ranges[r].offset_nT for r in range(nr)]), np.zeros((nr, 3)), np.full(nr, np.nan),
    np.zeros((nr, 3)), np.zeros((nr, 3)), sensor_angles, np.zeros((6, 6)), true_alignment)
noise = np.random.default_rng(SEED + 5).normal(0.0, 0.03, b_true.shape)
digits, saturated = digits_from_field(b_true + noise, range_index, temperature, true_instrument, t_ns,
                                      profile.digit_min, profile.digit_max)

# %% [markdown]
# ### As numpy arrays (the streaming path)

# %%
arrays = calibrate_arrays(t_ns, range_index, digits, temperature, None, [cal])   # dict of numpy arrays
good = arrays["quality"] == 0
err = arrays["b_sc"][good] - b_true[good]
rms = np.sqrt(np.mean(err ** 2, axis=0))
total = float(np.sqrt(np.mean(np.sum(err ** 2, axis=1))))
print(f"numpy: {good.sum()} of {good.size} samples unflagged; "
      f"flags set: {quality.describe(int(np.bitwise_or.reduce(arrays['quality'])))}")
print(f"end-to-end rms error: x {rms[0]:.4f} y {rms[1]:.4f} z {rms[2]:.4f} total {total:.4f} nT "
      f"(mean reported sigma_total {np.mean(arrays['sigma_total_sc'][good]):.4f} nT)")

# %% [markdown]
# ### As an xarray day
# The same L0 day held as an ``xarray.Dataset``; ``calibrate`` returns an ``xarray.Dataset`` (dims time ×
# component; units, frames and the quality bits' meanings as attributes).

# %%
import xarray as xr  # noqa: E402

l0 = xr.Dataset({"digits": (("time", "component"), digits), "range": ("time", range_index),
                 "temperature_C": ("time", temperature)},
                coords={"time": t_ns.astype("datetime64[ns]"), "component": ["x", "y", "z"]})
ds = calibrate(l0["time"].values.astype(np.int64), l0["range"].values, l0["digits"].values,
               l0["temperature_C"].values, None, [cal])
same = np.array_equal(ds["b_sc"].values, arrays["b_sc"], equal_nan=True)
print(f"xarray: {dict(ds.sizes)}, b_sc units {ds['b_sc'].attrs.get('units')!r}; identical to the numpy path: {same}")

# %% [markdown]
# ### Plot (matplotlib, Agg)

# %%
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
hours = t_s / 3600.0
for i, c in enumerate("xyz"):
    axes[0].plot(hours, ds["b_sc"].values[:, i], lw=0.5, label=f"B{c}")
    axes[1].plot(hours, ds["b_sc"].values[:, i] - b_true[:, i], lw=0.3, label=f"ΔB{c}")
axes[0].set_ylabel("B_sc [nT]")
axes[1].set_ylabel("calibrated − truth [nT]")
axes[1].set_ylim(-0.3, 0.3)
axes[1].set_xlabel("hours of 2008-01-01")
axes[0].legend(loc="upper right", ncol=3, fontsize=8)
axes[0].set_title(f"{cal.instrument} {sensor.name}: one day calibrated in memory (rms {total:.3f} nT)")
buffer = io.BytesIO()
fig.savefig(buffer, format="png", dpi=80)
if args.figure:
    fig.savefig(args.figure, dpi=120)
    print(f"figure written to {args.figure}")
plt.close(fig)
print(f"figure: {buffer.getbuffer().nbytes} bytes of PNG in memory")

# %%
if not (total < 0.1 and same):
    sys.exit(1)
