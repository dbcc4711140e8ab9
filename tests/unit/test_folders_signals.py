"""Folders keep what is good, and nothing is left behind (issue 21 item 4).

- A folder of L0 files with some bad ones: each bad file is named on one stderr line, the good
  ones are written with the numbers of single-file runs, the run exits 2 with a last line saying
  how many of how many were refused.
- Two runs writing the same output: the one that loses leaves no temporary file.
- SIGINT/SIGTERM in folder mode (in this process and on a local dask cluster, also while the cluster
  starts): no ``.part`` file, no traceback, one true last line.
- The demo publishes its folder whole or not at all.
- A truncated compiled kernel is never loaded (it would end the process with SIGBUS): one warning
  line and the numba kernel's numbers.
- A closed stdout pipe ends quietly; a store that cannot be written is still read.

The subprocess tests are seeded and bounded in time (each waits at most ``WAIT_S`` seconds).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fluxcal.io import guard
from fluxcal.simulate.telemetry import simulate_telemetry, write_l0_cdf, write_l0_csv
from tests.catalogue.harness import run_cli
from tests.strategies_pipeline import write_fixtures

#: Longest wait of any subprocess test, seconds (a run that takes longer fails the test).
WAIT_S = 120.0
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def cal(tmp_path_factory) -> list[str]:
    d = tmp_path_factory.mktemp("cal")
    f = write_fixtures(d)
    return ["--ground", str(f["ground"]), "--offsets", str(f["offsets"]), "--alignment", str(f["alignment"])]


def _good(folder: Path, kind: str, k: int, n: int = 500) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / f"good{k}.{kind}"
    (write_l0_csv if kind == "csv" else write_l0_cdf)(p, simulate_telemetry(n, seed=10 + k))
    return p


def _bad(folder: Path, kind: str, k: int) -> Path:
    """Bad files of several sorts: a wrong header, an empty file, times going back; a truncated CDF, text named
    .cdf, zeros named .cdf."""
    p = folder / f"bad{k}.{kind}"
    if kind == "csv":
        p.write_text(["time,range,x\n1,2,3\n", "", "time,range,mx,my,mz\n2008-01-01T00:00:01Z,0,1,2,3\n"
                      "2008-01-01T00:00:00Z,0,1,2,3\n"][k % 3])
    else:
        good = _good(folder / "tmp", "cdf", 90 + k, 200)
        data = good.read_bytes()
        p.write_bytes([data[: len(data) // 3], b"time,range,mx,my,mz\n", b"\0" * 64][k % 3])
        shutil.rmtree(folder / "tmp")
    return p


def _l1(path: Path) -> dict[str, np.ndarray]:
    from fluxcal.pipeline.l1 import read_l1

    d = read_l1(path)
    return {"b_sc": np.asarray(d.b_sc), "b_sensor": np.asarray(d.b_sensor), "sigma_sc": np.asarray(d.sigma_sc),
            "quality": np.asarray(d.quality), "time": np.asarray(d.time)}


def _temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if ".part" in p.name] if folder.exists() else []


@pytest.mark.parametrize("kind", ["csv", "cdf", "mixed"])
def test_a_folder_with_bad_files_writes_the_good_ones(kind, cal, tmp_path):
    """2 good and 3 bad files: exit 2, one line per bad file and a last line "3 of 5 files refused"; the two
    good outputs exist and equal the single-file runs' L1 exactly (same code, same numbers)."""
    src = tmp_path / "l0"
    kinds = {"csv": ("csv", "csv"), "cdf": ("cdf", "cdf"), "mixed": ("csv", "cdf")}[kind]
    good = [_good(src, kinds[i % 2], i) for i in range(2)]
    bad = [_bad(src, kinds[(i + 1) % 2] if kind == "mixed" else kinds[0], i) for i in range(3)]
    res = run_cli(["apply", src, *cal, "--out", tmp_path / "out", "--no-progress"])
    assert res.code == 2, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("fluxcal: error:")]
    assert len(lines) == len(bad) + 1, res.stderr
    for b, line in zip(sorted(bad), lines):
        assert str(b) in line, (b, line)
    assert "3 of 5 files refused" in lines[-1] and "the other 2 output(s) are complete and written" in lines[-1]
    assert "Traceback" not in res.stderr and res.stdout == ""
    written = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert written == sorted(f"{g.stem}_l1.cdf" for g in good)
    for g in good:
        single = tmp_path / "single" / f"{g.stem}.cdf"
        r = run_cli(["apply", g, *cal, "--out", single, "--no-progress"])
        assert r.code == 0, r.stderr
        a, b = _l1(tmp_path / "out" / f"{g.stem}_l1.cdf"), _l1(single)
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert not _temporaries(tmp_path)


