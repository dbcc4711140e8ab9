"""Scalar calibration of a real observatory fluxgate: Conrad Observatory (WIC), LEMI036.

The data: ``magpy/examples/example4.cdf`` shipped in the geomagpy package on PyPI (INTERMAGNET
ImagCDF, 1 s H, E, Z of the LEMI036 fluxgate, the scalar F of a GP20S3 potassium magnetometer,
two temperatures, 2024-05-09 to 2024-05-12 — the storm of 10-11 May 2024).  Licence: CC BY 4.0;
"The results presented rely on data collected at the Conrad Observatory. We thank GeoSphere
Austria for supporting its operation."

This script obtains the file from the package (``pip download --no-deps geomagpy``; the sdist is
a tar archive, nothing is installed), or takes a file given with ``--data``, fits the scalar
calibration (the library call behind ``fluxcal scalar fit``) on all of it with all nine
parameters free and with only the offsets free, and prints what the data can and cannot determine.
``--write-excerpt DIR`` also writes the small excerpt kept in ``tests/data/``.

Usage::

    python examples/natural_real_data.py [--cache ~/.cache/fluxcal] [--write-excerpt tests/data]
    python examples/natural_real_data.py --data tests/data/conrad_wic_2024-05-10T17_900s.cdf   # offline
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tarfile
import tempfile
import zipfile
from pathlib import Path

import numpy as np

MEMBER = "magpy/examples/example4.cdf"
PACKAGE = "geomagpy"
ATTRIBUTION = ("The results presented rely on data collected at the Conrad Observatory. "
               "We thank GeoSphere Austria for supporting its operation.")


def obtain(cache: Path, version: str | None = None) -> Path:
    """Download the geomagpy distribution (no install) and extract ``example4.cdf`` into ``cache``."""
    target = cache / "example4.cdf"
    if target.exists():
        return target
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        spec = f"{PACKAGE}=={version}" if version else PACKAGE
        subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", spec, "-d", tmp], check=True)
        for dist in Path(tmp).iterdir():
            if dist.suffix == ".whl" or dist.name.endswith(".zip"):
                with zipfile.ZipFile(dist) as z:
                    name = next(n for n in z.namelist() if n.endswith(MEMBER))
                    target.write_bytes(z.read(name))
            elif dist.name.endswith((".tar.gz", ".tgz")):
                with tarfile.open(dist) as t:
                    m = next(m for m in t.getmembers() if m.name.endswith(MEMBER))
                    fh = t.extractfile(m)
                    assert fh is not None
                    target.write_bytes(fh.read())
            if target.exists():
                break
    if not target.exists():
        raise SystemExit(f"{MEMBER} not found in the {PACKAGE} distribution")
    return target


def write_excerpt(cdf_path: Path, out: Path, step: int = 120, cdf_records: int = 900) -> None:
    """Write ``conrad_wic_2024-05-09_12_every120s.csv`` and a small ImagCDF-layout excerpt."""
    import cdflib

    c = cdflib.CDF(str(cdf_path))
    t = np.asarray(cdflib.cdfepoch.to_datetime(c.varget("DataTimes")), dtype="datetime64[ms]")
    cols = {k: np.asarray(c.varget(v), dtype=float) for k, v in (
        ("bx", "GeomagneticFieldH"), ("by", "GeomagneticFieldE"), ("bz", "GeomagneticFieldZ"),
        ("f", "GeomagneticFieldS"), ("t_sensor_C", "Temperature1"), ("t_electronics_C", "Temperature2"))}
    ok = np.all([np.isfinite(v) for v in cols.values()], axis=0)
    idx = np.flatnonzero(ok)[::step]
    out.mkdir(parents=True, exist_ok=True)
    csv = out / "conrad_wic_2024-05-09_12_every120s.csv"
    with open(csv, "w", encoding="utf-8") as fh:
        fh.write("time," + ",".join(cols) + "\n")
        ts = np.datetime_as_string(t[idx], unit="s")
        for i, ti in zip(idx, ts, strict=True):
            fh.write(f"{ti}Z," + ",".join(f"{cols[k][i]:.3f}" for k in cols) + "\n")
    # the CDF excerpt keeps the original variable names and the original 1 s sampling
    start = int(np.searchsorted(t, np.datetime64("2024-05-10T17:00:00")))
    sl = slice(start, start + cdf_records)
    path = out / "conrad_wic_2024-05-10T17_900s.cdf"
    if path.exists():
        path.unlink()
    w = cdflib.cdfwrite.CDF(str(path), cdf_spec={"Majority": "Row_major", "Compressed": False})
    try:
        ga = c.globalattsget()
        keep = ("IagaCode", "ObservatoryName", "Institution", "TermsOfUse", "SensorName", "SensorType",
                "SecondarySensorID", "ElementsRecorded", "FormatDescription", "FormatVersion")
        w.write_globalattrs({k: {0: str(ga[k][0])} for k in keep if k in ga}
                            | {"Excerpt": {0: f"records {start}..{start + cdf_records - 1} of {MEMBER} "
                                              f"from the {PACKAGE} package"}})
        tt = np.asarray(c.varget("DataTimes"))[sl]
        w.write_var({"Variable": "DataTimes", "Data_Type": w.CDF_TIME_TT2000, "Num_Elements": 1, "Rec_Vary": True,
                     "Dim_Sizes": []}, {"FIELDNAM": "Time"}, tt)
        for v in ("GeomagneticFieldH", "GeomagneticFieldE", "GeomagneticFieldZ", "GeomagneticFieldS",
                  "Temperature1", "Temperature2"):
            att = c.varattsget(v)
            attrs = {"DEPEND_0": "DataTimes", "FIELDNAM": str(att.get("FIELDNAM", v)),
                     "UNITS": str(att.get("UNITS", "")), "FILLVAL": [float("nan"), "CDF_DOUBLE"]}
            w.write_var({"Variable": v, "Data_Type": w.CDF_DOUBLE, "Num_Elements": 1, "Rec_Vary": True,
                         "Dim_Sizes": []}, attrs, np.asarray(c.varget(v), dtype=float)[sl])
    finally:
        w.close()
    print(f"wrote {csv} ({csv.stat().st_size} bytes) and {path} ({path.stat().st_size} bytes)")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "fluxcal")
    ap.add_argument("--version", default=None, help="geomagpy version (default: the latest)")
    ap.add_argument("--data", type=Path, default=None, help="use this CDF or CSV instead of downloading")
    ap.add_argument("--write-excerpt", type=Path, default=None, metavar="DIR")
    ap.add_argument("--out", type=Path, default=Path("real-data-output"))
    args = ap.parse_args(argv)
    cdf = args.data if args.data is not None else obtain(args.cache, args.version)
    print(f"data: {cdf}")
    if args.write_excerpt:
        write_excerpt(cdf, args.write_excerpt)
    from fluxcal.io import write_json
    from fluxcal.natural._data import read_natural
    from fluxcal.natural.scalar import fit_scalar

    data = read_natural(cdf, need_scalar=True, min_rows=1)
    args.out.mkdir(parents=True, exist_ok=True)
    held = ("scale_x", "scale_y", "scale_z", "nonorth_xy_deg", "nonorth_xz_deg", "nonorth_yz_deg")
    runs: dict[str, dict[str, None]] = {"all-free": {}, "offsets-only": dict.fromkeys(held)}
    for name, hold in runs.items():
        res = fit_scalar(data.b, data.f, hold=hold, source=str(cdf))
        names = list(res.parameter_names)
        summary = {"run": name, "samples": res.n, "condition_number": res.condition_number,
                   "parameters": dict(zip(names, res.parameters.tolist(), strict=True)),
                   "sigma": dict(zip(names, res.sigma.tolist(), strict=True)),
                   "residual_mean_nT_before": res.residual_mean_before,
                   "residual_std_nT_before": res.residual_std_before,
                   "residual_mean_nT_after": res.residual_mean_after,
                   "residual_std_nT_after": res.residual_std_after,
                   **{k: v for k, v in res.to_dict().items() if k in (
                       "undetermined", "determined", "undetermined_combinations", "sigma_method",
                       "sigma_method_detail")}}
        write_json(args.out / f"scalar-{name}.json", summary)
        print(f"\n== {name}: condition number {res.condition_number:.3g}, {res.n} samples")
        print(f"|B| - F before: mean {res.residual_mean_before:+.3f} nT, std {res.residual_std_before:.4f} nT")
        print(f"|B| - F after:  mean {res.residual_mean_after:+.3f} nT, std {res.residual_std_after:.4f} nT")
        for k, v, sg in zip(names, res.parameters, res.sigma, strict=True):
            print(f"  {k:16s} {v:12.6g} +- {sg:.3g}")
        print(f"sigma method: {res.sigma_method} ({res.sigma_method_detail})")
        for c, v, sg in zip(res.determined_names, res.determined_value_nT, res.determined_sigma_nT, strict=True):
            print(f"  determined   {v:+10.4f} +- {sg:.4f} nT-equivalent  {c}")
        for c, sg in zip(res.undetermined, res.undetermined_sigma_nT, strict=True):
            print(f"  undetermined (1 sigma if freed {sg:.3g} nT-equivalent; held at the prior)  {c}")


if __name__ == "__main__":
    main()
