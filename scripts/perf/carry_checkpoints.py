"""Carry the shipped checkpoints over to a new benchmark identity, and make every card's probe again.

Usage:
  python scripts/perf/carry_checkpoints.py --map OLD_HASH=NEW_HASH [--map ...] --note TEXT
      [--probe-dir DIR] [--dest benchmark/checkpoints]

For each ``--map``, every shipped checkpoint of the old dataset gets a card on the new one
(``NAME-NEW12.json``): the same file, ``trained_on`` the old hash, the note, and a new probe. Then every
card's probe is made again on the probe dataset of this code (a new identity moves it). The cards' test
metrics on the new dataset come from ``sixdtg baseline NAME --pretrained`` runs
(``sixdtg.baselines.shipped.set_test_metrics``).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from sixdtg.baselines import shipped as S


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", action="append", default=[], help="OLD_HASH=NEW_HASH (64 hex digits each)")
    ap.add_argument("--note", required=True)
    ap.add_argument("--probe-dir", type=Path, default=None)
    ap.add_argument("--dest", type=Path, default=None)
    args = ap.parse_args()
    pairs = []
    for m in args.map:
        old, _, new = m.partition("=")
        if len(old) != 64 or len(new) != 64:
            ap.error(f"--map {m!r}: expected OLD_HASH=NEW_HASH, 64 hex digits each")
        pairs.append((old, new))
    dest = args.dest or S.checkpoints_dir()
    probe_root = args.probe_dir or Path(tempfile.mkdtemp(prefix="sixdtg-probe-"))
    data = probe_root / "data"
    if not data.exists():
        print(f"building the probe dataset into {probe_root}", flush=True)
        data = S.build_probe_dataset(probe_root)
    with tempfile.TemporaryDirectory() as work:
        for old, new in pairs:
            for card in S.cards(dest):
                c = S.read_card(card)
                if c["dataset_hash"] == old:
                    out = S.carry_over(
                        c["method"], old, new, probe_dataset=data, work=work, note=args.note, directory=dest
                    )
                    print(f"carried over: {out.name}", flush=True)
        for card in S.cards(dest):
            if not any(card.name.endswith(f"-{new[:12]}.json") for _, new in pairs):
                S.reprobe(card, probe_dataset=data, work=work)
                print(f"probe made again: {card.name}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