def test_a_folder_of_only_bad_files_writes_nothing(cal, tmp_path):
    src = tmp_path / "l0"
    src.mkdir()
    for i in range(2):
        _bad(src, "csv", i)
    res = run_cli(["apply", src, *cal, "--out", tmp_path / "out", "--no-progress"])
    assert res.code == 2
    assert "2 of 2 files refused" in res.stderr.splitlines()[-1] and "the other 0 output(s)" in res.stderr
    assert not list((tmp_path / "out").glob("*")) if (tmp_path / "out").exists() else True
    assert not _temporaries(tmp_path)


def test_apply_directory_in_a_library_publishes_the_good_outputs(tmp_path):
    """Outside a command (no output session) the good outputs are in place when FolderRefused is raised."""
    from fluxcal.pipeline.run import FolderRefused, apply_directory
    from tests.strategies_pipeline import calibration

    src = tmp_path / "l0"
    g = _good(src, "csv", 0)
    b = _bad(src, "csv", 0)
    (tmp_path / "out").mkdir()
    with pytest.raises(FolderRefused) as info:
        apply_directory(src, tmp_path / "out", [calibration()], progress=False, n_workers=1)
    assert len(info.value.lines) == 1 and str(b) in info.value.lines[0]
    assert info.value.written == [str(tmp_path / "out" / f"{g.stem}_l1.cdf")]
    assert (tmp_path / "out" / f"{g.stem}_l1.cdf").is_file() and not _temporaries(tmp_path)


def test_the_run_that_loses_a_race_for_an_output_leaves_no_temporary(tmp_path):
    """An output that appears while the command is writing it (another run published it first): the command
    is refused at publication, removes its complete temporary and leaves the other's file as it was."""
    from fluxcal.errors import InputError
    from fluxcal.io import write_text

    target = tmp_path / "x.json"
    with pytest.raises(InputError, match="written by another process while this run was making it"):
        with guard.OutputSession():
            write_text(target, "mine\n")
            target.write_text("theirs\n")  # the winner's rename
    assert target.read_text() == "theirs\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]


def _fluxcal(*args: str, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), FLUXCAL_DEBUG="")
    env.pop("FLUXCAL_DEBUG")
    return subprocess.Popen([sys.executable, "-m", "fluxcal", *map(str, args)], cwd=kw.pop("cwd", ROOT), env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_two_processes_writing_the_same_output(cal, tmp_path):
    """Two concurrent `apply` runs to one --out: one publishes, the other exits 2 in one line; no temporary."""
    src = _good(tmp_path / "l0", "cdf", 0, 200_000)
    out = tmp_path / "out" / "x.cdf"
    out.parent.mkdir()
    procs = [_fluxcal("apply", src, *cal, "--out", out, "--no-progress") for _ in range(2)]
    res = [(p.wait(timeout=WAIT_S), *p.communicate()) for p in procs]
    codes = sorted(r[0] for r in res)
    assert codes == [0, 2], res
    loser = next(r for r in res if r[0] == 2)
    assert len(loser[2].strip().splitlines()) == 1 and "x.cdf" in loser[2]
    assert [p.name for p in out.parent.iterdir()] == ["x.cdf"]


@pytest.fixture(scope="module")
def big_folder(tmp_path_factory) -> Path:
    """Two L0 CDF files of 1.5 million records each (a folder run writes for a few seconds)."""
    d = tmp_path_factory.mktemp("big") / "l0"
    d.mkdir()
    write_l0_cdf(d / "f0.cdf", simulate_telemetry(1_500_000, seed=3))
    shutil.copy(d / "f0.cdf", d / "f1.cdf")
    return d


def _wait_for(cond, limit_s: float) -> bool:
    t0 = time.monotonic()
    while time.monotonic() - t0 < limit_s:
        if cond():
            return True
        time.sleep(0.02)
    return False


def _distributed() -> bool:
    from fluxcal._optional import available

    return available("distributed")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("workers", ["1", "2"], ids=["in-process", "dask"])
def test_an_interrupted_folder_run_leaves_no_temporary(sig, workers, big_folder, cal, tmp_path):
    """Interrupted while its outputs are being written: exit 130/143, the one line "no output was written"
    is true (the folder holds nothing), no traceback, no log lines of the cluster."""
    if workers == "2" and not _distributed():
        pytest.skip("distributed is not installed")
    out = tmp_path / "out"
    p = _fluxcal("apply", big_folder, *cal, "--out", out, "--workers", workers, "--no-progress")
    try:
        assert _wait_for(lambda: bool(_temporaries(out)), WAIT_S), "no temporary output appeared"
        p.send_signal(sig)
        code = p.wait(timeout=WAIT_S)
    finally:
        p.kill()
    err = p.stderr.read()
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("fluxcal: apply:")]
    assert code == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], err
    name = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}[sig]
    assert lines == [f"fluxcal: interrupted ({name}); no output was written"], err
    assert not _temporaries(out) and not (out.exists() and any(out.iterdir()))


