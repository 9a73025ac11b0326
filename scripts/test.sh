#!/usr/bin/env bash
# Installs sixdtg (no demo) and the headless browser the page tests use, checks lint, format and types
# (ruff, mypy), and runs the whole test suite, printing its 25 slowest tests (CI runs this, through .ci/run).
#   --fast   the fast lane: the suite without the slow, agd, browser, train and dask tests (markers in
#            pyproject.toml), a few minutes on two cores; for the edit-and-test loop, not a replacement
#            for the whole suite
# Other arguments go to pytest (e.g. a test file, -k NAME, -x).
set -euo pipefail
cd "$(dirname "$0")/.."
fast=0
args=()
for a in "$@"; do
  if [ "$a" = "--fast" ]; then fast=1; else args+=("$a"); fi
done
bash scripts/setup.sh --no-demo
# lint, format and types first (seconds): the settings are in pyproject.toml
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/mypy
if [ "$fast" = 1 ]; then
  exec .venv/bin/python -m pytest -q --durations=25 -m "not slow and not agd and not browser and not train and not dask" \
    ${args[@]+"${args[@]}"}
fi
# Debian chromium loads the generated web pages in tests/test_pages.py (they skip, saying why, without it)
if ! command -v chromium >/dev/null 2>&1 && ! command -v chromium-browser >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
  else
    echo "sixdtg tests: the page tests need Debian's chromium: sudo apt-get install chromium" >&2
  fi
fi
exec .venv/bin/python -m pytest -q --durations=25 ${args[@]+"${args[@]}"}
