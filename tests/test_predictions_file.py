"""The one-stage predictions file: the corpus of broken files (one error code each), every problem listed
at once, sizes checked before reading, and the validate and score commands with the per-triplet CSV and
the printed format."""

import csv
import json

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from helpers.submissions import write_submission

from sixdtg.benchmark import ValidationError, read_predictions
from sixdtg.benchmark.scorer import score
from sixdtg.cli import main


def _corrupt(tmp_path, ds, truth, name, edit):
    """A valid submission (3 ground-truth grasps per test triplet) with ``edit(h5py.File)`` applied."""
    ids = [t[0] for t in truth]
    p = write_submission(
        tmp_path / name, ds, ids, [g[:3] for _, g, _ in truth], [np.ones(min(3, len(g))) for _, g, _ in truth]
    )
    with h5py.File(p, "a") as f:
        edit(f)
    return p


def _set(f, name, data):
    del f[name]
    f[name] = data


CORPUS = {
    "E002": lambda f: f.attrs.__setitem__("format_version", 7),
    "E010": lambda f: (
        _set(f, "triplet_ids", f["triplet_ids"][1:]),
        _set(f, "offsets", f["offsets"][1:] - f["offsets"][1]),
    ),
    "E011": lambda f: _set(f, "triplet_ids", np.array([b"s999999-v0-o0-cut"] + list(f["triplet_ids"][1:]))),
    "E012": lambda f: _set(f, "triplet_ids", np.array([f["triplet_ids"][1]] + list(f["triplet_ids"][1:]))),
    "E020": lambda f: _set(f, "transforms", f["transforms"][:, :3, :]),
    "E021": lambda f: _set(f, "scores", np.array([str(x).encode() for x in f["scores"][()]])),
    "E030": lambda f: _set(f, "scores", np.where(np.arange(len(f["scores"])) == 0, np.nan, f["scores"][()])),
    "E031": lambda f: _set(f, "transforms", f["transforms"][()] * np.array([1.5, 1, 1, 1.0])[:, None]),
    "E040": lambda f: _set(f, "offsets", f["offsets"][()][::-1].copy()),
    "E050": lambda f: (
        _set(f, "transforms", np.tile(np.eye(4), (1001 + len(f["scores"]), 1, 1))),
        _set(f, "scores", np.ones(1001 + len(f["scores"]))),
        _set(f, "offsets", np.concatenate([[0], f["offsets"][1:] + 1001])),
    ),
    "E060": lambda f: f.attrs.__setitem__("dataset_hash", "0" * 64),
    "E061": lambda f: f.attrs.__setitem__("split", "validation"),
}


@pytest.mark.parametrize("code", sorted(CORPUS))
def test_broken_files_get_their_error_code(tmp_path, ds, truth, code):
    """Each broken file of the corpus is refused by the scorer with its own error code and its path."""
    p = _corrupt(tmp_path, ds, truth, f"{code}.h5", CORPUS[code])
    with pytest.raises(ValidationError) as e:
        score(p, ds, bootstrap=0)
    codes = {pr.code for pr in e.value.problems}
    assert code in codes, str(e.value)
    assert str(p) in str(e.value)


def test_all_problems_are_listed_not_just_the_first(tmp_path, ds, truth):
    """A file with three problems is refused with all three codes in one error."""

    def many(f):
        f.attrs["dataset_hash"] = "x"
        _set(f, "scores", np.where(np.arange(len(f["scores"])) == 0, np.inf, f["scores"][()]))
        _set(f, "transforms", f["transforms"][()] * 2)

    p = _corrupt(tmp_path, ds, truth, "many.h5", many)
    with pytest.raises(ValidationError) as e:
        score(p, ds, bootstrap=0)
    assert {"E060", "E030", "E031"} <= {pr.code for pr in e.value.problems}


