#!/usr/bin/env bash
# Installs sixdtg into .venv (with the Debian GL libraries when run as root) and, unless --no-demo is
# given, runs the main job on the embedded default data: the procedural asset library.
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
.venv/bin/python -m pip install -q -e '.[test]'

if [ "${1:-}" != "--no-demo" ]; then
  workers=$(nproc 2>/dev/null || echo 2)
  .venv/bin/sixdtg assets build --out out/assets --workers "$workers"
  .venv/bin/sixdtg assets info out/assets
fi
