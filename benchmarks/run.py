"""Run every fluxcal benchmark and print a table of timings with ratios to their baselines.

Usage::

    .venv/bin/python benchmarks/run.py [--quick] [--only NAME ...] [--json OUT.json]

Each ``benchmarks/bench_<area>.py`` defines ``run(quick: bool = False) -> list[dict]``; a row
is ``{"name", "seconds", "baseline", "baseline_seconds", "ratio", "note"}`` where the baseline
(a peer library, a naive implementation, or the memory-bandwidth limit) is measured in the
same run on the same machine.  ``ratio`` is defined by each benchmark (its note says how);
timings are never asserted in tests.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smaller sizes (a smoke run)")
    ap.add_argument("--only", nargs="*", default=None, help="areas to run, e.g. coils pipeline")
    ap.add_argument("--json", default=None, help="also write the rows as JSON")
    args = ap.parse_args(argv)
    rows: list[dict] = []
    for path in sorted(HERE.glob("bench_*.py")):
        area = path.stem[len("bench_"):]
        if args.only and area not in args.only:
            continue
        t0 = time.perf_counter()
        print(f"== {area}", flush=True)
        try:
            out = _load(path).run(quick=args.quick)
        except Exception as exc:  # a broken benchmark must not hide the others
            print(f"   failed: {type(exc).__name__}: {exc}", flush=True)
            rows.append({"area": area, "name": "(failed)", "note": str(exc)})
            continue
        for r in out:
            r = {"area": area, **r}
            rows.append(r)
            sec = r.get("seconds")
            base = r.get("baseline_seconds")
            ratio = r.get("ratio")
            print(f"   {r.get('name', ''):<48} {sec if sec is None else f'{sec:10.4f} s'}"
                  f"  baseline {r.get('baseline', '-')}: {base if base is None else f'{base:.4f} s'}"
                  f"  ratio {ratio if ratio is None else f'{ratio:.3g}'}  {r.get('note', '')}", flush=True)
        print(f"   ({time.perf_counter() - t0:.1f} s)", flush=True)
    if args.json:
        meta = {"python": sys.version.split()[0], "machine": platform.machine(), "processor": platform.processor()}
        Path(args.json).write_text(json.dumps({"meta": meta, "rows": rows}, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
