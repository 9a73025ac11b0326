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

# Whether .venv already holds this checkout installed (editable) with everything pyproject.toml asks for at
# the versions of constraints.txt: then pip is skipped (a reinstall would rebuild the editable package on
# every run, and briefly uninstall it under any other process using .venv). Anything missing, another
# version, a changed dependency list or another checkout: installed as on a fresh machine.
installed() {
  .venv/bin/python - <<'CHECK' 2>/dev/null
import json, re, sys, tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.utils import canonicalize_name

root = Path.cwd().resolve()
project = tomllib.loads((root / "pyproject.toml").read_text())["project"]
dist = metadata.distribution("sixdtg")
url = json.loads(dist.read_text("direct_url.json") or "{}")
assert url.get("dir_info", {}).get("editable") and url.get("url") == root.as_uri()
version = re.search(r'__version__ = "([^"]+)"', (root / "sixdtg" / "_version.py").read_text()).group(1)
assert dist.version == version
assert all((Path(sys.prefix) / "bin" / name).exists() for name in project.get("scripts", {}))
pins = {}
for line in (root / "constraints.txt").read_text().splitlines():
    line = line.split("#")[0].strip()
    if line:
        name, _, pin = line.partition("==")
        pins[canonicalize_name(name)] = pin.strip()
for name, pin in pins.items():  # every pinned package, at its pin (as pip reads ==: 2.13.0 takes 2.13.0+cpu)
    assert SpecifierSet(f"=={pin}").contains(metadata.version(name), prereleases=True), name
todo, seen = [(r, "") for r in project["dependencies"]] + [("sixdtg[all]", "")], set()
while todo:  # every requirement of sixdtg[all], with its markers, within its specifier
    req, extra = todo.pop()
    r = Requirement(req)
    if r.marker is not None and not r.marker.evaluate({"extra": extra}):
        continue
    if canonicalize_name(r.name) == "sixdtg":
        for e in r.extras - seen:
            seen.add(e)
            todo += [(x, e) for x in project["optional-dependencies"][e]]
        continue
    assert r.specifier.contains(metadata.version(r.name), prereleases=True), r.name
CHECK
}

if installed; then
  echo "sixdtg: .venv already has this checkout and every pinned dependency; pip skipped (remove .venv to reinstall)"
else
  .venv/bin/python -m pip install -q --upgrade pip
  # every extra (pyproject.toml 'all': baselines, dask, fast, test and the dev tools ruff, mypy, pre-commit)
  .venv/bin/python -m pip install -q -c constraints.txt -e '.[all]'
fi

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
