"""IMAP MAG test files written with cdflib in the layout imap_processing writes (no imap-processing needed).

:func:`write_imap_l1a` mirrors an L1A CDF of ``imap_processing.mag.l1a.mag_l1a.generate_dataset`` +
``cdf.utils.write_cdf`` (checked against the real thing by tests/unit/test_imap_oracle.py):
``epoch`` CDF_TIME_TT2000 (N,), ``vectors`` CDF_INT8 (N, 4) with FILLVAL 2**63 − 1,
``compression_flags`` CDF_INT1 (N, 2) with FILLVAL 0, and the global ``Logical_source``.
:func:`write_imap_calibration` writes an L1B calibration CDF like imap-processing's
(``MFOTOURFO``/``MFITOURFI`` CDF_DOUBLE (3, 3, 4), ``OTS``/``ITS``, ``STARTVALIDITY``/``ENDVALIDITY``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

VEC_FILL = np.int64(9223372036854775807)
#: TT2000 of 2024-06-15T00:00:00 UTC
DAY_TT2000 = 771681669184000000


def write_imap_l1a(path: Path, vectors: np.ndarray, flags: np.ndarray | None = None,
                   epoch: np.ndarray | None = None, logical_source: str | None = "imap_mag_l1a_norm-mago",
                   skip: tuple[str, ...] = (), vector_dims: int = 4, vectors_type: str = "CDF_INT8",
                   vectors_fill: Any = VEC_FILL, flags_type: str = "CDF_INT1",
                   epoch_type: str = "CDF_TIME_TT2000", compress: int = 0) -> Path:
    """Write an IMAP MAG L1A CDF; ``vectors`` (N, 4), ``flags`` (N, 2), ``epoch`` TT2000 (N,).

    ``vectors_type``/``flags_type``/``epoch_type``: the CDF data types (imap_processing's ``write_cdf`` takes
    them from the numpy dtypes of a dataset built by hand: e.g. CDF_INT4 vectors with FILLVAL −1).
    ``compress``: the gzip level of every variable's record data (imap-processing's ``write_cdf``: 6).
    """
    import cdflib

    np_of = {"CDF_INT8": np.int64, "CDF_INT4": np.int32, "CDF_INT2": np.int16, "CDF_INT1": np.int8,
             "CDF_DOUBLE": np.float64, "CDF_FLOAT": np.float32, "CDF_REAL8": np.float64,
             "CDF_TIME_TT2000": np.int64, "CDF_EPOCH": np.float64}
    vectors = np.asarray(vectors, np_of[vectors_type])
    n = vectors.shape[0]
    flags = np.zeros((n, 2), np.int8) if flags is None else np.asarray(flags, np_of[flags_type])
    epoch = DAY_TT2000 + np.arange(n, dtype=np.int64) * 125_000_000 if epoch is None else np.asarray(epoch, np.int64)
    path.unlink(missing_ok=True)
    cdf = cdflib.cdfwrite.CDF(str(path), cdf_spec={"Majority": "Row_major", "Compressed": False, "rDim_sizes": []})
    C = cdflib.cdfwrite.CDF
    try:
        g: dict[str, Any] = {"Project": {0: "STP>Solar-Terrestrial Physics"}, "Mission_group": {0: "IMAP"},
                             "Data_type": {0: "L1A_norm-mago>Level 1A MAGo normal rate"}}
        if logical_source is not None:
            g["Logical_source"] = {0: logical_source}
        cdf.write_globalattrs(g)

        def spec(name, dtype, dims):
            return {"Variable": name, "Var_Type": "zVariable", "Data_Type": dtype, "Num_Elements": 1,
                    "Rec_Vary": True, "Dim_Sizes": dims, "Compress": compress, "Sparse": "no_sparse"}

        if "epoch" not in skip:
            e = epoch if epoch_type != "CDF_EPOCH" else epoch.astype(np.float64) / 1e6 + 63113904000000.0
            cdf.write_var(spec("epoch", getattr(C, epoch_type), []),
                          {"FILLVAL": [np.asarray(-9223372036854775808).astype(np_of[epoch_type])[()], epoch_type],
                           "VAR_TYPE": "support_data"}, e)
        if "vectors" not in skip:
            vattrs: dict[str, Any] = {"DEPEND_0": "epoch", "VAR_TYPE": "data"}
            if vectors_fill is not None:
                vattrs["FILLVAL"] = [vectors_fill, vectors_type]
            cdf.write_var(spec("vectors", getattr(C, vectors_type), [vector_dims]), vattrs,
                          np.ascontiguousarray(vectors[:, :vector_dims]))
        if "compression_flags" not in skip:
            cdf.write_var(spec("compression_flags", getattr(C, flags_type), [2]),
                          {"FILLVAL": [np.asarray(0).astype(np_of[flags_type])[()], flags_type], "DEPEND_0": "epoch",
                           "VAR_TYPE": "support_data"}, flags)
    finally:
        cdf.close()
    return path


def write_imap_calibration(path: Path, mago: np.ndarray, magi: np.ndarray, ots: Any = 0.0, its: Any = 0.0,
                           skip: tuple[str, ...] = ()) -> Path:
    """Write an IMAP L1B calibration CDF; ``mago``/``magi`` as stored, shape (3, 3, 4) (row, column, range)."""
    import cdflib

    path.unlink(missing_ok=True)
    cdf = cdflib.cdfwrite.CDF(str(path), cdf_spec={"Majority": "Row_major", "Compressed": False, "rDim_sizes": []})
    C = cdflib.cdfwrite.CDF
    try:
        cdf.write_globalattrs({"Project": {0: "IMAP"}, "Logical_source": {0: "imap_calibration"},
                               "Data_version": {0: "01"}})
        for name, value, dtype in (("STARTVALIDITY", np.int64(757339269184000000), C.CDF_TIME_TT2000),
                                   ("ENDVALIDITY", np.int64(788875269184000000), C.CDF_TIME_TT2000),
                                   ("MFOTOURFO", mago, C.CDF_DOUBLE), ("MFITOURFI", magi, C.CDF_DOUBLE),
                                   ("OTS", np.asarray(ots, np.float64), C.CDF_DOUBLE),
                                   ("ITS", np.asarray(its, np.float64), C.CDF_DOUBLE)):
            if name in skip:
                continue
            a = np.asarray(value)
            cdf.write_var({"Variable": name, "Var_Type": "zVariable", "Data_Type": dtype, "Num_Elements": 1,
                           "Rec_Vary": False, "Dim_Sizes": list(a.shape), "Compress": 0, "Sparse": "no_sparse"},
                          {"VAR_TYPE": "data"}, a)
    finally:
        cdf.close()
    return path
