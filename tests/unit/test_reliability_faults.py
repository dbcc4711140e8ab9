"""Faults (issue 8): a killed run leaves nothing that looks like an output and a rerun completes
identically; disk full and read-only output folders give exit 2 with one clean line.

* SIGKILL from outside at several moments of ``fluxcal inflight fit`` on 100 events (a real
  subprocess, ``python -m fluxcal``), and SIGKILL from inside at the two most dangerous
  moments of the atomic write (in ``fsync``: data written but not durable; just before the
  ``rename``) for several commands.  Afterwards no output file exists (or the previous output
  is intact, byte for byte), the only leftovers are hidden ``.NAME.*.part`` temporaries, and a
  rerun writes exactly the bytes of an undisturbed run.
* Disk full: ``os.fsync`` raising ``ENOSPC``; read-only folder: ``tempfile.mkstemp`` raising
  ``EROFS`` (the tests may run as root, for whom ``chmod`` does not stop writes).
"""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from tests.catalogue.harness import run_cli

ROOT = Path(__file__).resolve().parents[2]
PY = str(ROOT / ".venv" / "bin" / "python") if (ROOT / ".venv" / "bin" / "python").exists() else sys.executable

# --------------------------------------------------------------------------- inputs


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Valid inputs of several commands (written once)."""
    from tests.catalogue import test_ground as tg
    from tests.catalogue import test_natural as tn
    from tests.catalogue import test_offsets as to
    from tests.catalogue.test_coils import MAP_TOML, _map_rows
    from tests.strategies_pipeline import good_rows, write_fixtures, write_l0_csv_rows

    d = tmp_path_factory.mktemp("fault-inputs")
    res = run_cli(["simulate", "samc", "--events", "100", "--seed", "1", "--out", str(d / "EVENTS.csv")])
    assert res.code == 0, res.stderr
    (d / "ground").mkdir()
    tg._write(d / "ground")
    (d / "offset").mkdir()
    to._write(d / "offset")
    tn._write(d, "sw.csv", "time,bx,by,bz", tn._sw_rows())
    tn._write(d, "sc.csv", "time,bx,by,bz,f", tn._sc_rows())
    (d / "cal").mkdir()
    write_fixtures(d / "cal")
    write_l0_csv_rows(d / "l0.csv", good_rows(200))
    (d / "coil").mkdir()
    (d / "coil" / "map.toml").write_text(MAP_TOML)
    (d / "coil" / "map.csv").write_text("magnetometer,turntable_deg,current_A,bx,by,bz\n" + "\n".join(_map_rows()))
    return {"root": d}


def _commands(d: Path, out: Path) -> dict[str, list[str]]:
    """argv (without ``fluxcal``) of each command, writing ``out``."""
    cal = d / "cal"
    apply = ["apply", str(d / "l0.csv"), "--ground", str(cal / "RESULT.json"), "--offsets",
             str(cal / "OFFSETS.json"), "--alignment", str(cal / "ALIGNMENT.json"), "--out"]
    return {
        "ground fit": ["ground", "fit", str(d / "ground" / "CAMPAIGN.toml"), "--out", str(out)],
        "offset fit": ["offset", "fit", str(d / "offset" / "CAMPAIGN.toml"), "--out", str(out)],
        "inflight fit": ["inflight", "fit", str(d / "EVENTS.csv"), "--out", str(out)],
        "offset inflight": ["offset", "inflight", str(d / "sw.csv"), "--out", str(out)],
        "scalar fit": ["scalar", "fit", str(d / "sc.csv"), "--out", str(out)],
        "apply csv": [*apply, str(out.with_suffix(".csv"))],
        "apply cdf": [*apply, str(out.with_suffix(".cdf"))],
        "coil fit": ["coil", "fit", str(d / "coil" / "map.toml"), "--degree", "1", "--out",
                     str(out.with_suffix(".toml"))],
    }


def _target(argv: list[str]) -> Path:
    return Path(argv[-1]) if argv[-2] == "--out" else Path(argv[argv.index("--out") + 1])


def _leftovers(folder: Path, target: Path) -> list[Path]:
    """Files other than hidden ``.NAME.*.part*`` temporaries of ``target``."""
    return [p for p in folder.iterdir()
            if not (p.name.startswith(f".{target.name}.") and ".part" in p.name)]


# --------------------------------------------------------------------------- SIGKILL

#: A child that runs the CLI with a hook that SIGKILLs itself at the named moment.
_HOOKED = """
import os, signal, sys
moment = sys.argv[1]
def die(*a, **k):
    os.kill(os.getpid(), signal.SIGKILL)
