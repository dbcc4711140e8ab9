"""Never destroy (issue 13, items 2-3): the output rules, all outputs or none, long names, Ctrl-C,
SIGTERM and SIGKILL at several moments with byte-identical reruns, a full disk for every output format.
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fluxcal.errors import InputError
from fluxcal.io import guard, write_text
from tests.catalogue._fixtures import inputs
from tests.catalogue.harness import run_cli

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _tree(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): _sha(p) for p in sorted(folder.rglob("*")) if p.is_file()}


# --------------------------------------------------------------------------- the output rules, in-process
def test_outputs_are_published_together_or_not_at_all(tmp_path):
    with pytest.raises(RuntimeError), guard.OutputSession():
        write_text(tmp_path / "a.txt", "a\n")
        write_text(tmp_path / "sub" / "b.txt", "b\n")
        assert not (tmp_path / "a.txt").exists()  # deferred: nothing visible before the end
        raise RuntimeError("the command fails after writing two outputs")
    assert sorted(tmp_path.iterdir()) == []  # neither output, no temporary, the created folder removed
    with guard.OutputSession():
        write_text(tmp_path / "a.txt", "a\n")
        write_text(tmp_path / "sub" / "b.txt", "b\n")
    assert (tmp_path / "a.txt").read_text() == "a\n" and (tmp_path / "sub" / "b.txt").read_text() == "b\n"


def test_one_name_twice_is_refused(tmp_path):
    with pytest.raises(InputError, match="two outputs"), guard.OutputSession():
        write_text(tmp_path / "a.txt", "1\n")
        write_text(tmp_path / "a.txt", "2\n")
    assert not (tmp_path / "a.txt").exists()


def test_existing_and_special_outputs(tmp_path):
    (tmp_path / "old.txt").write_text("keep\n")
    with pytest.raises(InputError, match="--overwrite"), guard.OutputSession():
        write_text(tmp_path / "old.txt", "new\n")
    assert (tmp_path / "old.txt").read_text() == "keep\n"
    with guard.OutputSession(overwrite=True):
        write_text(tmp_path / "old.txt", "new\n")
    assert (tmp_path / "old.txt").read_text() == "new\n"
    with pytest.raises(InputError, match="device node"):  # also outside a session (library use)
        write_text("/dev/null", "x\n")
    s = guard.OutputSession(overwrite=True)
    s.add_input(tmp_path / "old.txt")
    with pytest.raises(InputError, match="is the input"), s:
        write_text(tmp_path / "old.txt", "x\n")
    assert (tmp_path / "old.txt").read_text() == "new\n"


def test_legal_245_character_names_are_accepted(tmp_path):
    f = inputs(tmp_path)
    name = "r" * 240 + ".json"
    assert len(name) == 245
    res = run_cli(["ground", "fit", f["campaign"], "--out", tmp_path / name])
    assert res.code == 0, res.stderr
    assert json.loads((tmp_path / name).read_text())["instrument"] == "selene-lmag"
    l1 = "x" * 241 + ".cdf"
    res = run_cli(["apply", f["l0"], "--ground", f["ground"], "--offsets", f["offsets"], "--out", tmp_path / l1])
    assert res.code == 0, res.stderr
    assert (tmp_path / l1).stat().st_size > 0


def test_missing_output_folders_are_created(tmp_path):
    f = inputs(tmp_path)
    out = tmp_path / "new" / "deeper" / "RESULT.json"
    assert run_cli(["ground", "fit", f["campaign"], "--out", out]).code == 0
    assert out.is_file()


def test_simulate_telemetry_never_replaces_fitted_files(tmp_path):
    """RESULT/OFFSETS/ALIGNMENT.json beside --out are a user's files: refused, and the L0 is not written."""
    f = inputs(tmp_path)
    before = _tree(tmp_path)
    res = run_cli(["simulate", "telemetry", "--out", tmp_path / "new.cdf", "--samples", "100"])
    assert res.code == 2 and "--overwrite" in res.stderr
    assert _tree(tmp_path) == before
    res = run_cli(["simulate", "telemetry", "--out", tmp_path / "new.cdf", "--samples", "100", "--overwrite"])
    assert res.code == 0, res.stderr
    assert (tmp_path / "new.cdf").is_file() and f["ground"].is_file()


