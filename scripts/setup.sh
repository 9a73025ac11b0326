#!/usr/bin/env bash
# Installs sixdtg into .venv (with the Debian GL libraries when run as root) and, unless --no-demo is
# given, runs the main job on the embedded default data: a small dataset built from the procedural
# asset library (assets -> scenes -> rendered views and triplets), then the quick baselines on it and the
# leaderboard.
set -euo pipefail
cd "$(dirname "$0")/.."

GL_PKGS="libegl1 libegl-mesa0 libosmesa6"
missing=""
for p in $GL_PKGS; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
if [ -n "$missing" ]; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $missing >/dev/null
  else
    echo "sixdtg: offscreen rendering needs the Debian packages:$missing" >&2
    echo "        install them with: sudo apt-get install$missing" >&2
  fi
fi

PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
# every extra (pyproject.toml 'all': baselines, dask, fast, test and the dev tools ruff, mypy, pre-commit)
.venv/bin/python -m pip install -q -c constraints.txt -e '.[all]'

if [ "${1:-}" != "--no-demo" ]; then
  workers=$(nproc 2>/dev/null || echo 2)
  # the small default dataset: the 198 procedural objects, 200 scenes, 400 rendered views
  .venv/bin/sixdtg build --config configs/small.json --out out/dataset --workers "$workers"
  .venv/bin/sixdtg info out/dataset
  # the baselines on it: Random (no training), then OSTG and the Contact-GraspNet-style model with the
  # shipped checkpoints (benchmark/checkpoints: trained at the CPU reference budget; prediction only), then
  # the leaderboard with these local results beside the reproduced entries of the same dataset
  .venv/bin/sixdtg baseline random --dataset out/dataset --out runs/quick/random/random-test.h5 \
    --result runs/quick/random/result-test.json
  for m in ostg cgn; do
    .venv/bin/sixdtg baseline "$m" --dataset out/dataset --pretrained --out-dir "runs/quick/$m" --no-progress
  done
  .venv/bin/sixdtg leaderboard --result runs/quick/random/result-test.json \
    --result runs/quick/ostg/result-test.json --result runs/quick/cgn/result-test.json
fi
