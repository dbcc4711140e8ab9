"""A wheel of fluxcal, installed read-only and used by an unprivileged user, then uninstalled: nothing left.

The wheel is built from a copy of the package's sources (``pip wheel --no-deps``: setuptools compiles
the C kernel ``fluxcal.pipeline._ckernel`` into it), installed into a fresh virtual environment whose
dependencies come from this test environment's site-packages (a ``.pth`` line, so nothing is
downloaded), and made read-only.  The user ``nobody`` (uid 65534, no writable home) then runs
``fluxcal apply`` on a small L0 file with the default engine (the compiled kernel: no note on stderr,
no numba) and with ``--engine numba`` (the JIT kernel: numba's own cache locators find no writable
place for such a user and would fail the import; fluxcal's cache must go to a private folder in the
temporary directory).
The installed files are listed before and after: nothing may be added or changed.  ``pip uninstall -y
fluxcal`` must then leave no fluxcal file behind.  Needs root (to switch to ``nobody``).
"""

from __future__ import annotations

import os
import shutil
import site
import stat
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
NOBODY = 65534

pytestmark = pytest.mark.slow


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    """Every file and folder under ``folder``: relative path -> (size, mtime ns)."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = p.lstat()
            out[str(p.relative_to(folder))] = (st.st_size if not stat.S_ISDIR(st.st_mode) else 0, st.st_mtime_ns)
    return out


def _copy_sources(dst: Path) -> None:
    """The files a wheel is built from (no build outputs of the checkout: no .so, no egg-info)."""
    for name in ("pyproject.toml", "setup.py", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, dst / name)
    shutil.copytree(ROOT / "src", dst / "src",
                    ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.pyd", "*.egg-info", "*.pyc"))


def _run(cmd: list[str], env: dict[str, str], cwd: Path, user: bool = False, timeout: float = 900
         ) -> subprocess.CompletedProcess:
    if user:
        cmd = ["setpriv", f"--reuid={NOBODY}", f"--regid={NOBODY}", "--clear-groups", *cmd]
    return subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)


def _inputs(folder: Path) -> tuple[Path, list[str]]:
    """A small L0 CDF (all ranges, switches) and the calibration files of the telemetry simulator."""
    from fluxcal.simulate.telemetry import simulate_telemetry, true_calibration, write_calibration_files, write_l0_cdf

    sim = simulate_telemetry(3000, seed=4)
    l0 = folder / "l0.cdf"
    write_l0_cdf(l0, time_ns=sim.time_ns, range_index=sim.range, digits=sim.digits.astype(np.int32),
                 temperature_C=sim.temperature_C, instrument="selene-lmag")  # names itself: nothing to note
    files = write_calibration_files(folder, true_calibration())
    return l0, ["--ground", str(files["ground"]), "--offsets", str(files["offsets"]), "--alignment",
                str(files["alignment"]), "--no-progress"]


def test_wheel_installed_read_only_used_by_nobody_and_uninstalled_leaves_nothing():
    if sys.platform != "linux" or os.geteuid() != 0 or shutil.which("setpriv") is None:
        pytest.skip("needs root on Linux with setpriv, to run fluxcal as the unprivileged user nobody")
    has_cc = any(shutil.which(c) for c in ("cc", "gcc", "clang"))
    work = Path(tempfile.mkdtemp(prefix="fluxcal-wheel-"))
    try:
        os.chmod(work, 0o755)  # nobody reads the inputs and the installed package from here
        src, wheels, venv = work / "src-copy", work / "wheels", work / "venv"
        src.mkdir()
        _copy_sources(src)
        env = {k: v for k, v in os.environ.items()
               if not k.startswith(("PYTHON", "NUMBA_", "FLUXCAL_", "XDG_")) and k != "VIRTUAL_ENV"}
        pip = [sys.executable, "-m", "pip", "--disable-pip-version-check"]
        r = _run([*pip, "wheel", "--no-deps", "--quiet", "-w", str(wheels), str(src)], env, work)
        assert r.returncode == 0, r.stderr[-3000:]
        (wheel,) = wheels.glob("fluxcal-*.whl")
        if has_cc:  # built for this interpreter, with the kernel inside
            assert "-cp3" in wheel.name and "-linux_" in wheel.name, wheel.name
            import zipfile

            names = zipfile.ZipFile(wheel).namelist()
            assert any(n.startswith("fluxcal/pipeline/_ckernel") and n.endswith(".so") for n in names)
            assert "fluxcal/pipeline/_ckernel.pyi" in names and "fluxcal/py.typed" in names  # its types too
        r = _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], env, work)
        assert r.returncode == 0, r.stderr
        vpy = venv / "bin" / "python"
        purelib = Path(subprocess.run([str(vpy), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                      capture_output=True, text=True, env=env, check=True).stdout.strip())
        deps = [p for p in {*site.getsitepackages(), sysconfig.get_paths()["purelib"]} if Path(p).is_dir()]
        (purelib / "_fluxcal_test_deps.pth").write_text("".join(f"{p}\n" for p in sorted(deps)))
        r = _run([*pip, "--python", str(vpy), "install", "--no-deps", "--no-index", "--quiet", str(wheel)], env, work)
        assert r.returncode == 0, r.stderr[-3000:]
        script = venv / "bin" / "fluxcal"
        assert script.exists()

        data = work / "data"
        data.mkdir()
        l0, cal = _inputs(data)
        out = work / "out"
        out.mkdir()
        os.chown(out, NOBODY, NOBODY)
        tmp = work / "nobody-tmp"  # nobody's TMPDIR (so that its cache is cleaned up with the test)
        tmp.mkdir()
        os.chown(tmp, NOBODY, NOBODY)
        for p in (venv, data):  # the install (and the inputs) read-only for everybody
            for dirpath, dirnames, filenames in os.walk(p):
                for name in dirnames + filenames + [""]:
                    q = Path(dirpath) / name
                    if not q.is_symlink():
                        q.chmod(q.stat().st_mode & ~0o222)
        before = _snapshot(venv)
        user_env = {**env, "HOME": "/nonexistent", "USER": "nobody", "TMPDIR": str(tmp)}
        r = _run([str(vpy), "-c", "pass"], user_env, work, user=True)
        if r.returncode != 0:
            pytest.skip(f"the user nobody cannot run this Python ({sys.executable}): {r.stderr.strip()[-200:]}")

        # the default engine: the compiled kernel, no numba import, nothing said on stderr
        r = _run([str(script), "apply", str(l0), *cal, "--out", str(out / "a.cdf")], user_env, work, user=True)
        assert r.returncode == 0, r.stderr[-3000:]
        assert r.stderr == "", r.stderr
        probe = ("import sys, fluxcal.pipeline.chain as c; print(c.resolve_engine('auto')); "
                 "print('numba' in sys.modules)")
        r = _run([str(vpy), "-c", probe], user_env, work, user=True)
        assert r.returncode == 0, r.stderr[-3000:]
        if has_cc:
            assert r.stdout.split() == ["compiled", "False"], r.stdout

        # the JIT kernel: no home to cache in, so a private folder in TMPDIR, not the install
        r = _run([str(script), "apply", str(l0), *cal, "--engine", "numba", "--out", str(out / "b.cdf")],
                 user_env, work, user=True)
        assert r.returncode == 0, r.stderr[-3000:]
        assert r.stderr == "", r.stderr
        assert list((tmp / f"fluxcal-{NOBODY}" / "numba").rglob("*.nbi")), "numba cached nothing for nobody"

        import cdflib

        a, b = cdflib.CDF(str(out / "a.cdf")), cdflib.CDF(str(out / "b.cdf"))
        for var in ("B_sensor", "B_sc", "B_sensor_sigma", "B_sc_sigma"):
            np.testing.assert_allclose(a.varget(var), b.varget(var), rtol=1e-12, atol=1e-10, err_msg=var)
        np.testing.assert_array_equal(a.varget("quality"), b.varget("quality"))

        after = _snapshot(venv)
        assert after == before, {k: (before.get(k), after.get(k)) for k in set(before) ^ set(after) or
                                 [k for k in before if before[k] != after.get(k)]}

        for dirpath, dirnames, filenames in os.walk(venv):  # writable again for pip (as root)
            for name in dirnames + filenames + [""]:
                q = Path(dirpath) / name
                if not q.is_symlink():
                    q.chmod(q.stat().st_mode | 0o200)
        r = _run([*pip, "--python", str(vpy), "uninstall", "-y", "--quiet", "fluxcal"], env, work)
        assert r.returncode == 0, r.stderr[-3000:]
        left = [p for p in _snapshot(venv) if "fluxcal" in p.lower() and "_fluxcal_test_deps.pth" not in p]
        assert left == [], left
        assert not (venv / "bin" / "fluxcal").exists()
    finally:
        shutil.rmtree(work, ignore_errors=True)