def test_a_refused_rerun_without_overwrite_leaves_the_first_result(tmp_path):
    f = inputs(tmp_path)
    out = tmp_path / "R.json"
    assert run_cli(["ground", "fit", f["campaign"], "--out", out]).code == 0
    first = _sha(out)
    r = run_cli(["ground", "fit", f["campaign"], "--out", out])
    assert r.code == 2 and "--overwrite" in r.stderr and _sha(out) == first
    assert run_cli(["ground", "fit", f["campaign"], "--out", out, "--overwrite"]).code == 0
    assert _sha(out) == first  # a rerun writes the same bytes


# --------------------------------------------------------------------------- signals, in subprocesses
def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT / "src"), "FLUXCAL_DEBUG": ""}


def _start(argv: list[str], cwd: Path, **kw) -> subprocess.Popen:
    return subprocess.Popen([PY, "-m", "fluxcal", *map(str, argv)], cwd=cwd, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, **kw)


@pytest.fixture(scope="module")
def telemetry(tmp_path_factory):
    d = tmp_path_factory.mktemp("telemetry")
    res = run_cli(["simulate", "telemetry", "--out", d / "l0" / "day.cdf", "--samples", "50000", "--seed", "3",
                   "--calibration-dir", d])
    assert res.code == 0, res.stderr
    return d


def _apply_argv(d: Path, src: Path, out: Path, *extra: str) -> list[str]:
    return ["apply", src, "--ground", d / "RESULT.json", "--offsets", d / "OFFSETS.json", "--alignment",
            d / "ALIGNMENT.json", "--out", out, "--no-progress", *extra]


def _no_temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if ".part" in p.name]