def test_declared_size_is_checked_before_reading(tmp_path, ds, truth, monkeypatch):
    """A small file that decompresses past the size limit is refused (E003) on its declared size."""
    from sixdtg import format as fmt

    def bomb(f):  # 25 MB of zeros that compress to a few kB
        n = 200_000
        del f["transforms"], f["scores"]
        f.create_dataset("transforms", data=np.zeros((n, 4, 4)), compression="gzip", compression_opts=9)
        f.create_dataset("scores", data=np.zeros(n), compression="gzip", compression_opts=9)

    p = _corrupt(tmp_path, ds, truth, "big.h5", bomb)
    assert p.stat().st_size < 2_000_000
    monkeypatch.setattr(fmt, "MAX_PREDICTIONS_BYTES", 2_000_000)  # the real limit is 4 GiB
    with pytest.raises(ValidationError, match="E003 datasets would take"):
        read_predictions(p)


def test_not_hdf5_and_object_dtypes_are_refused(tmp_path, ds, truth):
    """A file that is not HDF5 is E001, and variable-length string triplet ids are E021."""
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"not hdf5")
    with pytest.raises(ValidationError, match="E001"):
        read_predictions(bad)
    p = _corrupt(
        tmp_path,
        ds,
        truth,
        "vlen.h5",
        lambda f: _set(
            f, "triplet_ids", np.array([t.decode() for t in f["triplet_ids"][()]], dtype=h5py.string_dtype())
        ),
    )
    with pytest.raises(ValidationError, match="E021"):
        read_predictions(p)


def test_cli_validate_score_and_print_format(tmp_path, ds, truth, small_dataset):
    """`sixdtg validate` and `sixdtg score` on a valid and a broken file: exit codes, the result JSON, the
    per-triplet CSV (a triplet without predictions has a blank precision), and `--print-format`."""
    ids = [t[0] for t in truth]
    p = write_submission(tmp_path / "c.h5", ds, ids, [g for _, g, _ in truth], [np.ones(len(g)) for _, g, _ in truth])
    r = CliRunner().invoke(main, ["validate", str(p), "--dataset", str(small_dataset)])
    assert r.exit_code == 0 and "valid" in r.output
    r = CliRunner().invoke(
        main,
        [
            "score",
            str(p),
            "--dataset",
            str(small_dataset),
            "--out",
            str(tmp_path / "r.json"),
            "--per-triplet",
            str(tmp_path / "r.csv"),
        ],
    )
    assert r.exit_code == 0, r.output
    assert "success_rate@1" in r.output and "100.00" in r.output
    assert (tmp_path / "r.csv").read_text().count("\n") == len(ids) + 1
    # a triplet without predictions has a blank precision cell, not 0
    p0 = write_submission(
        tmp_path / "c0.h5",
        ds,
        ids,
        [g if k else g[:0] for k, (_, g, _) in enumerate(truth)],
        [np.ones(len(g) if k else 0) for k, (_, g, _) in enumerate(truth)],
    )
    score(p0, ds, bootstrap=0, per_triplet_csv=tmp_path / "c0.csv")
    rows = {r["id"]: r for r in csv.DictReader(open(tmp_path / "c0.csv"))}
    assert (
        rows[ids[0]]["precision"] == ""
        and rows[ids[0]]["success_rate@1"] == "0.0"
        and rows[ids[1]]["precision"] == "1.0"
    )
    res = json.loads((tmp_path / "r.json").read_text())
    assert res["scorer_version"] and res["dataset_hash"] == ds.benchmark_hash and len(res["submission_sha256"]) == 64
    assert set(res["breakdowns"]) == {"task", "category", "split"}
    r = CliRunner().invoke(main, ["score", "--print-format"])
    assert r.exit_code == 0 and "sixdtg-predictions version 1" in r.output and "sixdtg-two-stage version 1" in r.output
    assert res["track"] == "one-stage" and res["grasps_per_triplet"]["max"] == max(len(g) for _, g, _ in truth)
    bad = _corrupt(tmp_path, ds, truth, "b.h5", CORPUS["E060"])
    r = CliRunner().invoke(main, ["validate", str(bad), "--dataset", str(small_dataset)])
    assert r.exit_code == 2 and "E060" in r.output