if moment == "fsync":
    os.fsync = die
elif moment == "replace":
    os.replace = die
from fluxcal.cli.main import main
sys.exit(main(sys.argv[2:]))
"""


def _run(argv: list[str], moment: str | None = None, **kw) -> subprocess.Popen:
    cmd = [PY, "-c", _HOOKED, moment, *argv] if moment else [PY, "-m", "fluxcal", *argv]
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


@pytest.mark.slow
def test_sigkill_during_inflight_fit_leaves_no_output_and_rerun_is_identical(inputs, tmp_path):
    d = inputs["root"]
    ref = tmp_path / "ref"
    ref.mkdir()
    argv_ref = _commands(d, ref / "ALIGNMENT.json")["inflight fit"]
    t0 = time.monotonic()
    p = _run(argv_ref)
    assert p.wait(timeout=120) == 0, p.stderr.read().decode()
    full = time.monotonic() - t0
    work = tmp_path / "work"
    work.mkdir()
    argv = _commands(d, work / "ALIGNMENT.json")["inflight fit"]
    for frac in (0.15, 0.5, 0.8, 0.95):
        p = _run(argv)
        time.sleep(frac * full)
        p.send_signal(signal.SIGKILL)
        code = p.wait(timeout=60)
        assert code in (0, -signal.SIGKILL)
        out = work / "ALIGNMENT.json"
        if out.exists():  # killed after the rename (or finished): then the output is complete
            assert out.read_bytes() == (ref / "ALIGNMENT.json").read_bytes(), f"partial output at {frac}"
            out.unlink()
        assert _leftovers(work, out) == [], "a killed run left an output behind"
    p = _run(argv)
    assert p.wait(timeout=120) == 0, p.stderr.read().decode()
    assert (work / "ALIGNMENT.json").read_bytes() == (ref / "ALIGNMENT.json").read_bytes()


@pytest.mark.slow
@pytest.mark.parametrize("command", ["ground fit", "inflight fit", "apply cdf", "coil fit"])
@pytest.mark.parametrize("moment", ["fsync", "replace"])
def test_sigkill_inside_the_atomic_write(inputs, tmp_path, command, moment):
    """Killed with the data written (in fsync) or just before the rename: no new output, the old one intact."""
    d = inputs["root"]
    argv = [*_commands(d, tmp_path / "OUT.json")[command], "--overwrite"]  # an existing output: --overwrite
    target = _target(argv)
    old = b"previous output, must survive\n"
    target.write_bytes(old)
    p = _run(argv, moment)
    code = p.wait(timeout=120)
    assert code == -signal.SIGKILL, p.stderr.read().decode()
    assert target.read_bytes() == old
    assert [x for x in _leftovers(tmp_path, target) if x != target] == []
    res = run_cli(argv)                      # the rerun completes and replaces the old output
    assert res.code == 0, res.stderr
    assert target.read_bytes() != old and target.stat().st_size > 0


# --------------------------------------------------------------------------- disk full, read-only


def _enospc(*a, **k):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _erofs(*a, **k):
    raise OSError(errno.EROFS, os.strerror(errno.EROFS))


@pytest.mark.parametrize("command", ["ground fit", "offset fit", "inflight fit", "offset inflight", "scalar fit",
                                     "apply csv", "apply cdf", "coil fit"])
@pytest.mark.parametrize("fault", ["disk-full", "read-only"])
def test_disk_full_and_read_only_give_one_clean_line(inputs, tmp_path, monkeypatch, command, fault):
    d = inputs["root"]
    argv = _commands(d, tmp_path / "OUT.json")[command]
    if fault == "disk-full":
        monkeypatch.setattr(os, "fsync", _enospc)
    else:
        monkeypatch.setattr(tempfile, "mkstemp", _erofs)
        monkeypatch.setattr(tempfile, "mkdtemp", _erofs)
    res = run_cli(argv)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.code == 2, res.stderr
    assert len(lines) == 1 and "Traceback" not in res.stderr, lines
    want = "No space left on device" if fault == "disk-full" else "Read-only file system"
    assert want in lines[0], lines[0]
    assert _target(argv).name in lines[0]
    assert list(tmp_path.iterdir()) == [], f"left behind: {list(tmp_path.iterdir())}"
