"""Packaging: lower bounds in pyproject.toml, the exact tested set in requirements/constraints.txt,
the version written once, and a CHANGELOG whose latest release is that version."""

from __future__ import annotations

import importlib.metadata
import re
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

import fluxcal
from tests.catalogue.harness import run_cli

ROOT = Path(__file__).resolve().parents[2]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
PROJECT = PYPROJECT["project"]
EXTRAS = PROJECT["optional-dependencies"]
#: the extras that scripts/setup-env.sh test installs (the tests and the demo need them)
TESTED = ("test", "report", "cluster")


def _constraints() -> dict[str, Version]:
    pins: dict[str, Version] = {}
    for n, line in enumerate((ROOT / "requirements" / "constraints.txt").read_text(encoding="utf-8").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        m = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)", line)
        assert m, f"requirements/constraints.txt line {n}: expected NAME==VERSION, found {line!r}"
        name = canonicalize_name(m.group(1))
        assert name not in pins, f"requirements/constraints.txt line {n}: {name} pinned twice"
        pins[name] = Version(m.group(2))
    return pins


def _requirements(extras: tuple[str, ...]) -> list[Requirement]:
    """The core dependencies and those of ``extras``, with fluxcal's own ``fluxcal[...]`` references expanded."""
    out = [Requirement(r) for r in PROJECT["dependencies"]]
    todo, seen = list(extras), set()
    while todo:
        extra = todo.pop()
        if extra in seen:
            continue
        seen.add(extra)
        for text in EXTRAS[extra]:
            req = Requirement(text)
            if canonicalize_name(req.name) == "fluxcal":
                todo.extend(req.extras)
            else:
                out.append(req)
    return out


def test_runtime_dependencies_are_lower_bounds_and_optional_ones_are_extras():
    reqs = [Requirement(r) for r in PROJECT["dependencies"]]
    names = {canonicalize_name(r.name) for r in reqs}
    for r in reqs:
        assert r.specifier, f"{r.name}: no version bound"
        assert all(s.operator in (">=", "<", "!=") for s in r.specifier), f"{r}: expected a range, not a pin"
        assert any(s.operator == ">=" for s in r.specifier), f"{r}: expected a lower bound"
    # the core install: neither the report's nor the cluster's packages
    assert not names & {"matplotlib", "distributed", "dask"}, names
    assert {"cluster", "report", "test", "all"} <= set(EXTRAS)
    assert {canonicalize_name(Requirement(r).name) for r in EXTRAS["report"]} == {"matplotlib"}
    assert {canonicalize_name(Requirement(r).name) for r in EXTRAS["cluster"]} == {"dask"}
    assert "distributed" in Requirement(EXTRAS["cluster"][0]).extras
    assert set(Requirement(EXTRAS["all"][0]).extras) == {"cluster", "report"}


def test_tools_whose_verdict_depends_on_their_version_are_pinned():
    pins = {canonicalize_name(r.name): r for r in _requirements(("test",))}
    for tool in ("ruff", "mypy", "imap-processing"):
        spec = list(pins[tool].specifier)
        assert len(spec) == 1 and spec[0].operator == "==", f"{tool}: expected an exact pin, found {pins[tool]}"


def test_constraints_pin_every_requirement_within_its_bounds():
    pins = _constraints()
    for r in _requirements(TESTED):
        name = canonicalize_name(r.name)
        assert name in pins, f"{r.name}: required, but not pinned in requirements/constraints.txt"
        assert r.specifier.contains(pins[name], prereleases=True), f"{r.name}: pinned {pins[name]} outside {r}"


def test_this_environment_is_the_constrained_set():
    """The tests run on the pinned set (a package installed at another version here makes them say so)."""
    installed = {canonicalize_name(d.metadata["Name"]): Version(d.version) for d in importlib.metadata.distributions()}
    wrong = {
        name: (str(v), str(installed[name]))
        for name, v in _constraints().items()
        if name in installed and installed[name] != v
    }
    assert not wrong, (
        f"installed versions differ from requirements/constraints.txt (pinned, installed): {wrong}; "
        "run bash scripts/setup-env.sh test"
    )
    missing = [r.name for r in _requirements(TESTED) if canonicalize_name(r.name) not in installed]
    assert not missing, f"not installed: {missing}"


def test_version_is_written_once():
    assert "version" not in PROJECT and "version" in PROJECT["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "fluxcal.__version__"}
    Version(fluxcal.__version__)  # a valid version
    assert importlib.metadata.version("fluxcal") == fluxcal.__version__, (
        "the installed metadata is stale: reinstall (bash scripts/setup-env.sh test)"
    )
    res = run_cli(["--version"])
    assert res.code == 0 and res.stdout.strip() == f"fluxcal {fluxcal.__version__}"
    # no other place states it (the documents record fluxcal.__version__ when they are written)
    pattern = re.compile(r"""(?:__version__|version)\s*=\s*["']\d+\.\d+\.\d+""")
    for path in (ROOT / "src" / "fluxcal").rglob("*.py"):
        if path.name == "__init__.py" and path.parent.name == "fluxcal":
            continue
        assert not pattern.search(path.read_text(encoding="utf-8")), f"{path}: a version written again"


def test_changelog_is_dated_and_its_latest_release_is_the_version():
    text = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    heads = re.findall(r"^## \[([^\]]+)\](?: - (\S+))?\s*$", text, flags=re.M)
    assert heads and heads[0] == ("Unreleased", ""), heads[:2]
    releases = heads[1:]
    assert releases, "no release"
    for version, date in releases:
        Version(version)
        assert re.fullmatch(r"\d{4}-\d{2}-\d{2}", date), f"{version}: expected an ISO date, found {date!r}"
    assert releases[0][0] == fluxcal.__version__
    versions = [Version(v) for v, _ in releases]
    assert versions == sorted(versions, reverse=True)


def test_setup_installs_with_the_constraints():
    text = (ROOT / "scripts" / "setup-env.sh").read_text(encoding="utf-8")
    assert "-c requirements/constraints.txt" in text
    assert 'extras="test,report,cluster"' in text
