"""The leaderboard: the committed reference entries, an entry added from a scored result through the CLI,
the checks an entry must pass, version 1 entries migrated to the two tracks, and the flag on submissions
of more than 100 grasps per triplet."""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from helpers.submissions import write_submission

from sixdtg.benchmark.scorer import score
from sixdtg.cli import main


def test_leaderboard_entries_render_and_add(tmp_path, ds, truth, small_dataset):
    """The committed entries render (paper numbers, not comparable to this dataset); `leaderboard add`
    writes an entry once and refuses a second; a local result joins its dataset's group without becoming
    an entry; check_entry and entry_from_result refuse malformed entries, naming the field."""
    from sixdtg.benchmark.leaderboard import check_entry, entry_from_result, load_entries, render_markdown
    from sixdtg.errors import InputError

    refs = load_entries()
    assert {e["kind"] for e in refs} <= {"reference", "reproduced", "bracket"}
    assert sum(e["kind"] == "reference" for e in refs) >= 6
    ostg = next(e for e in refs if e["method"].startswith("OSTG"))
    assert ostg["metrics"]["success_rate@all"]["mean"] == 0.7213 and ostg["dataset"]["hash"] is None
    assert ostg["track"] == "one-stage" and not ostg["uses_gt_grasps"]
    md = render_markdown(refs)
    assert "not comparable to this dataset" in md and "72.13" in md and "11.73" in md
    # add a scored result through the CLI
    ids = [t[0] for t in truth]
    p = write_submission(tmp_path / "lb.h5", ds, ids, [g for _, g, _ in truth], [np.ones(len(g)) for _, g, _ in truth])
    r = CliRunner().invoke(
        main, ["score", str(p), "--dataset", str(small_dataset), "--out", str(tmp_path / "res.json")]
    )
    assert r.exit_code == 0, r.output
    entries = tmp_path / "entries"
    entries.mkdir()
    args = [
        "leaderboard",
        "add",
        str(tmp_path / "res.json"),
        "--method",
        "GT oracle",
        "--paper",
        "none",
        "--code",
        "https://example.org/code",
        "--command",
        "sixdtg score ...",
        "--dataset-name",
        "test set",
        "--entries",
        str(entries),
    ]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2 and "exists" in r.output
    r = CliRunner().invoke(main, ["leaderboard", "--entries", str(entries)])
    assert r.exit_code == 0 and "GT oracle" in r.output and ds.benchmark_hash in r.output and "100.00" in r.output
    e = json.loads(next(entries.glob("*.json")).read_text())
    res = json.loads((tmp_path / "res.json").read_text())
    assert e["breakdowns"]["task"] == res["breakdowns"]["task"]  # per-task charts of the leaderboard page
    # a local result is shown in the group of its dataset, marked, and is not written as an entry
    r = CliRunner().invoke(main, ["leaderboard", "--entries", str(entries), "--result", str(tmp_path / "res.json")])
    assert r.exit_code == 0, r.output
    group = r.output.split(ds.benchmark_hash)[1]
    assert "GT oracle" in group and f"local run ({tmp_path / 'res.json'}), not an entry" in group
    assert len(list(entries.glob("*.json"))) == 1
    local = next(line for line in group.splitlines() if "local run (" in line)
    assert local.rstrip().endswith("| - |"), "a local result has no command to show (not 'result res.json')"
    bad = dict(e, verification="trust me")
    with pytest.raises(InputError, match="verification"):
        check_entry(bad)
    with pytest.raises(InputError, match="dataset.hash"):
        check_entry(dict(e, dataset={"name": "x", "hash": "abc"}))
    with pytest.raises(InputError, match="missing field 'command'"):
        check_entry({k: v for k, v in e.items() if k != "command"})
    with pytest.raises(InputError, match="belongs to the two-stage track"):
        check_entry(dict(e, uses_gt_grasps=True))
    with pytest.raises(InputError, match="track is 'both'"):
        check_entry(dict(e, track="both"))
    with pytest.raises(InputError, match="no track"):
        entry_from_result(
            {k: v for k, v in res.items() if k != "track"},
            method="m",
            paper="p",
            code="c",
            command="x",
            dataset_name="d",
        )
    with pytest.raises(InputError, match="missing 'metrics'"):
        entry_from_result(
            {"scorer_version": "1", "dataset_hash": "0" * 64, "split": "test"},
            method="m",
            paper="p",
            code="c",
            command="x",
            dataset_name="d",
        )