def _wait_for_work(p: subprocess.Popen, folder: Path, timeout: float = 90.0) -> float:
    """Wait until the run has opened its temporary output (it is past start-up); returns the seconds waited."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout and p.poll() is None:
        if folder.exists() and _no_temporaries(folder):
            break
        time.sleep(0.02)
    return time.monotonic() - t0


@pytest.mark.slow
def test_sigint_sigterm_sigkill_during_apply_then_identical_rerun(telemetry, tmp_path):
    d = telemetry
    ref = tmp_path / "ref.cdf"
    out = tmp_path / "work" / "l1.cdf"  # the output's name is in its attributes: the reference is made there too
    t0 = time.monotonic()
    p = _start(_apply_argv(d, d / "l0" / "day.cdf", out), tmp_path)
    assert p.wait(timeout=120) == 0, p.stderr.read().decode()
    full = time.monotonic() - t0
    out.rename(ref)
    codes = []
    for sig, frac in ((signal.SIGINT, 0.05), (signal.SIGINT, 0.4), (signal.SIGTERM, 0.2), (signal.SIGKILL, 0.3)):
        p = _start(_apply_argv(d, d / "l0" / "day.cdf", out, "--overwrite"), tmp_path)
        waited = _wait_for_work(p, out.parent)
        time.sleep(frac * max(full - waited, 0.2))
        p.send_signal(sig)
        code = p.wait(timeout=60)
        err = p.stderr.read().decode()
        codes.append(code)
        if code == 0:  # it finished first: then the output is complete and identical
            assert _sha(out) == _sha(ref)
            out.unlink()
        else:
            # 130/143 from fluxcal's handlers; -SIGINT/-SIGTERM if the signal came while the interpreter was
            # still importing (before fluxcal's code ran: nothing to clean up)
            expected = {signal.SIGINT: (130, -signal.SIGINT), signal.SIGTERM: (143, -signal.SIGTERM),
                        signal.SIGKILL: (-signal.SIGKILL,)}[sig]
            assert code in expected, (sig, code, err)
            if sig == signal.SIGKILL and out.exists():  # killed after its atomic publish: then it is complete
                assert _sha(out) == _sha(ref), "a SIGKILL left a published output that differs"
                out.unlink()
            assert not out.exists(), f"{sig.name} at {frac}: an output was published ({code}, {err!r})"
            if code in (130, 143):
                assert len([ln for ln in err.splitlines() if ln.strip()]) == 1 and "interrupted" in err, err
                assert _no_temporaries(tmp_path / "work") == [], "a temporary file survived the interrupt"
    p = _start(_apply_argv(d, d / "l0" / "day.cdf", out, "--overwrite"), tmp_path)
    assert p.wait(timeout=120) == 0, p.stderr.read().decode()
    assert _sha(out) == _sha(ref), "the rerun after the kills differs"
    assert any(c in (130, 143) for c in codes), f"no run was interrupted while working: {codes}"


@pytest.mark.slow
def test_sigint_and_sigkill_in_folder_mode_then_identical_rerun(telemetry, tmp_path):
    d = telemetry
    src = tmp_path / "l0"
    src.mkdir()
    for name in ("a.cdf", "b.cdf"):
        os.link(d / "l0" / "day.cdf", src / name)
    ref = tmp_path / "ref"
    out = tmp_path / "l1"
    t0 = time.monotonic()
    p = _start(_apply_argv(d, src, out, "--workers", "1"), tmp_path)
    assert p.wait(timeout=180) == 0, p.stderr.read().decode()
    full = time.monotonic() - t0
    out.rename(ref)
    for sig, frac in ((signal.SIGINT, 0.2), (signal.SIGINT, 0.7), (signal.SIGKILL, 0.5)):
        p = _start(_apply_argv(d, src, out, "--workers", "1", "--overwrite"), tmp_path, start_new_session=True)
        waited = _wait_for_work(p, out)
        time.sleep(frac * max(full - waited, 0.2))
        if sig == signal.SIGKILL:
            os.killpg(p.pid, sig)  # the whole process group, dask workers included
        else:
            p.send_signal(sig)
        code = p.wait(timeout=90)
        # -SIGINT: the signal came after fluxcal had finished (its handlers restored) and ended the interpreter
        assert code in (0, 130, -signal.SIGINT, -signal.SIGKILL), (sig, code, p.stderr.read().decode())
        for f in out.glob("*_l1.cdf"):  # whatever was published is complete
            assert _sha(f) == _sha(ref / f.name), f"{sig.name}: {f.name} is not the complete output"
    p = _start(_apply_argv(d, src, out, "--workers", "1", "--overwrite"), tmp_path)
    assert p.wait(timeout=180) == 0, p.stderr.read().decode()
    assert _tree(out) == _tree(ref), "the folder-mode rerun differs"
    assert _no_temporaries(out) == []


# --------------------------------------------------------------------------- a full disk, every format
def _limited(argv: list[str], cwd: Path, limit: int) -> subprocess.CompletedProcess:
    def pre():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return subprocess.run([PY, "-m", "fluxcal", *map(str, argv)], cwd=cwd, env=_env(), preexec_fn=pre,
                          capture_output=True, text=True, timeout=120)


FULL_DISK = {
    "json": ["ground", "fit", "{campaign}", "--out", "{out}/R.json"],
    "toml": ["coil", "fit", "{map}", "--degree", "2", "--out", "{out}/m.toml"],
    "csv": ["apply", "{l0}", "--ground", "{ground}", "--offsets", "{offsets}", "--out", "{out}/l1.csv"],
    "cdf": ["apply", "{l0}", "--ground", "{ground}", "--offsets", "{offsets}", "--out", "{out}/l1.cdf"],
    "netcdf": ["apply", "{l0}", "--ground", "{ground}", "--offsets", "{offsets}", "--out", "{out}/l1.nc"],
    "l0-cdf": ["simulate", "telemetry", "--samples", "2000", "--out", "{out}/l0.cdf", "--calibration-dir", "{out}"],
    "sqlite": ["store", "import", "--db", "{out}/s.sqlite", "--ground", "{ground}", "--offsets", "{offsets}"],
    "export": ["store", "export", "1", "--db", "{db}", "--out", "{out}/exp"],
    "html-png": ["report", "--out", "{out}/rep", "--ground", "{ground}"],
}


@pytest.mark.parametrize("kind", list(FULL_DISK))
def test_full_disk_for_every_output_format(tmp_path, kind):
    """``ulimit -f`` (RLIMIT_FSIZE) of 512 bytes: exit 2, one line naming the output, nothing left, inputs unchanged."""
    f = inputs(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    before = _tree(tmp_path)
    argv = [a.format(**{k: str(v) for k, v in f.items()}, out=out) for a in FULL_DISK[kind]]
    res = _limited(argv, tmp_path, 512)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert len(lines) == 1 and lines[0].startswith("fluxcal: error:"), lines
    assert "Traceback" not in res.stderr
    assert sorted(out.iterdir()) == [], f"left {sorted(out.iterdir())}"
    assert _tree(tmp_path) == before


def test_folder_mode_on_dask_publishes_every_sound_file(telemetry, tmp_path):
    """The dask workers write complete temporary files; the command publishes those of the sound files, also
    when another file is refused (issue 21: the refused one is named, FolderRefused; an in-process cluster of
    threads runs the same code path as worker processes)."""
    from distributed import Client, LocalCluster

    from fluxcal.pipeline import load_calibration
    from fluxcal.pipeline.run import apply_directory

    d = telemetry
    sets = [load_calibration(d / "RESULT.json", d / "OFFSETS.json", d / "ALIGNMENT.json")]
    src = tmp_path / "l0"
    src.mkdir()
    os.link(d / "l0" / "day.cdf", src / "a.cdf")
    (src / "b.csv").write_text("time,range,mx,my,mz\nnot a time,0,1,2,3\n")
    out = tmp_path / "l1"
    out.mkdir()
    with LocalCluster(n_workers=2, processes=False, threads_per_worker=1, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        with pytest.raises(InputError, match="1 of 2 files refused") as info, guard.OutputSession():
            apply_directory(src, out, sets, client=client, progress=False)
        assert len(info.value.lines) == 1 and "b.csv" in info.value.lines[0]
        assert sorted(p.name for p in out.iterdir()) == ["a_l1.cdf"], "the sound file's output was not published"
        first = _sha(out / "a_l1.cdf")
        (src / "b.csv").unlink()
        os.link(d / "l0" / "day.cdf", src / "b.cdf")
        with guard.OutputSession(overwrite=True):
            res = apply_directory(src, out, sets, client=client, progress=False)
        assert _sha(out / "a_l1.cdf") == first  # the rerun writes the same bytes
    assert [r["ok"] for r in res] == [True, True] and all("pending" not in r for r in res)
    assert sorted(p.name for p in out.iterdir()) == ["a_l1.cdf", "b_l1.cdf"]
    assert _sha(out / "a_l1.cdf") != "" and _no_temporaries(out) == []


# --------------------------------------------------------------------------- properties


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 5), fail_at=st.one_of(st.none(), st.integers(0, 5)), overwrite=st.booleans(),
       existing=st.sets(st.integers(0, 4), max_size=3))
def test_all_or_none_for_any_failure_point(tmp_path_factory, n, fail_at, overwrite, existing):
    """Whatever fails (an exception after k outputs, an existing file without --overwrite), either every
    output has its new content, or every target is exactly as before and no temporary is left."""
    d = tmp_path_factory.mktemp("prop")
    for i in existing:
        (d / f"f{i}.txt").write_text("old\n")
    before = _tree(d)
    try:
        with guard.OutputSession(overwrite=overwrite):
            for i in range(n):
                if fail_at == i:
                    raise RuntimeError("fails here")
                write_text(d / f"f{i}.txt", f"new {i}\n")
        ok = True
    except (RuntimeError, InputError):
        ok = False
    if ok:
        assert all((d / f"f{i}.txt").read_text() == f"new {i}\n" for i in range(n))
    else:
        assert _tree(d) == before
    assert _no_temporaries(d) == [] and not guard.live_temporaries()
    assert ok == ((fail_at is None or fail_at >= n) and (overwrite or not any(i < n for i in existing)))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False, width=32), min_size=3, max_size=3))
def test_any_point_parses_as_written(xyz):
    from fluxcal.cli.main import build_parser

    text = ",".join(repr(float(v)) for v in xyz)
    args = build_parser().parse_args(["coil", "field", "selene-samc-a", "--at", text])
    assert args.at == text
