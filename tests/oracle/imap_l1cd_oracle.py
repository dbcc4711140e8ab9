"""IMAP MAG past L1B with imap-processing 1.0.40: mag_l1c on given L1B CDFs, and IMAP's L1D/L2 functions.

Run in a child process of the test environment (``tests/unit/test_imap_l1cd_oracle.py``)::

    python tests/oracle/imap_l1cd_oracle.py OUT_DIR JOB.json

``JOB.json``: ``{"day": "YYYY-MM-DD", "l1c": [{"name": ..., "inputs": [L1B.cdf, (L1B burst.cdf)]}, ...],
"functions": {"mago": L1B.cdf, "magi": L1B.cdf, "seed": int}}``.

* ``l1c``: imap_processing's ``mag_l1c`` on each input set (first the norm file, then an optional burst
  file), its ``epoch``, ``vectors``, ``compression_flags``, ``generated_flag`` saved to ``l1c-NAME.npz``.
  ``mag_l1c`` converts the day's window with SPICE (``str_to_et``, ``et_to_ttj2000ns``), whose kernels
  are not in the package: both are replaced by cdflib's UTC -> TT2000 (ET taken as TT2000 ns).
* ``functions``: from the two L1B files' vectors, with seeded calibration values, IMAP's own
  ``MagL1d._calibrate_and_offset_vectors`` (L2 matrices URFTOORF* and offsets), ``MagL1d.apply_spin_offsets``,
  ``MagL1d.calculate_gradiometry_offsets`` + ``apply_gradiometry_offsets`` (a full 3x3 factor),
  ``MagL2.apply_offsets`` and ``MagL2.shift_timestamps``; inputs and outputs in ``functions.npz``.
  No frame rotation is involved (the functions take vectors in the frame they are given).
* ``l2_roundtrip`` (``{"offsets_cdf": ..., "input_npz": ...}``): IMAP's ``MagL2`` (its ``__post_init__`` adds the
  offsets and time deltas) on the vectors and epochs of ``input_npz`` with an offsets CDF written by fluxcal,
  read by imap_processing's ``load_cdf``; result in ``l2-roundtrip.npz``.
* ``l1d_roundtrip`` (a list of ``{"name", "calibration_cdf", "input_npz", "day" (optional)}``): an L1D
  calibration CDF written by fluxcal, read by IMAP's ``MagAncillaryCombiner`` + ``MagL1dConfiguration``,
  applied by IMAP's L1D matrices/offsets and gradiometry functions to both sensors' vectors; result in
  ``l1d-roundtrip-NAME.npz``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np


def _patch_l1c_spice() -> None:
    import cdflib
    import imap_processing.mag.l1c.mag_l1c as l1c

    def str_to_et(s):
        s = str(s)
        return int(cdflib.cdfepoch.parse(s if "." in s else s + ".000000000"))

    l1c.str_to_et = str_to_et
    l1c.et_to_ttj2000ns = lambda et: np.int64(et)


def run_l1c(out: Path, day: np.datetime64, name: str, inputs: list[str]) -> dict:
    from imap_processing.cdf.utils import load_cdf
    from imap_processing.mag.l1c.mag_l1c import mag_l1c

    ds = [load_cdf(Path(p)) for p in inputs]
    res = mag_l1c(ds[0], day, *ds[1:])
    np.savez(out / f"l1c-{name}.npz", epoch=np.asarray(res["epoch"].values, np.int64),
             vectors=np.asarray(res["vectors"].values, np.float64),
             compression_flags=np.asarray(res["compression_flags"].values, np.float64),
             generated_flag=np.asarray(res["generated_flag"].values, np.float64))
    return {"name": name, "records": int(res["epoch"].size), "logical_source": str(res.attrs.get("Logical_source"))}


def run_functions(out: Path, mago_path: str, magi_path: str, seed: int) -> dict:
    import xarray as xr
    from imap_processing.cdf.utils import load_cdf
    from imap_processing.mag.l1d.mag_l1d_data import MagL1d
    from imap_processing.mag.l2.mag_l2_data import MagL2

    rng = np.random.default_rng(seed)
    o, i = load_cdf(Path(mago_path)), load_cdf(Path(magi_path))
    vo, vi = np.asarray(o["vectors"].values, np.float64), np.asarray(i["vectors"].values, np.float64)
    to, ti = np.asarray(o["epoch"].values, np.int64), np.asarray(i["epoch"].values, np.int64)
    # L1D step 1: L2 calibration matrices (near-identity rotations, full) and offsets per sensor and range
    m_o = np.eye(3)[:, :, None] + rng.normal(0, 1e-3, (3, 3, 4))
    m_i = np.eye(3)[:, :, None] + rng.normal(0, 1e-3, (3, 3, 4))
    offsets = rng.normal(0, 5.0, (2, 4, 3))
    me = SimpleNamespace(vectors=vo[:, :3], range=vo[:, 3], magi_vectors=vi[:, :3], magi_range=vi[:, 3],
                         apply_calibration_offset_single_vector=MagL1d.apply_calibration_offset_single_vector)
    l1d_o, l1d_i = MagL1d._calibrate_and_offset_vectors(me, xr.DataArray(m_o), xr.DataArray(m_i), offsets)
    # spin-average offsets: intervals over MAGo's span (the first before the data, one inside a gap-free stretch)
    k = 7
    sp_epoch = np.sort(rng.choice(to[1:-1], k, replace=False))
    sp_epoch[0] = to[0] - 10**9
    sp = xr.Dataset(coords={"epoch": sp_epoch})
    sp["x_offset"] = xr.DataArray(rng.normal(0, 2.0, k), dims=["epoch"])
    sp["y_offset"] = xr.DataArray(rng.normal(0, 2.0, k), dims=["epoch"])
    factor = 0.75
    spin_o = MagL1d.apply_spin_offsets(sp, to, l1d_o, factor)
    spin_i = MagL1d.apply_spin_offsets(sp, ti, l1d_i, factor)
    # gradiometry: MAGi interpolated to MAGo's epochs, a full (non-symmetric) factor
    kappa = rng.normal(0, 0.05, (3, 3)) + 0.2 * np.eye(3)
    grad = MagL1d.calculate_gradiometry_offsets(l1d_o, to, l1d_i, ti)
    grad_out = MagL1d.apply_gradiometry_offsets(grad, l1d_o, kappa)
    # L2: per-vector offsets and time deltas (ns-resolution values, both signs, up to ~2 s)
    n = to.size
    l2_off = rng.normal(0, 3.0, (n, 3))
    l2_td = np.round(rng.normal(0, 0.5, n) * 1e9) / 1e9 + rng.choice([0.0, 1e-9, -1e-9, 0.5e-9], n)
    l2_vec = MagL2.apply_offsets(l1d_o, l2_off)
    l2_t = MagL2.shift_timestamps(to, l2_td)
    np.savez(out / "functions.npz", mago_vectors=vo, magi_vectors=vi, mago_epoch=to, magi_epoch=ti,
             m_o=m_o, m_i=m_i, offsets=offsets, l1d_o=l1d_o, l1d_i=l1d_i,
             sp_epoch=sp_epoch, sp_x=sp["x_offset"].values, sp_y=sp["y_offset"].values, factor=factor,
             spin_o=spin_o, spin_i=spin_i, kappa=kappa,
             grad_diff=np.asarray(grad["gradiometer_offsets"].values, np.float64), grad_out=grad_out,
             l2_off=l2_off, l2_td=l2_td, l2_vec=l2_vec, l2_t=np.asarray(l2_t))
    return {"mago": int(to.size), "magi": int(ti.size), "l2_t_dtype": str(np.asarray(l2_t).dtype)}


def run_l2_roundtrip(out: Path, offsets_cdf: str, input_npz: str) -> dict:
    """IMAP's L2 (``MagL2``: offsets and time deltas of an offsets CDF) on the given vectors, no frame rotation."""
    from imap_processing.cdf.utils import load_cdf
    from imap_processing.mag.constants import DataMode
    from imap_processing.mag.l2.mag_l2_data import MagL2

    off = load_cdf(Path(offsets_cdf))
    data = np.load(input_npz)
    if not np.array_equal(np.asarray(off["epoch"].values, np.int64), data["epoch"]):
        raise ValueError("offsets file and data have different epochs")  # as mag_l2 requires
    l2 = MagL2(vectors=data["vectors"].copy(), epoch=data["epoch"].copy(), range=np.zeros(data["epoch"].size),
               global_attributes={}, quality_flags=off["quality_flag"].data,
               quality_bitmask=off["quality_bitmask"].data,
               data_mode=DataMode.NORM, offsets=off["offsets"].data, timedelta=off["timedeltas"].data)
    np.savez(out / "l2-roundtrip.npz", vectors=np.asarray(l2.vectors, np.float64), epoch=np.asarray(l2.epoch),
             quality_flags=np.asarray(l2.quality_flags), magnitude=np.asarray(l2.magnitude))
    return {"records": int(data["epoch"].size)}


