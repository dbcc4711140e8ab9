"""The process entry point defers the standard-library modules cdflib imports and a run never uses
(fluxcal.cli._startup): ``urllib.request`` and, through it, http.client, ssl, socket and email."""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap

NETWORK = ("urllib.request", "http.client", "ssl", "socket", "email.parser")


def _run(code: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    return ast.literal_eval(out.stdout.strip().splitlines()[-1])


def _real(names: tuple[str, ...]) -> str:
    """Code printing which of ``names`` are really imported (a stand-in does not count)."""
    return (f"from fluxcal.cli._startup import _Deferred\n"
            f"print(sorted(m for m in {names!r} if m in sys.modules and not isinstance(sys.modules[m], _Deferred)))")


def test_apply_of_a_cdf_never_loads_the_network_modules(tmp_path):
    """``fluxcal apply`` of an L0 CDF through the process entry point: cdflib reads and writes without them."""
    from fluxcal.simulate.telemetry import simulate_telemetry, true_calibration, write_calibration_files, write_l0_cdf

    l0 = write_l0_cdf(tmp_path / "l0.cdf", simulate_telemetry(n=300, seed=4))
    files = write_calibration_files(tmp_path, true_calibration())
    argv = ["fluxcal", "apply", str(l0), "--ground", str(files["ground"]), "--offsets", str(files["offsets"]),
            "--alignment", str(files["alignment"]), "--out", str(tmp_path / "l1.cdf"), "--no-progress"]
    code = (f"import contextlib, io, sys\nsys.argv = {argv!r}\nfrom fluxcal.cli.main import entry\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n    assert entry() == 0\n" + _real(NETWORK))
    assert _run(code) == []
    assert (tmp_path / "l1.cdf").stat().st_size > 0


def test_the_deferred_module_loads_on_first_use_and_is_then_the_real_one():
    """A stand-in until used; ``urllib.request.X``, ``from urllib.request import X`` and ``import urllib.request``
    then all give the real module's names, and it is imported once."""
    code = ("import sys\nfrom fluxcal.cli._startup import _Deferred, defer_unused_modules\n"
            "assert defer_unused_modules() == ['urllib.request']\n"
            "assert defer_unused_modules() == []\n"
            "import cdflib\n"
            "assert isinstance(sys.modules['urllib.request'], _Deferred) and 'http.client' not in sys.modules\n"
            "import urllib.request\n"
            "stub = urllib.request\n"
            "req = urllib.request.Request('http://example.invalid/x.cdf')\n"
            "assert req.full_url == 'http://example.invalid/x.cdf'\n"
            "from urllib.request import urlopen, Request\n"
            "real = sys.modules['urllib.request']\n"
            "assert not isinstance(real, _Deferred) and urllib.request is real and Request is real.Request\n"
            "assert stub.urlopen is real.urlopen is urlopen\n"
            "import urllib.request as again\n"
            "assert again is real\n" + _real(NETWORK[:2]))
    assert _run(code) == ["http.client", "urllib.request"]


def test_an_already_imported_module_is_left_alone():
    code = ("import sys, urllib.request\nfrom fluxcal.cli._startup import defer_unused_modules\n"
            "before = sys.modules['urllib.request']\nassert defer_unused_modules() == []\n"
            "print([sys.modules['urllib.request'] is before])")
    assert _run(code) == [True]


def test_observatory_apply_loads_neither_the_telemetry_pipeline_nor_cdflib(tmp_path):
    """``fluxcal apply VARIO.min --calibration STATE --out ADJ.min`` (IAGA-2002, USGS's Boulder month and its horizontal
    adjusted state) imports the observatory apply path alone: not the telemetry pipeline, not the SELENE
    calibration documents, not the DI-flux or adjusted-fit modules, not cdflib (fluxcal's own imports
    43 -> 9 ms for this command, ``python -X importtime``)."""
    from pathlib import Path

    data = Path(__file__).resolve().parents[1] / "data" / "observatory" / "usgs-bou"
    argv = ["fluxcal", "apply", str(data / "BOU202005vmin.min"), "--calibration", str(data / "adjbou_state_HE_.json"),
            "--out", str(tmp_path / "adj.min"), "--no-progress"]
    names = ("fluxcal.pipeline", "fluxcal.calibration", "fluxcal.observatory.absolutes", "fluxcal.observatory.adjusted",
             "cdflib", "scipy")
    code = (f"import contextlib, io, sys\nsys.argv = {argv!r}\nfrom fluxcal.cli.main import entry\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n    assert entry() == 0\n" + _real(names))
    assert _run(code) == []
    assert (tmp_path / "adj.min").stat().st_size > 0


def test_imap_apply_loads_the_model_but_not_the_documents_nor_the_spin_reader(tmp_path):
    """``fluxcal apply L1A.cdf --calibration IMAP_CAL.cdf --out L1B.cdf`` imports the calibration model and the
    IMAP path only: not the SELENE calibration documents (RESULT/OFFSETS/ALIGNMENT/SCALAR.json readers), not the
    SPIN.json reader (a CDF calibration is no SPIN.json), not numba or scipy (the packages' exports load on first
    use: ``fluxcal.pipeline`` and ``fluxcal.calibration`` are PEP 562 modules)."""
    import numpy as np

    from fluxcal.calibration.imap import builtin_calibration_path
    from tests.imap_fixtures import write_imap_l1a

    rng = np.random.default_rng(5)
    vectors = np.concatenate([rng.integers(-3000, 3000, (500, 3)), np.zeros((500, 1), np.int64)], axis=1)
    l1a = write_imap_l1a(tmp_path / "imap_mag_l1a_norm-mago_20240615_v001.cdf", vectors)
    argv = ["fluxcal", "apply", str(l1a), "--calibration", str(builtin_calibration_path()), "--out",
            str(tmp_path / "l1b.cdf"), "--no-progress"]
    names = ("fluxcal.calibration.documents", "fluxcal.calibration.selene", "fluxcal.pipeline.spin_reader",
             "fluxcal.calibration.model", "numba", "scipy")
    code = (f"import contextlib, io, sys\nsys.argv = {argv!r}\nfrom fluxcal.cli.main import entry\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n    assert entry() == 0\n" + _real(names))
    assert _run(code) == ["fluxcal.calibration.model"]
    assert (tmp_path / "l1b.cdf").stat().st_size > 0


def test_apply_runs_with_one_blas_thread_unless_the_user_says_otherwise():
    """``apply`` (no threaded BLAS work) sets OPENBLAS_NUM_THREADS=1 before numpy is imported; a value the user
    set is kept; other commands, and a process that has imported numpy already, are left alone."""
    import os

    from fluxcal.cli._startup import single_blas_thread

    code = ("import os, sys\nfrom fluxcal.cli._startup import single_blas_thread\n"
            "assert 'numpy' not in sys.modules  # the entry point runs before numpy is imported\n"
            "done = single_blas_thread(sys.argv[1:])\nimport numpy\n"
            "print([done, os.environ.get('OPENBLAS_NUM_THREADS')])")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}

    def run(*argv: str, **extra: str) -> list:
        out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120,
                             check=True, env={**env, **extra})
        return ast.literal_eval(out.stdout.strip().splitlines()[-1])

    assert run("apply", "x.cdf") == [True, "1"]
    assert run("apply", "x.cdf", OPENBLAS_NUM_THREADS="2") == [False, "2"]
    assert run("ground", "fit") == [False, None]
    assert run() == [False, None]
    import numpy  # noqa: F401  (this process has it: nothing is set)

    assert single_blas_thread(["apply"]) is False


