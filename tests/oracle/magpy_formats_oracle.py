"""MagPy's own readers on its example observatory files, run inside the MagPy environment (``.venv-magpy``).

Usage: ``.venv-magpy/bin/python tests/oracle/magpy_formats_oracle.py OUT.npz``.  Reads geomagpy's
``examples/example5.sec`` (IAGA-2002, one day of 1-second WIC data) and ``examples/example4.cdf``
(ImagCDF, four days of WIC 1-second data) with ``magpy.stream.read`` and stores, per file, the sample
times (int64 ns since 1970, UTC) and each filled column under the element code MagPy assigns it
(``col-x`` ...: H, E, Z, F, S), plus the examples folder, so the fluxcal test reads the same files.
"""

from __future__ import annotations

import os
import sys
import warnings


def main(out: str) -> None:
    warnings.filterwarnings("ignore")
    import magpy
    import numpy as np
    from magpy.stream import read

    ex = os.path.join(os.path.dirname(magpy.__file__), "examples")
    arrays: dict[str, np.ndarray] = {"examples": np.array(ex)}
    for tag, name in (("iaga", "example5.sec"), ("imagcdf", "example4.cdf")):
        st = read(os.path.join(ex, name))
        keys = st.KEYLIST
        t = st.ndarray[keys.index("time")]
        arrays[f"{tag}_file"] = np.array(name)
        arrays[f"{tag}_time"] = np.array(t, dtype="datetime64[ns]").astype(np.int64)
        for k in ("x", "y", "z", "f"):
            col = st.ndarray[keys.index(k)]
            if len(col):
                code = str(st.header.get(f"col-{k}", k)).upper()
                arrays[f"{tag}_{code}"] = np.asarray(col, dtype=np.float64)
    np.savez(out, **arrays)


if __name__ == "__main__":
    main(sys.argv[1])
