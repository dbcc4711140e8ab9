"""Benchmark of coil-field synthesis (eq. 7): field, and field plus gradient tensor, at 1e6 points.

fluxcal: :meth:`fluxcal.coils.CoilModel.field` and ``field_and_gradient`` (fused numba
solid-harmonic recurrence, one thread), Cartesian points in, Cartesian (B, G) out.
Peers, measured in the same run on the same points (each is optional and skipped when not
installed): ChaosMagPy ``model_utils.synth_values``, ppigrf ``igrf_gc`` (coefficients
written to a temporary .shc file, radius scaled), and pyshtools ``SHMagCoeffs.expand``
(point by point; timed on a subset and extrapolated linearly; ppigrf likewise on one chunk).  The peers get their native
spherical inputs precomputed (not timed) and return spherical components (no rotation to
Cartesian), which favours them; large inputs are fed to them in chunks of 200,000 points
to bound their memory.  None of the peers computes the gradient tensor.

Rows (``ratio`` = baseline_seconds / seconds, > 1 means fluxcal is faster):

* ``field degree N``: baseline = the fastest peer's field (target at degree 4: ratio ≥ 3);
* ``field+gradient degree N``: baseline = the fastest peer's field alone (target: ratio ≥ 1);
* ``field degree N (numpy reference)``: fluxcal's own NumPy path, for scale.
"""

from __future__ import annotations

import datetime as dt
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import best_of as _best

RE_KM = 6371.2
CHUNK = 200_000


def _model(degree: int, seed: int = 0):
    from fluxcal.coils import CoilModel

    rng = np.random.default_rng(seed)
    n, m = [], []
    for i in range(1, degree + 1):
        for j in range(i + 1):
            n.append(i)
            m.append(j)
    n_arr, m_arr = np.array(n), np.array(m)
    g = rng.normal(size=n_arr.size) * 200.0 / n_arr**2
    h = rng.normal(size=n_arr.size) * 200.0 / n_arr**2 * (m_arr > 0)
    return CoilModel("bench", 2.1, 2.0, n_arr, m_arr, g, h)


def _points(count: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(count, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v * rng.uniform(2.5, 15.0, size=(count, 1))




def _chunked(fn: Callable[[slice], object], count: int) -> Callable[[], None]:
    def run() -> None:
        for s in range(0, count, CHUNK):
            fn(slice(s, min(s + CHUNK, count)))
    return run


def _peers(model, pts: np.ndarray, quick: bool, tmp: Path) -> dict[str, tuple[float, str]]:
    """Seconds for each installed peer's field at all points (and its version)."""
    out: dict[str, tuple[float, str]] = {}
    r = np.linalg.norm(pts, axis=1)
    th = np.degrees(np.arccos(pts[:, 2] / r))
    ph = np.degrees(np.arctan2(pts[:, 1], pts[:, 0]))
    r_km = r / model.reference_radius_m * RE_KM
    q = model.parameters()
    N = model.degree
    P = pts.shape[0]
    try:
        import chaosmagpy
        import chaosmagpy.model_utils as cmu

        run = _chunked(lambda s: cmu.synth_values(q, r_km[s], th[s], ph[s]), P)
        out["chaosmagpy"] = (_best(run, 1 if not quick else 2), chaosmagpy.__version__)
    except ImportError:
        pass
    try:
        from importlib.metadata import version

        import ppigrf

        shc = tmp / f"bench{N}.shc"
        lines = ["# benchmark model", f"1 {N} 2 2 1", "2000.0 2010.0"]
        for n in range(1, N + 1):
            for m in range(n + 1):
                g = model.coefficient("g", n, m)
                lines.append(f"{n} {m} {g!r} {g!r}")
                if m:
                    h = model.coefficient("h", n, m)
                    lines.append(f"{n} {-m} {h!r} {h!r}")
        shc.write_text("\n".join(lines) + "\n")
        date = dt.datetime(2005, 1, 1)
        sub = min(P, CHUNK)
        t = _best(lambda: ppigrf.igrf_gc(r_km[:sub], th[:sub], ph[:sub], date, coeff_fn=str(shc), max_degree=N), 1)
        out["ppigrf"] = (t * P / sub, version("ppigrf") + ("" if sub == P else f" (timed on {sub} points, "
                                                                             "extrapolated)"))
    except ImportError:
        pass
    try:
        import pyshtools as pysh

        cilm = np.zeros((2, N + 1, N + 1))
        for n in range(1, N + 1):
            for m in range(n + 1):
                cilm[0, n, m] = model.coefficient("g", n, m)
                cilm[1, n, m] = model.coefficient("h", n, m)
        c = pysh.SHMagCoeffs.from_array(cilm, r0=model.reference_radius_m, normalization="schmidt", csphase=1)
        sub = 5_000 if quick else 20_000
        t = _best(lambda: c.expand(r=r[:sub], lat=90.0 - th[:sub], lon=ph[:sub]), 1)
        out["pyshtools"] = (t * P / sub, pysh.__version__ + f" (timed on {sub} points, extrapolated)")
    except ImportError:
        pass
    return out


def run(quick: bool = False) -> list[dict]:
    """Benchmark rows for degree 4 and degree 13 at 1e6 points (1e5 when ``quick``)."""
    count = 100_000 if quick else 1_000_000
    pts = _points(count)
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as td:
        for degree in (4, 13):
            model = _model(degree)
            model.field_and_gradient(pts[:10])  # load the compiled kernels
            t_field = _best(lambda m=model: m.field(pts), 3)
            t_both = _best(lambda m=model: m.field_and_gradient(pts), 3)
            t_numpy = _best(lambda m=model: m.field(pts, method="numpy"), 1)
            peers = _peers(model, pts, quick, Path(td))
            if peers:
                best = min(peers, key=lambda k: peers[k][0])
                bsec, bver = peers[best]
                base = f"{best} {bver} field"
                others = "; ".join(f"{k} {v[1]}: {v[0]:.3f} s" for k, v in peers.items())
            else:
                best, bsec, base, others = None, None, "no peer installed", ""
            size = f"{count:.0e} points, degree {degree}"
            rows.append({"name": f"field degree {degree}", "seconds": t_field, "baseline": base,
                         "baseline_seconds": bsec, "ratio": None if bsec is None else bsec / t_field,
                         "note": f"{size}; ratio = peer/fluxcal (target >= 3 at degree 4); peers: {others}"})
            rows.append({"name": f"field+gradient degree {degree}", "seconds": t_both, "baseline": base,
                         "baseline_seconds": bsec, "ratio": None if bsec is None else bsec / t_both,
                         "note": f"{size}; fluxcal B and full 3x3 gradient vs the peer's field alone "
                                 "(target >= 1)"})
            rows.append({"name": f"field degree {degree} (numpy reference)", "seconds": t_numpy,
                         "baseline": "fluxcal fast kernel", "baseline_seconds": t_field,
                         "ratio": t_numpy / t_field, "note": f"{size}; ratio = numpy/fast"})
    return rows


if __name__ == "__main__":  # pragma: no cover
    for row in run():
        print(row)
