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
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  if [ -n "$extra" ]; then
    .venv/bin/python -m pip install --quiet -e ".[$extra]"
  else
    .venv/bin/python -m pip install --quiet -e .
  fi
  touch "$stamp"
fi
# the pipeline kernel compiled ahead of time (apply then starts without numba; seconds, only when
# the kernel's source changed; a failure leaves the numba JIT kernel in use and says so)
.venv/bin/python -m fluxcal.pipeline._aot
