"""MagPy's own DI reduction of its example DI files, run inside the MagPy environment (``.venv-magpy``).

Usage: ``.venv-magpy/bin/python tests/oracle/magpy_absolutes_oracle.py OUT.json``.  Writes, for
``example6a.txt`` and ``example6b.txt`` reduced with ``example5.sec`` (variometer and scalar, as
MagPy's own test does), MagPy's result: D, I, F at the time of the first position, the baselines
(H, D, Z), the scale value and the examples folder, so the fluxcal test reads the same files.
MagPy prints its progress on stdout; the result goes to the file only.
"""

from __future__ import annotations

import json
import os
import sys
import warnings


def main(out: str) -> None:
    warnings.filterwarnings("ignore")
    import magpy
    from magpy.absolutes import absolute_analysis

    ex = os.path.join(os.path.dirname(magpy.__file__), "examples")
    var = os.path.join(ex, "example5.sec")
    res = {"examples": ex, "geomagpy": getattr(magpy, "__version__", "?"), "readings": {}}
    for name in ("example6a.txt", "example6b.txt"):
        st = absolute_analysis(os.path.join(ex, name), var, var)
        col = {st.header.get("col-" + k) or k: st._get_column(k) for k in st._get_key_headers()}
        res["readings"][name] = {
            "time": str(st.ndarray[0][0]), "D": float(col["d"][0]), "I": float(col["i"][0]),
            "F": float(col["f"][0]), "H_base": float(col["H-base"][0]), "D_base": float(col["D-base"][0]),
            "Z_base": float(col["Z-base"][0]), "scale_value": float(col["ScaleValueDI"][0])}
    with open(out, "w", encoding="utf-8") as fh:
        json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main(sys.argv[1])