def test_committed_entries_migrate_to_two_tracks():
    """Version 1 entries load as version 2: the paper's two-stage rows and the reproduced Random and
    two-stage runs go to the two-stage track, and the one-stage tables list no method handed the
    ground-truth stable grasps."""
    from sixdtg.benchmark.leaderboard import ENTRY_VERSION, entries_dir, load_entries, migrate_entry, render_markdown
    from sixdtg.errors import FormatVersionError

    es = load_entries()
    assert all(e["format_version"] == ENTRY_VERSION for e in es)
    by_file = {e["_file"]: e for e in es}
    rnd = by_file["reference-random.json"]
    assert (
        rnd["track"] == "two-stage" and rnd["uses_gt_grasps"] and rnd["metrics"] == {"task_precision": {"mean": 0.1173}}
    )
    assert by_file["reference-baseline1-taskgrasp.json"]["metrics"]["task_precision"]["mean"] == 0.2532
    for name, e in by_file.items():
        two = name.startswith(("reproduced-random", "reproduced-two-stage", "reference-random", "reference-baseline1"))
        assert e["track"] == ("two-stage" if two else "one-stage"), name
        assert e["uses_gt_grasps"] == two
        # a v1 reproduced two-stage-track entry was scored under the old protocol: marked legacy when migrated
        legacy = two and name.startswith("reproduced") and e.get("migrated_from_version") == 1
        assert ("legacy" in e) == legacy, name
    md = render_markdown(es)
    two, one = md.split("## One-stage track")
    assert "## Two-stage track" in two and "11.73" in two and "25.32" in two
    one_rows = [line for line in one.splitlines() if line.startswith("| ") and not line.startswith("| method")]
    assert one_rows and len(one_rows) == sum(e["track"] == "one-stage" for e in es)
    assert not any("Random" in r or "two-stage" in r.lower() for r in one_rows)
    # the file on disk is untouched (migration happens on reading); an unknown version is refused
    raw = json.loads((entries_dir() / "reference-random.json").read_text())
    assert raw["format_version"] == 1 and migrate_entry(raw)["format_version"] == ENTRY_VERSION
    with pytest.raises(FormatVersionError, match="format_version 3"):
        migrate_entry(dict(raw, format_version=3))


def test_over_100_grasps_is_flagged_beside_sr_all(tmp_path, ds, truth):
    """A submission of 101 grasps per triplet shows "over 100" beside its SR@all; one of 100 does not."""
    from sixdtg.benchmark.leaderboard import entry_from_result, render_markdown

    ids = [t[0] for t in truth]
    many = [np.concatenate([g] * (101 // len(g) + 1))[:101] for _, g, _ in truth]
    r = score(write_submission(tmp_path / "m.h5", ds, ids, many, [np.ones(101)] * len(ids)), ds, bootstrap=0)
    assert r["grasps_per_triplet"] == {"mean": 101.0, "max": 101}
    e = entry_from_result(r, method="many", paper="p", code="c", command="x", dataset_name="d")
    few = dict(e, method="few", grasps_per_triplet={"mean": 50.0, "max": 100})
    md = render_markdown([e, few])
    row = {line.split("|")[1].strip(): line for line in md.splitlines() if line.startswith(("| many", "| few"))}
    assert (
        "100.00 (101 grasps, over 100)" in row["many"]
        and "100.00 (100 grasps)" in row["few"]
        and "over" not in row["few"]
    )
