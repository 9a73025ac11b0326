#!/usr/bin/env bash
# Installs sixdtg (no demo) and the headless browser the page tests use, and runs the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --no-demo
# Debian chromium loads the generated web pages in tests/test_pages.py (they skip, saying why, without it)
if ! command -v chromium >/dev/null 2>&1 && ! command -v chromium-browser >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
  else
    echo "sixdtg tests: the page tests need Debian's chromium: sudo apt-get install chromium" >&2
  fi
fi
exec .venv/bin/python -m pytest -q "$@"
