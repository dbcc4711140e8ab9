"""The I/O floor of ``fluxcal apply``: read the same L0 whole and write the same L1 variables once each.

Usage::

    .venv/bin/python benchmarks/io_floor.py L0.(cdf|csv) OUT.cdf

No calibration: the L0 file is read in one go (cdflib ``varget`` of every variable, or
``pandas.read_csv`` with typed columns and vectorised ISO time parsing), the L1 arrays of
the right shapes and types are made from it with one cheap operation each (the record-varying
variables of fluxcal's L1 CDF, :data:`L1_VARIABLES`: ``Epoch``, the (N, 3) doubles ``B_sensor``,
``B_sc`` and their four sigmas, ``quality`` UINT2, ``range`` INT1, ``calibration_set`` INT2), and
each is written with one cdflib ``write_var`` call, with no attributes.  It imports numpy, pandas
(CSV only) and cdflib, nothing of fluxcal.  ``benchmarks/bench_io.py`` runs it alternately
with ``fluxcal apply`` on the same file and reports the ratio.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

#: The record-varying variables of fluxcal's L1 CDF: (chunk key, CDF name, dtype, values per record).
#: A copy of ``fluxcal.pipeline.writers.CDFWriter._VARS`` (``tests/unit/test_benchmarks.py`` checks
#: they agree): the floor must not import fluxcal's pipeline, whose import (numba) is fluxcal's cost.
L1_VARIABLES = (("epoch", "Epoch", "<i8", 1), ("b_sensor", "B_sensor", "<f8", 3), ("b_sc", "B_sc", "<f8", 3),
                ("sigma_sensor", "B_sensor_sigma", "<f8", 3), ("sigma_sc", "B_sc_sigma", "<f8", 3),
                ("quality", "quality", "<u2", 1), ("range", "range", "<i1", 1),
                ("sigma_total_sensor", "B_sensor_sigma_total", "<f8", 3),
                ("sigma_total_sc", "B_sc_sigma_total", "<f8", 3), ("set_index", "calibration_set", "<i2", 1))


def read_l0(path: Path) -> dict[str, np.ndarray]:
    """The L0 columns: ``tt2000`` (int64), ``digits`` (N, 3), ``range``."""
    if path.suffix.lower() == ".cdf":
        import cdflib

        cdf = cdflib.CDF(str(path))
        return {"tt2000": np.asarray(cdf.varget("Epoch"), np.int64), "digits": np.asarray(cdf.varget("digits")),
                "range": np.asarray(cdf.varget("range")), "temperature_C": np.asarray(cdf.varget("temperature_C"))}
    import pandas as pd

    df = pd.read_csv(path, dtype={"range": np.float64, "mx": np.float64, "my": np.float64, "mz": np.float64,
                                  "temperature_C": np.float64}, engine="c")
    t = pd.to_datetime(df["time"], format="ISO8601", utc=True).dt.as_unit("ns").astype("int64").to_numpy()
    return {"tt2000": t, "digits": df[["mx", "my", "mz"]].to_numpy(), "range": df["range"].to_numpy(),
            "temperature_C": df["temperature_C"].to_numpy()}


def write_l1(path: Path, l0: dict[str, np.ndarray]) -> None:
    """Every record-varying variable of fluxcal's L1 CDF (the writer's own list), one ``write_var`` each."""
    import cdflib

    variables = L1_VARIABLES
    C = cdflib.cdfwrite.CDF
    types = {"<i8": C.CDF_TIME_TT2000, "<f8": C.CDF_DOUBLE, "<u2": C.CDF_UINT2, "<i1": C.CDF_INT1, "<i2": C.CDF_INT2,
             "<i4": C.CDF_INT4, "<u1": C.CDF_UINT1, "<u4": C.CDF_UINT4, "<f4": C.CDF_FLOAT}
    d = l0["digits"].astype(np.float64)
    n = d.shape[0]
    cdf = C(str(path), cdf_spec={"Majority": "Row_major", "Compressed": False}, delete=True)
    try:
        for k, (_key, name, dt, nval) in enumerate(variables):
            if dt == "<i8":
                data = l0["tt2000"]
            elif dt == "<f8":
                data = d * (0.1 + k)           # one cheap operation per variable, like a calibration's output
            elif name == "range":
                data = np.nan_to_num(l0["range"]).astype(np.int8)
            else:
                data = np.zeros((n, nval) if nval > 1 else n, np.dtype(dt))
            cdf.write_var({"Variable": name, "Var_Type": "zVariable", "Data_Type": types[dt], "Num_Elements": 1,
                           "Rec_Vary": True, "Dim_Sizes": [nval] if nval > 1 else [], "Compress": 0}, None, data)
    finally:
        cdf.close()


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    write_l1(Path(args[1]), read_l0(Path(args[0])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
