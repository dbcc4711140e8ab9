#!/usr/bin/env bash
# Create .venv (if needed) and install fluxcal with the exact tested set of dependencies
# (requirements/constraints.txt, used as pip constraints: pyproject.toml gives only lower bounds).
# Usage: bash scripts/setup-env.sh [extra]   (extra: test = the tests' extra with report and cluster,
# which the tests and the demo need; or any extra of pyproject.toml, e.g. report, cluster, all)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
py="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$py" -m venv .venv
fi
extra="${1:-}"
stamp=".venv/.fluxcal-installed${extra:+-$extra}"
# reinstall when the build inputs changed: pyproject.toml, the constraints, setup.py, the version
# (src/fluxcal/__init__.py, read into the installed metadata), or the C kernel's source (pip install -e .
# compiles fluxcal/pipeline/_ckernel*.so beside it), or when that build is missing while a C compiler is there
kernel_missing() { ! compgen -G "src/fluxcal/pipeline/_ckernel*.so" >/dev/null && command -v cc >/dev/null; }
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ] || [ requirements/constraints.txt -nt "$stamp" ] \
    || [ setup.py -nt "$stamp" ] || [ src/fluxcal/__init__.py -nt "$stamp" ] \
    || [ src/fluxcal/pipeline/_ckernel.c -nt "$stamp" ] || kernel_missing; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  extras="$extra"
  if [ "$extra" = "test" ]; then extras="test,report,cluster"; fi
  .venv/bin/python -m pip install --quiet -c requirements/constraints.txt -e ".${extras:+[$extras]}"
  touch "$stamp"
fi