@pytest.mark.parametrize("delay_s", [0.6, 1.0, 1.4, 1.8])
def test_an_interrupt_while_the_cluster_starts_prints_one_line(delay_s, big_folder, cal, tmp_path):
    """SIGTERM at fixed delays after the start (the cluster's processes are being started around 1-2 s):
    one stderr line, no traceback of half-started workers, nothing written."""
    if not _distributed():
        pytest.skip("distributed is not installed")
    out = tmp_path / "out"
    p = _fluxcal("apply", big_folder, *cal, "--out", out, "--workers", "2", "--no-progress")
    try:
        time.sleep(delay_s)
        p.send_signal(signal.SIGTERM)
        code = p.wait(timeout=WAIT_S)
    finally:
        p.kill()
    err = p.stderr.read()
    assert "Traceback" not in err and "Exception" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("fluxcal: apply:")]
    if code == 0:  # (a machine so fast that the run was over: then it is complete)
        assert sorted(x.name for x in out.iterdir()) == ["f0_l1.cdf", "f1_l1.cdf"]
        return
    if code == -signal.SIGTERM:  # (a machine so loaded that the signal came before Python had started fluxcal:
        # the default action ended it before it could write anything)
        assert err == "" and not (out.exists() and any(out.iterdir())) and not _temporaries(out), err
        return
    assert code == 143 and lines == ["fluxcal: interrupted (SIGTERM); no output was written"], err
    assert not _temporaries(out)


def test_an_interrupted_demo_leaves_no_folder(tmp_path):
    """SIGINT once the demo has written its first inputs (in its hidden build folder): neither the demo
    folder nor the build folder remains, and the last line says so."""
    pytest.importorskip("matplotlib")
    p = _fluxcal("demo", "--out", "demo", "--quick", "--no-progress", cwd=tmp_path)
    try:
        assert _wait_for(lambda: any((b / "inputs").is_dir() for b in tmp_path.glob(".demo.*.part")), WAIT_S)
        assert not (tmp_path / "demo" / "inputs").exists()  # nothing half-written where the user looks
        p.send_signal(signal.SIGINT)
        code = p.wait(timeout=WAIT_S)
    finally:
        p.kill()
    err = p.stderr.read()
    assert code == 130, err
    assert err.strip().splitlines()[-1] == "fluxcal: interrupted (SIGINT); no output was written"
    assert sorted(x.name for x in tmp_path.iterdir()) == []


def test_publish_folder_whole(tmp_path):
    """A new name, an empty folder, an earlier output with a file of the user's: each replaced in one step,
    the user's file kept."""
    for case in ("new", "empty", "earlier"):
        final = tmp_path / case
        if case != "new":
            final.mkdir()
        if case == "earlier":
            (final / "report.html").write_text("old\n")
            (final / "mine.txt").write_text("the user's\n")
        build = guard.building_folder(final)
        assert build.parent == tmp_path and build.name.startswith(f".{case}.")
        assert str(build) in guard.live_temporaries()
        (build / "report.html").write_text("new\n")
        guard.publish_folder(build, final)
        assert (final / "report.html").read_text() == "new\n" and not build.exists()
        assert str(build) not in guard.live_temporaries()
        if case == "earlier":
            assert (final / "mine.txt").read_text() == "the user's\n"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["earlier", "empty", "new"]


# --------------------------------------------------------------------------- the compiled kernel
def _kernel() -> Path:
    from fluxcal.pipeline._kernel_file import kernel_path

    path = kernel_path()
    if path is None or not path.endswith(".so"):
        pytest.skip("no compiled ELF kernel installed")
    return Path(path)


