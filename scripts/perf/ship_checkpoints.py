"""Ship finished training runs as reference checkpoints: copy each run's checkpoint into
``benchmark/checkpoints/NAME-HASH12.pt`` and write its card (SHA-256, training record, probe).

Usage:
  python scripts/perf/ship_checkpoints.py RUN_DIR [RUN_DIR ...] [--probe-dir DIR] [--dest benchmark/checkpoints]

A run folder is what ``sixdtg baseline NAME --out-dir RUN_DIR`` wrote (``NAME.pt``, ``run.json``,
``result-test.json``). The probe dataset (``sixdtg.baselines.shipped.build_probe_dataset``) is built into
``--probe-dir`` when it holds none yet (about a minute), so several calls can share it. A checkpoint of more
than 10 MB is refused: the repository ships at most that much per model.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from sixdtg.baselines import shipped as S

MAX_BYTES = 10 * 1024 * 1024


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--probe-dir", type=Path, default=None, help="Where the probe dataset is (or is built).")
    ap.add_argument("--dest", type=Path, default=None, help="Default: the repository's benchmark/checkpoints.")
    args = ap.parse_args()
    found = []
    for run in args.runs:  # check every run before shipping any
        cks = [p for p in run.glob("*.pt") if p.stem in S.METHODS]
        if len(cks) != 1:
            sys.exit(
                f"{run}: expected one checkpoint named after a method ({', '.join(S.METHODS)}), found "
                f"{[p.name for p in cks]}"
            )
        if cks[0].stat().st_size > MAX_BYTES:
            sys.exit(
                f"{cks[0]}: {cks[0].stat().st_size / 1e6:.1f} MB, more than the 10 MB a shipped checkpoint may take"
            )
        found.append((cks[0].stem, run))
    probe_root = args.probe_dir or Path(tempfile.mkdtemp(prefix="sixdtg-probe-"))
    data = probe_root / "data"
    if not data.exists():
        print(f"building the probe dataset into {probe_root}", flush=True)
        data = S.build_probe_dataset(probe_root)
    for name, run in found:
        with tempfile.TemporaryDirectory() as work:
            target = S.ship(name, run, args.dest, probe_dataset=data, work=work)
        print(f"shipped {run} as {target} (card {target.with_suffix('.json').name})", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