def run_l1d_roundtrip(out: Path, calibration_cdf: str, input_npz: str, day: np.datetime64, name: str) -> dict:
    """IMAP's L1D steps with an L1D calibration CDF written by fluxcal, read by IMAP's own ``MagAncillaryCombiner``
    and ``MagL1dConfiguration``: matrices + offsets per sensor and range, then gradiometry."""
    import os
    import shutil

    import imap_data_access
    import xarray as xr
    from imap_processing.ancillary.ancillary_dataset_combiner import MagAncillaryCombiner
    from imap_processing.mag.l1d.mag_l1d_data import MagL1d, MagL1dConfiguration

    data_dir = out / f"imap-data-{name}"
    anc = data_dir / "imap" / "ancillary" / "mag"
    anc.mkdir(parents=True, exist_ok=True)
    os.environ["IMAP_DATA_DIR"] = str(data_dir)
    imap_data_access.config["DATA_DIR"] = data_dir
    fname = Path(calibration_cdf).name
    shutil.copyfile(calibration_cdf, anc / fname)
    combined = MagAncillaryCombiner([Path(fname)], day + 3).combined_dataset
    cfg = MagL1dConfiguration(combined, day)
    d = np.load(input_npz)
    me = SimpleNamespace(vectors=d["mago_vectors"], range=d["mago_range"], magi_vectors=d["magi_vectors"],
                         magi_range=d["magi_range"],
                         apply_calibration_offset_single_vector=MagL1d.apply_calibration_offset_single_vector)
    bo, bi = MagL1d._calibrate_and_offset_vectors(me, cfg.mago_calibration, cfg.magi_calibration,
                                                  cfg.calibration_offsets)
    grad = MagL1d.calculate_gradiometry_offsets(bo, d["mago_epoch"], bi, d["magi_epoch"])
    corrected = MagL1d.apply_gradiometry_offsets(grad, bo, np.asarray(cfg.gradiometer_factor))
    np.savez(out / f"l1d-roundtrip-{name}.npz", mago=bo, magi=bi, corrected=corrected,
             gradiometer_factor=np.asarray(cfg.gradiometer_factor), offsets=np.asarray(cfg.calibration_offsets))
    shutil.rmtree(data_dir, ignore_errors=True)
    assert isinstance(cfg.mago_calibration, xr.DataArray | np.ndarray)
    return {"records": int(d["mago_epoch"].size)}


def main(out_dir: str, job_path: str) -> int:
    import imap_processing

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    job = json.loads(Path(job_path).read_text())
    day = np.datetime64(job["day"])
    _patch_l1c_spice()
    manifest: dict = {"imap_processing": imap_processing.__version__, "l1c": []}
    for c in job.get("l1c", []):
        manifest["l1c"].append(run_l1c(out, day, c["name"], c["inputs"]))
    f = job.get("functions")
    if f:
        manifest["functions"] = run_functions(out, f["mago"], f["magi"], int(f["seed"]))
    r = job.get("l2_roundtrip")
    if r:
        manifest["l2_roundtrip"] = run_l2_roundtrip(out, r["offsets_cdf"], r["input_npz"])
    manifest["l1d_roundtrip"] = [run_l1d_roundtrip(out, r["calibration_cdf"], r["input_npz"],
                                                   np.datetime64(r.get("day", job["day"])), r["name"])
                                 for r in job.get("l1d_roundtrip", [])]
    (out / "manifest.json").write_text(json.dumps(manifest))
    print(json.dumps(manifest))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
