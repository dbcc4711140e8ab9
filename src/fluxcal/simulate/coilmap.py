"""Simulator of the SAM-C map experiment of Fig. 7 (section 3.2), with known truth.

The coil sits on a turntable turned 0-330 degrees in 30-degree steps (counter-clockwise
seen from +z); the 12 lab magnetometers of Table 8 read, for each angle, the coil field at
+2 A and at -2 A plus an ambient field (the facility residual, drifting from one angle to
the next) and each magnetometer's own offset, plus white noise.  The ± difference cancels
ambient field and offsets.  The true coil is a :class:`~fluxcal.coils.CoilModel` (e.g. the
Table 9 coefficients) or a physical :class:`~fluxcal.coils.loops.LoopCoil` (current loops
by Biot–Savart, carrying every degree).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal import __version__
from fluxcal.coils.loops import LoopCoil, samc_loop_coil
from fluxcal.coils.model import CoilModel, builtin_coil_models, load_coil_model
from fluxcal.coils.turntable import CoilMap, rz
from fluxcal.errors import InputError
from fluxcal.io.atomic import write_json
from fluxcal.profile import InstrumentProfile, load_profile

__all__ = ["SimulatedCoilMap", "resolve_truth", "simulate_coil_map"]

TRUTHS = ("selene-samc-a", "selene-samc-b", "loops-a", "loops-b")


@dataclass(frozen=True, eq=False)
class SimulatedCoilMap:
    """A simulated map and its truth.

    Attributes
    ----------
    map : CoilMap
    truth : CoilModel or LoopCoil
    ambient_nT : ndarray, shape (n_angles, 3)
        Ambient field at each turntable angle (lab frame).
    offsets_nT : dict of str to ndarray, shape (3,)
        Each magnetometer's offset.
    noise_nT : float
    seed : int or None
    """

    map: CoilMap
    truth: Any
    ambient_nT: np.ndarray
    offsets_nT: dict[str, np.ndarray] = field(repr=False)
    noise_nT: float
    seed: int | None

    def write(self, folder: str | os.PathLike[str], name: str = "map") -> dict[str, Path]:
        """Write ``map.toml``, ``map.csv``, the truth (``truth.toml`` for a model) and ``truth.json``."""
        d = Path(folder)
        d.mkdir(parents=True, exist_ok=True)
        mt = d / f"{name}.toml"
        csv = self.map.write(mt)
        out = {"map": mt, "csv": csv}
        info: dict[str, Any] = {"seed": self.seed, "noise_nT": self.noise_nT,
                                "ambient_nT": self.ambient_nT.tolist(),
                                "offsets_nT": {k: v.tolist() for k, v in self.offsets_nT.items()}}
        if isinstance(self.truth, CoilModel):
            self.truth.to_toml(d / "truth.toml")
            out["truth"] = d / "truth.toml"
            info["truth"] = {"kind": "coil-model", "name": self.truth.name, "file": "truth.toml"}
        else:
            info["truth"] = {"kind": "current-loops", "name": self.truth.name, "current_A": self.truth.current_A,
                             "loops": [{"center_m": list(lp.center), "normal": list(lp.normal),
                                        "radius_m": lp.radius_m, "turns": lp.turns} for lp in self.truth.loops]}
        info["fluxcal_version"] = __version__
        write_json(d / "truth.json", info)
        out["truth_json"] = d / "truth.json"
        return out


def resolve_truth(truth: str | os.PathLike[str] | CoilModel | LoopCoil) -> CoilModel | LoopCoil:
    """``selene-samc-a|b`` (Table 9), ``loops-a|b`` (physical stand-ins), a model path, or an object."""
    if isinstance(truth, (CoilModel, LoopCoil)):
        return truth
    s = str(truth)
    if s in ("loops-a", "loops-b"):
        return samc_loop_coil(s[-1].upper())
    if s in builtin_coil_models() or Path(s).suffix.lower() == ".toml" or Path(s).exists():
        return load_coil_model(s)
    raise InputError("--truth", None, f"one of {', '.join(TRUTHS)} or a coil model TOML file", repr(s))


def simulate_coil_map(truth: str | os.PathLike[str] | CoilModel | LoopCoil = "selene-samc-a", *,
                      profile: str | InstrumentProfile = "selene-lmag",
                      currents: Sequence[float] | None = None,
                      angles_deg: Sequence[float] | None = None,
                      positions: dict[str, Sequence[float]] | None = None,
                      noise_nT: float = 0.05, ambient_nT: Sequence[float] = (12.0, -7.0, 25.0),
                      ambient_drift_nT: float = 1.0, offset_sigma_nT: float = 3.0,
                      samples: int = 1, seed: int | None = 0) -> SimulatedCoilMap:
    """Simulate the turntable map of Fig. 7.

    Parameters
    ----------
    truth : str, path, CoilModel or LoopCoil
        See :func:`resolve_truth`.
    profile : str or InstrumentProfile
        Supplies the defaults of the ``[map_experiment]`` section (Table 8 positions,
        angles 0-330 by 30, currents ±2 A, a = 2.1 m).
    currents : sequence of float, A
    angles_deg : sequence of float, deg
    positions : dict, optional
        Lab-frame magnetometer positions, m.
    noise_nT : float
        White noise per component, one standard deviation.
    ambient_nT : (3,) nT
        Mean ambient field in the lab.
    ambient_drift_nT : float
        Standard deviation of the ambient field's change from one angle to the next
        (constant while the current is switched), nT.
    offset_sigma_nT : float
        Standard deviation of each magnetometer's offset, nT.
    samples : int
        Samples per (angle, current, magnetometer).
    seed : int or None
        Seed of the NumPy Generator.

    Returns
    -------
    SimulatedCoilMap
    """
    prof = profile if isinstance(profile, InstrumentProfile) else load_profile(profile)
    sec = prof.section("map_experiment")
    if positions is None:
        positions = sec.get("magnetometers")
    if not positions:
        raise InputError(prof.source or prof.name, "table 'map_experiment.magnetometers'",
                         "magnetometer positions", "none")
    pos = {str(k): np.asarray(v, dtype=float) for k, v in positions.items()}
    if angles_deg is None:  # the profile's turntable steps, never another instrument's
        t = sec.get("turntable_deg")
        ok = isinstance(t, dict) and all(isinstance(t.get(k), (int, float)) and not isinstance(t.get(k), bool)
                                         and np.isfinite(float(t[k])) for k in ("start", "stop", "step"))
        if not ok or not float(t["step"]) > 0 or float(t["stop"]) < float(t["start"]):
            raise InputError(prof.source or prof.name, "key 'map_experiment.turntable_deg'",
                             "the turntable angles { start, stop, step } in degrees (step > 0, stop >= start)",
                             "it is missing" if t is None else repr(t))
        angles_deg = np.arange(t["start"], t["stop"] + 0.5 * t["step"], t["step"])
    angles = np.asarray(angles_deg, dtype=float)
    if currents is None and "current_A" not in sec:
        raise InputError(prof.source or prof.name, "key 'map_experiment.current_A'",
                         "the coil currents of the map experiment (A), or currents given", "it is missing")
    cur = np.asarray(sec["current_A"] if currents is None else currents, dtype=float)
    if "reference_radius_m" not in sec:
        raise InputError(prof.source or prof.name, "key 'map_experiment.reference_radius_m'",
                         "the reference radius of the coil-map experiment", "it is missing")
    radius = float(sec["reference_radius_m"])
    coil = resolve_truth(truth)
    rng = np.random.default_rng(seed)
    labels = list(pos)
    offsets = {k: rng.normal(0.0, offset_sigma_nT, 3) for k in labels}
    amb0 = np.asarray(ambient_nT, dtype=float)
    ambient = amb0 + np.cumsum(rng.normal(0.0, ambient_drift_nT, (angles.size, 3)), axis=0)
    P = np.array([pos[k] for k in labels])
    rows_lab, rows_ang, rows_cur, rows_b = [], [], [], []
    for ia, ang in enumerate(angles):
        R = rz(np.radians(ang))
        pc = P @ R  # Rᵀ p for each row
        for I in cur:
            b_coil = coil.field(pc, current=I) @ R.T  # R B_coil
            for _ in range(samples):
                b = b_coil + ambient[ia] + np.array([offsets[k] for k in labels])
                b = b + rng.normal(0.0, noise_nT, b.shape) if noise_nT > 0 else b
                rows_lab += labels
                rows_ang += [float(ang)] * len(labels)
                rows_cur += [float(I)] * len(labels)
                rows_b.append(b)
    cmap = CoilMap(positions=pos, magnetometer=np.array(rows_lab, dtype=object),
                   turntable_deg=np.array(rows_ang), current_A=np.array(rows_cur), b_nT=np.concatenate(rows_b),
                   reference_radius_m=radius, source="simulated map")
    return SimulatedCoilMap(map=cmap, truth=coil, ambient_nT=ambient, offsets_nT=offsets, noise_nT=float(noise_nT),
                            seed=seed)