def test_the_entry_point_imports_no_numpy_before_it_sets_the_blas_threads():
    """``fluxcal.cli.main`` (what the console script and ``python -m fluxcal`` import first) loads no numpy, so
    the variable set by :func:`fluxcal.cli._startup.single_blas_thread` reaches OpenBLAS."""
    assert _run("import sys\nfrom fluxcal.cli.main import entry\nprint(['numpy' in sys.modules])") == [False]


def test_lazy_exports_resolve_to_their_modules_objects_and_nothing_else():
    """Every export of ``fluxcal.pipeline`` and ``fluxcal.calibration`` is its module's own object, loaded only
    when asked for; ``dir`` lists them; an unknown name is an AttributeError naming the package."""
    code = textwrap.dedent("""
        import importlib, sys
        import fluxcal.pipeline as p, fluxcal.calibration as c
        assert "fluxcal.pipeline.run" not in sys.modules and "fluxcal.calibration.documents" not in sys.modules
        for pkg in (p, c):
            for name, mod in pkg._EXPORTS.items():
                assert name in dir(pkg), name
                assert getattr(pkg, name) is getattr(importlib.import_module(mod), name), name
                assert name in vars(pkg), name  # kept: the next access is a plain attribute
        from fluxcal.pipeline import quality
        assert quality is sys.modules["fluxcal.pipeline.quality"] and "quality" in dir(p)
        try:
            p.no_such_name
        except AttributeError as exc:
            assert "fluxcal.pipeline" in str(exc) and "no_such_name" in str(exc), exc
        else:
            raise AssertionError("an unknown name resolved")
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
