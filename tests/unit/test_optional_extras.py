"""The core install works without matplotlib and dask.distributed; what needs them names its extra.

Each check runs ``fluxcal`` in a child interpreter in which the package is hidden
(``sys.modules[name] = None``: ``import name`` then fails as if it were not installed), so the
test process's own imports do not matter.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.catalogue.harness import run_cli

ROOT = Path(__file__).resolve().parents[2]


def _fluxcal_without(hidden: list[str], argv: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    code = (
        "import sys\n"
        f"for name in {hidden!r}:\n"
        "    sys.modules[name] = None\n"
        "from fluxcal.cli.main import main\n"
        f"raise SystemExit(main({[str(a) for a in argv]!r}))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=cwd, env=env)


def _one_error_line(res: subprocess.CompletedProcess[str]) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert len(lines) == 1, lines
    assert "Traceback" not in res.stderr
    return lines[0]


@pytest.fixture(scope="module")
def telemetry(tmp_path_factory) -> Path:
    """A small simulated L0 day with its RESULT/OFFSETS/ALIGNMENT documents, two copies in l0/."""
    d = tmp_path_factory.mktemp("extras")
    res = run_cli(
        [
            "simulate",
            "telemetry",
            "--out",
            d / "l0" / "a.cdf",
            "--samples",
            "2000",
            "--seed",
            "5",
            "--calibration-dir",
            d,
        ]
    )
    assert res.code == 0, res.stderr
    os.link(d / "l0" / "a.cdf", d / "l0" / "b.cdf")
    return d


def _apply(d: Path, src: Path, out: Path, *extra: str) -> list[str]:
    return [
        "apply",
        str(src),
        "--ground",
        str(d / "RESULT.json"),
        "--offsets",
        str(d / "OFFSETS.json"),
        "--alignment",
        str(d / "ALIGNMENT.json"),
        "--out",
        str(out),
        "--no-progress",
        *extra,
    ]


@pytest.mark.parametrize("command", ["report", "demo"])
def test_report_and_demo_without_matplotlib_name_the_report_extra(command, tmp_path):
    out = tmp_path / "out"
    argv = [command, "--out", str(out)] + (["--l1", str(tmp_path / "x.cdf")] if command == "report" else [])
    line = _one_error_line(_fluxcal_without(["matplotlib"], argv, tmp_path))
    assert line == (
        f"fluxcal: error: fluxcal {command}: expected matplotlib (the optional 'report' extra), "
        "found it is not installed (pip install 'fluxcal[report]')"
    ), line
    assert not out.exists()


def test_core_apply_runs_without_matplotlib_and_distributed(telemetry, tmp_path):
    """One file, and a folder by default (in this process), with neither package importable."""
    d = telemetry
    one = _fluxcal_without(
        ["matplotlib", "distributed", "dask"], _apply(d, d / "l0" / "a.cdf", tmp_path / "a_l1.cdf"), tmp_path
    )
    assert one.returncode == 0, one.stderr[-2000:]
    assert (tmp_path / "a_l1.cdf").stat().st_size > 0
    out = tmp_path / "folder"
    out.mkdir()
    many = _fluxcal_without(["matplotlib", "distributed", "dask"], _apply(d, d / "l0", out), tmp_path)
    assert many.returncode == 0, many.stderr[-2000:]
    assert sorted(p.name for p in out.iterdir()) == ["a_l1.cdf", "b_l1.cdf"]
    assert (out / "a_l1.cdf").read_bytes() == (tmp_path / "a_l1.cdf").read_bytes()


@pytest.mark.parametrize("option", [("--workers", "2"), ("--scheduler", "tcp://127.0.0.1:1")])
def test_a_cluster_without_distributed_names_the_cluster_extra(telemetry, tmp_path, option):
    d = telemetry
    out = tmp_path / "folder"
    out.mkdir()
    line = _one_error_line(_fluxcal_without(["distributed"], _apply(d, d / "l0", out, *option), tmp_path))
    assert line == (
        f"fluxcal: error: {option[0]}: expected distributed (the optional 'cluster' extra), "
        "found it is not installed (pip install 'fluxcal[cluster]')"
    ), line
    assert list(out.iterdir()) == []


def test_local_plan_stays_in_process_without_distributed(monkeypatch, tmp_path):
    """The default plan never picks a cluster it cannot start, and says why in its note."""
    from fluxcal.pipeline import run

    files = []
    for i in range(8):
        f = tmp_path / f"{i}.cdf"
        f.write_bytes(b"\0" * 16)
        files.append(f)
    monkeypatch.setattr(run.os, "cpu_count", lambda: 8)
    monkeypatch.setattr(run, "LOCAL_CLUSTER_MIN_BYTES", 1)
    assert run._local_plan(files, None) == (8, "")
    monkeypatch.setitem(sys.modules, "distributed", None)
    assert run._local_plan(files, None) == (0, "distributed is not installed: pip install 'fluxcal[cluster]'")


def test_available_and_require_tell_absent_from_broken(monkeypatch):
    from fluxcal import _optional
    from fluxcal.errors import InputError

    assert _optional.available("matplotlib.figure")
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert not _optional.available("matplotlib")
    with pytest.raises(InputError, match=r"fluxcal\[report\]"):
        _optional.require("matplotlib.figure", "the report's figures")
    monkeypatch.delitem(sys.modules, "matplotlib")

    def broken(name: str, *a: object, **k: object) -> object:  # installed, but one of its own imports fails
        raise ModuleNotFoundError("No module named 'kiwisolver'", name="kiwisolver")

    monkeypatch.setattr(_optional.importlib, "import_module", broken)
    with pytest.raises(ModuleNotFoundError, match="kiwisolver"):
        _optional.require("matplotlib", "the report's figures")