def test_a_truncated_elf_is_recognised(tmp_path):
    from fluxcal.pipeline._kernel_file import elf_problem

    data = _kernel().read_bytes()
    assert elf_problem(_kernel()) is None
    rng = np.random.default_rng(21)
    cuts = [len(data) - 1, len(data) // 2, 20_000, 100, 10, *rng.integers(16, len(data) - 1, 8)]
    for n in cuts:
        p = tmp_path / "k.so"
        p.write_bytes(data[: int(n)])
        why = elf_problem(p)
        assert why is not None and ("truncated" in why or "shorter" in why), (n, why)
    (tmp_path / "text.so").write_text("not an ELF file at all\n")
    assert elf_problem(tmp_path / "text.so") is None  # not judged: the import says what it is


@pytest.mark.parametrize("damage", ["cut", "garbage"])
def test_a_truncated_kernel_falls_back_to_the_jit_kernel(damage, cal, tmp_path):
    """The kernel found at import is a copy cut at 20,000 bytes (loading it ends the process with SIGBUS), or
    seeded random bytes of the build's length (the loader refuses it): `apply` warns in one line, runs the
    numba kernel and writes exactly what --engine numba writes."""
    data = _kernel().read_bytes()
    cut = tmp_path / "_ckernel_cut.so"
    if damage == "cut":
        cut.write_bytes(data[:20_000])
    else:
        cut.write_bytes(np.random.default_rng(4).integers(0, 256, len(data), dtype=np.uint8).tobytes())
    l0 = _good(tmp_path / "l0", "cdf", 0, 3000)
    script = (
        "import importlib.util, sys\n"
        "class Finder:\n"
        "    @staticmethod\n"
        "    def find_spec(name, path=None, target=None):\n"
        "        if name == 'fluxcal.pipeline._ckernel':\n"
        f"            return importlib.util.spec_from_file_location(name, {str(cut)!r})\n"
        "        return None\n"
        "sys.meta_path.insert(0, Finder)\n"
        "from fluxcal.cli.main import main\n"
        "sys.exit(main(sys.argv[1:]))\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", script, "apply", str(l0), *cal, "--out", str(tmp_path / "a.cdf"),
                        "--no-progress"], env=env, capture_output=True, text=True, timeout=WAIT_S)
    assert r.returncode == 0, (r.returncode, r.stderr)
    warn = [ln for ln in r.stderr.splitlines() if "compiled kernel" in ln]
    said = "truncated" if damage == "cut" else "does not load"
    assert len(warn) == 1 and warn[0].startswith("fluxcal: warning:") and said in warn[0], r.stderr
    ref = run_cli(["apply", l0, *cal, "--out", tmp_path / "b.cdf", "--no-progress", "--engine", "numba"])
    assert ref.code == 0, ref.stderr
    a, b = _l1(tmp_path / "a.cdf"), _l1(tmp_path / "b.cdf")
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


# --------------------------------------------------------------------------- pipes and read-only stores
@pytest.mark.parametrize("reader", ["true", "head -1", "head -c 10"])
def test_a_closed_pipe_ends_quietly(reader, tmp_path):
    """`fluxcal info X | head -1` and a long `store show --documents` into a reader that stops early: exit 0
    or 141 (the shell's status of a tool ended by the closed pipe), nothing on stderr, never exit 2."""
    db = _store(tmp_path)
    f = write_fixtures(tmp_path)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for args in (f"info {f['ground']}", f"store show 1 --store {db} --documents"):
        cmd = f"set -o pipefail; {sys.executable} -m fluxcal {args} | {reader}"
        for _ in range(3):  # the reader may close before or after fluxcal writes: both are quiet
            r = subprocess.run(["bash", "-c", cmd], env=env, capture_output=True, text=True, timeout=WAIT_S)
            assert r.returncode in (0, 141), (args, r.returncode, r.stderr)
            assert r.stderr == "", r.stderr


def _store(tmp_path: Path) -> Path:
    f = write_fixtures(tmp_path)
    db = tmp_path / "ro" / "cal.sqlite"
    db.parent.mkdir()
    from fluxcal.store import CalibrationStore

    with CalibrationStore(db) as st:
        st.import_files(f["ground"], f["offsets"], f["alignment"])
    return db


def test_a_store_that_cannot_be_written_is_read_read_only(tmp_path, monkeypatch):
    """Opened to be read and not writable: read-only and immutable (no -wal/-shm created, no lock); a write
    to it is refused in one line."""
    from fluxcal.errors import InputError
    from fluxcal.store import CalibrationStore, sqlite

    db = _store(tmp_path)
    monkeypatch.setattr(sqlite, "_writable", lambda p: False)
    before = sorted(x.name for x in db.parent.iterdir())
    with CalibrationStore(db, create=False) as st:
        assert st.readonly
        sets = st.list()
        assert len(sets) == 1 and st.layer(sets[0].id).docs
        with pytest.raises(InputError, match="read-only"):
            st.relocate_sources("/a", "/b")
    assert sorted(x.name for x in db.parent.iterdir()) == before


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("setpriv") is None, reason="needs root and setpriv")
def test_a_store_on_a_read_only_folder_serves_show_and_apply(cal):
    """As an unprivileged user (nobody), a store in a folder and file without write permission: `store show`
    and `apply --store` exit 0, and apply's L1 equals the one made from the documents."""
    import tempfile

    tmp_path = Path(tempfile.mkdtemp(prefix="fluxcal-ro-"))  # in /tmp, searchable by nobody
    try:
        _read_only_store_run(tmp_path, cal)
    finally:
        for d in (tmp_path / "ro", tmp_path):
            os.chmod(d, 0o755)
        shutil.rmtree(tmp_path)


