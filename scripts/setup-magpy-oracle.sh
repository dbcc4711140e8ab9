#!/usr/bin/env bash
# Create the MagPy oracle environment .venv-magpy (geomagpy==2.0.2, the peer MagPy) used by the observatory tests
# (tests/unit/test_observatory_*magpy*.py: its example files read by geomagpy itself, in a subprocess).
# A separate environment because geomagpy 2.0.2 would move fluxcal's pinned cdflib (1.3.16 -> 1.3.3).
# Idempotent and quiet: does nothing when already installed; never fails the caller (without it the MagPy
# comparison tests are skipped and say why).
# Usage: bash scripts/setup-magpy-oracle.sh        (PYTHON=python3.11 to choose the interpreter)
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$here/.venv-magpy"
version="2.0.2"
stamp="$venv/.geomagpy-$version"
[ -f "$stamp" ] && exit 0
py="${PYTHON:-python3}"
if { [ -x "$venv/bin/python" ] || "$py" -m venv "$venv"; } \
   && "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "geomagpy==$version" 2>/dev/null \
   && "$venv/bin/python" -c "import magpy.stream" 2>/dev/null; then
  touch "$stamp"
else
  echo "warning: could not install geomagpy==$version into .venv-magpy; the MagPy comparison tests will be skipped" >&2
fi
exit 0
