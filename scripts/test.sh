#!/usr/bin/env bash
# Installs sixdtg (no demo) and runs the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --no-demo
exec .venv/bin/python -m pytest -q "$@"
