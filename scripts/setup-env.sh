#!/usr/bin/env bash
# Create .venv (if needed) and install fluxcal with its pinned dependencies.
# Usage: source scripts/setup-env.sh [extra]   (extra: test)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
py="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$py" -m venv .venv
fi
extra="${1:-}"
stamp=".venv/.fluxcal-installed${extra:+-$extra}"
# reinstall when the build inputs changed: pyproject.toml, setup.py, or the C kernel's source (pip install -e .
# compiles fluxcal/pipeline/_ckernel*.so beside it), or when that build is missing while a C compiler is there
kernel_missing() { ! compgen -G "src/fluxcal/pipeline/_ckernel*.so" >/dev/null && command -v cc >/dev/null; }
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ] || [ setup.py -nt "$stamp" ] \
    || [ src/fluxcal/pipeline/_ckernel.c -nt "$stamp" ] || kernel_missing; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  if [ -n "$extra" ]; then
    .venv/bin/python -m pip install --quiet -e ".[$extra]"
  else
    .venv/bin/python -m pip install --quiet -e .
  fi
  touch "$stamp"
fi
