#!/usr/bin/env bash
# Quick start 2: set everything up (virtual environment, the tested dependencies, and the
# headless Chromium the report test uses, where apt-get is available), lint, then run the tests.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# (the test extra brings imap-processing, the IMAP MAG oracle, into the same environment)
bash "$here/scripts/setup-env.sh" test
# MagPy (geomagpy 2.0.2), the observatory peer, in its own .venv-magpy (it would move the pinned cdflib);
# never fails: without it the MagPy comparisons are skipped and say why
bash "$here/scripts/setup-magpy-oracle.sh"
cd "$here"
if ! command -v chromium >/dev/null 2>&1 && [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
  echo "installing headless Chromium for the report test (Debian package chromium)"
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
    || echo "warning: could not install chromium; the browser test will say so"
fi
.venv/bin/ruff check src tests benchmarks examples
# type check: the files of [tool.mypy] in pyproject.toml (geometry, calibration, pipeline), zero errors
.venv/bin/mypy
n="${FLUXCAL_TEST_WORKERS:-2}"
# one BLAS thread per test worker: with 2 workers on 2 cores, threaded BLAS only waits on itself
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}" OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
# Two tiers, run one after the other: 1, the fast default (-m "not slow and not browser"; its tests sum
# to about 4.5 core-minutes, under 3 minutes on 2 free cores); 2, the slow one (Monte Carlo rate and
# coverage checks, the IMAP and MagPy oracles, the README, demo and example runs, kill-and-rerun, the browser). FLUXCAL_TEST_TIERS=1 runs tier 1 only.
# pytest's exit 5 (no test selected, e.g. a -k that matches only the other tier) counts as a pass.
status=0
summary=""
for tier in ${FLUXCAL_TEST_TIERS:-1 2}; do
  case "$tier" in
    1) expr="not slow and not browser"; dist="load" ;;
    # by module: the demo's and the IMAP oracle's module fixtures (a minute each) then run once, not per worker
    2) expr="slow or browser"; dist="loadscope" ;;
    *) echo "FLUXCAL_TEST_TIERS: expected 1 and/or 2, found '$tier'" >&2; exit 2 ;;
  esac
  start=$(date +%s)
  rc=0
  .venv/bin/python -m pytest -n "$n" --dist "$dist" -m "$expr" "$@" || rc=$?
  if [ "$rc" -eq 5 ]; then rc=0; fi
  line="tier $tier ($expr): $(( $(date +%s) - start )) s wall, exit $rc"
  echo "$line"
  summary="$summary$line"$'\n'
  if [ "$status" -eq 0 ]; then status=$rc; fi
done
printf '%s' "$summary"
exit "$status"
