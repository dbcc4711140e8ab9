#!/usr/bin/env bash
# Create the IMAP MAG oracle environment .venv-imap (imap-processing==1.0.40, IMAP's own processing code)
# used by tests/unit/test_imap_oracle.py. A separate environment because imap-processing 1.0.40 pins
# xarray<2026 while fluxcal pins xarray 2026.9.0. Idempotent and quiet: does nothing when already installed;
# never fails the caller (without it the oracle test is skipped and says why).
# Usage: bash scripts/setup-imap-oracle.sh        (PYTHON=python3.11 to choose the interpreter)
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$here/.venv-imap"
version="1.0.40"
stamp="$venv/.imap-processing-$version"
[ "$here/scripts/imap-oracle-requirements.txt" -nt "$stamp" ] && rm -f "$stamp"
[ -f "$stamp" ] && exit 0
py="${PYTHON:-python3}"
if { [ -x "$venv/bin/python" ] || "$py" -m venv "$venv"; } \
   && "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$here/scripts/imap-oracle-requirements.txt" 2>/dev/null \
   && "$venv/bin/python" -c "import imap_processing.mag.l1b.mag_l1b" 2>/dev/null; then
  touch "$stamp"
else
  echo "warning: could not install imap-processing==$version into .venv-imap; the IMAP oracle test will be skipped" >&2
fi
exit 0
