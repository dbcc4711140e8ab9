#!/usr/bin/env bash
# Quick start 2: set everything up (virtual environment, pinned dependencies, and the
# headless Chromium the report test uses, where apt-get is available), lint, then run the tests.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup-env.sh" test
# the IMAP MAG oracle (imap-processing, its own environment: it pins an older xarray)
bash "$here/scripts/setup-imap-oracle.sh"
cd "$here"
if ! command -v chromium >/dev/null 2>&1 && [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
  echo "installing headless Chromium for the report test (Debian package chromium)"
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
    || echo "warning: could not install chromium; the browser test will say so"
fi
.venv/bin/ruff check src tests benchmarks examples
n="${FLUXCAL_TEST_WORKERS:-2}"
# one BLAS thread per test worker: with 2 workers on 2 cores, threaded BLAS only waits on itself
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}" OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
exec .venv/bin/python -m pytest -n "$n" "$@"
