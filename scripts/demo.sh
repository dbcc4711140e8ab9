#!/usr/bin/env bash
# Quick start 1: set everything up, then run the whole SELENE calibration on the embedded
# default data. Writes the calibrations, the calibrated day and the report to ${1:-demo-output}.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup-env.sh" report   # the demo ends in its report (matplotlib)
cd "$here"
exec .venv/bin/fluxcal demo --out "${1:-demo-output}"
