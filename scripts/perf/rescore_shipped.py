"""Re-score the shipped checkpoints on a dataset of a new benchmark identity, and record each as a
``reproduced`` leaderboard entry that says it was trained on the old ground truth.

Usage:
  python scripts/perf/rescore_shipped.py --dataset D --dataset-name "procedural small (configs/small.json)" \\
      [--methods ostg cgn two-stage cgn-plain cgn-tps] [--runs reproduction] [--entries benchmark/entries]

Each method runs ``sixdtg baseline NAME --pretrained`` (predict the test split with the shipped checkpoint
whose card serves the dataset's hash, score it) into ``RUNS/HASH12/NAME-shipped/`` (skipped when its result
is there: resumable), puts the test metrics into the card (``sixdtg.baselines.shipped.set_test_metrics``)
and writes ``reproduced-NAME-HASH12-test.json`` with one seed and the card's note. The cards come first
from ``scripts/perf/carry_checkpoints.py``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from sixdtg.baselines import shipped as S
from sixdtg.benchmark.leaderboard import check_entry, entries_dir, entry_from_result
from sixdtg.dataset import open_dataset
from sixdtg.fileio import atomic_write_text

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reproduce import ABOUT, NAMES, PAPER  # noqa: E402  (the display names of the reproduced entries)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--dataset-name", required=True)
    ap.add_argument("--methods", nargs="+", default=list(S.METHODS))
    ap.add_argument("--runs", type=Path, default=Path("reproduction"))
    ap.add_argument("--entries", type=Path, default=None)
    args = ap.parse_args()
    ds = open_dataset(args.dataset)
    h = ds.benchmark_hash
    entries = args.entries or entries_dir()
    for name in args.methods:
        ck, card = S.shipped(name, h)  # an error that says what is shipped when none serves this dataset
        out = args.runs / h[:12] / f"{name}-shipped"
        result = out / "result-test.json"
        if not result.is_file():
            cmd = [str(Path(sys.executable).parent / "sixdtg"), "baseline", name, "--dataset", str(args.dataset)]
            cmd += ["--pretrained", "--out-dir", str(out), "--no-progress"]
            print(" ".join(cmd[1:]), flush=True)
            subprocess.run(cmd, check=True)
        card_path = ck.parent / f"{S.stem(name, h)}.json"
        S.set_test_metrics(card_path, result)
        r = json.loads(result.read_text())
        e = entry_from_result(
            r,
            method=NAMES[name],
            paper=PAPER,
            code=f"sixdtg baseline {name} --pretrained",
            command=f"sixdtg baseline {name} --dataset DATASET --pretrained",
            dataset_name=args.dataset_name,
            kind="reproduced",
            verification="verified",
        )
        e.update(
            {
                "seeds": [card["train_config"]["seed"]],
                "train_seconds": [card["train_seconds"]],
                "hardware": card.get("hardware"),
                "budget": f"{card['train_config']['steps']} steps, batch {card['train_config']['batch_size']}",
                "note": f"{ABOUT[name]} The shipped checkpoint ({ck.name}), one seed. {card.get('note', '')}".strip(),
            }
        )
        check_entry(e)
        path = entries / f"reproduced-{name}-{h[:12]}-{r['split']}.json"
        atomic_write_text(path, json.dumps(e, indent=1) + "\n")
        print(f"entry written to {path}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