def _read_only_store_run(tmp_path: Path, cal: list[str]) -> None:
    os.chmod(tmp_path, 0o755)
    db = _store(tmp_path)
    l0 = _good(tmp_path / "l0", "csv", 0, 300)
    out = tmp_path / "w"
    out.mkdir()
    os.chmod(db, 0o444)
    os.chmod(db.parent, 0o555)
    os.chmod(out, 0o777)
    for p in [*tmp_path.parents, ROOT]:
        if os.stat(p).st_mode & 0o001 == 0:
            pytest.skip(f"{p} is not searchable by nobody")
    env = dict(os.environ, PYTHONPATH=str(ROOT), HOME=str(out), XDG_CACHE_HOME=str(out / "cache"))
    base = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", sys.executable, "-m", "fluxcal"]
    r = subprocess.run([*base, "store", "show", "1", "--store", str(db)], env=env, capture_output=True, text=True,
                       timeout=WAIT_S)
    assert r.returncode == 0 and '"instrument": "selene-lmag"' in r.stdout, r.stderr
    r = subprocess.run([*base, "apply", str(l0), "--store", str(db), "--out", str(out / "a.cdf"), "--no-progress"],
                       env=env, capture_output=True, text=True, timeout=WAIT_S)
    assert r.returncode == 0, r.stderr
    assert sorted(x.name for x in db.parent.iterdir()) == ["cal.sqlite"]
    ref = run_cli(["apply", l0, *cal, "--out", tmp_path / "b.cdf", "--no-progress"])
    assert ref.code == 0, ref.stderr
    a, b = _l1(out / "a.cdf"), _l1(tmp_path / "b.cdf")
    np.testing.assert_array_equal(a["b_sc"], b["b_sc"])


def test_the_warnings_of_the_written_outputs_are_shown(cal, tmp_path, monkeypatch):
    """A folder run with one refused file publishes the others: the warnings raised while they were made are
    shown (one line each, before the error lines), as they are for a run where every file is sound."""
    import warnings

    from fluxcal.errors import FluxcalWarning
    from fluxcal.pipeline import run

    original = run.apply_file

    def warning_apply(l0, *a, **kw):
        warnings.warn(f"test warning for {Path(l0).name}", FluxcalWarning, stacklevel=2)
        return original(l0, *a, **kw)

    monkeypatch.setattr(run, "apply_file", warning_apply)
    src = tmp_path / "l0"
    _good(src, "csv", 0)
    _bad(src, "csv", 0)
    res = run_cli(["apply", src, *cal, "--out", tmp_path / "out", "--no-progress"])
    assert res.code == 2
    lines = res.stderr.splitlines()
    shown = [i for i, ln in enumerate(lines) if ln == "fluxcal: warning: FluxcalWarning: test warning for good0.csv"]
    errors = [i for i, ln in enumerate(lines) if ln.startswith("fluxcal: error:")]
    assert len(shown) == 1 and len(errors) == 2 and shown[0] < errors[0], res.stderr
    assert (tmp_path / "out" / "good0_l1.cdf").is_file()


def test_a_closed_pipe_keeps_the_outputs_written(cal, tmp_path, monkeypatch):
    """`fluxcal apply ... | head -0`: the summary cannot be printed, but the L1 is complete: it is published
    (outputs are regular files, never the pipe), and the command ends quietly with 141."""
    import io

    from fluxcal.cli.main import main

    class ClosedPipe(io.StringIO):
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

    l0 = _good(tmp_path / "l0", "csv", 0)
    err = io.StringIO()
    monkeypatch.setattr(sys, "stdout", ClosedPipe())
    monkeypatch.setattr(sys, "stderr", err)
    code = main(["apply", str(l0), *cal, "--out", str(tmp_path / "l1.cdf"), "--no-progress"])
    assert code == 141 and "error" not in err.getvalue(), err.getvalue()
    assert _l1(tmp_path / "l1.cdf")["b_sc"].shape == (500, 3)
    assert not _temporaries(tmp_path)
