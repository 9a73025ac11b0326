"""Shipped reference checkpoints: each one still predicts and scores on the probe dataset what it did when it
was shipped; a card that does not describe its file is refused; `--pretrained` finds them or says why not."""

import json
import shutil

import numpy as np
import pytest
from click.testing import CliRunner

torch = pytest.importorskip("torch")

from sixdtg.baselines import shipped as S  # noqa: E402
from sixdtg.cli import main  # noqa: E402
from sixdtg.dataset import open_dataset  # noqa: E402
from sixdtg.errors import InputError  # noqa: E402


def test_the_repository_ships_checkpoints_within_the_size_limit():
    """Every shipped checkpoint matches its card (SHA-256, method, dataset hash, file name) and is at most 10 MB."""
    cards = S.cards()
    assert cards, f"no shipped checkpoints in {S.checkpoints_dir()}"
    for c in cards:
        card = S.read_card(c)
        ck, _ = S.shipped(card["method"], card["dataset_hash"])  # checks the SHA-256 and the names
        assert ck.stat().st_size <= 10 * 1024 * 1024, ck
        saved = torch.load(ck, map_location="cpu", weights_only=True)
        assert saved["dataset_hash"] == S.trained_on(card) and saved["method"] == card["method"]
        assert c.stem == S.stem(card["method"], card["dataset_hash"])
        if S.trained_on(card) != card["dataset_hash"]:  # carried over: the file of the dataset it was trained on
            _, own = S.shipped(card["method"], S.trained_on(card))
            assert own["sha256"] == card["sha256"] and card.get("note")


def test_a_card_carried_over_to_a_new_identity_serves_the_old_file(tmp_path, monkeypatch):
    """A carried-over card (same file, ``trained_on`` the old hash) is what ``shipped`` finds for the new
    hash; it points at the old file, and a card whose ``checkpoint`` leaves the folder is refused."""
    src = next(c for c in S.cards() if "trained_on" not in S.read_card(c))
    card = S.read_card(src)
    dest = tmp_path / "ck"
    dest.mkdir()
    old_ck, _ = S.shipped(card["method"], card["dataset_hash"])
    shutil.copyfile(old_ck, dest / old_ck.name)
    shutil.copyfile(src, dest / src.name)
    monkeypatch.setattr(S, "probe", lambda *a, **k: {"dataset_hash": "p" * 64, "metrics": {}, "sample": {}})
    new = "cd" * 32
    S.carry_over(
        card["method"], card["dataset_hash"], new, probe_dataset=None, work=tmp_path, note="re-scored", directory=dest
    )
    ck, carried = S.shipped(card["method"], new, dest)
    assert ck.name == old_ck.name and carried["trained_on"] == S.trained_on(card) and carried["note"] == "re-scored"
    bad = dict(carried, checkpoint="../elsewhere.pt")
    (dest / f"{S.stem(card['method'], new)}.json").write_text(json.dumps(bad))
    with pytest.raises(InputError, match="field 'checkpoint'"):
        S.shipped(card["method"], new, dest)


@pytest.mark.slow
@pytest.mark.parametrize("card_path", S.cards(), ids=lambda p: p.stem)
def test_a_shipped_checkpoint_still_predicts_and_scores_what_it_did(card_path, small_dataset, tmp_path):
    """As BOP re-scores its reference submissions: predict the probe dataset again with the shipped file
    and compare with what its card recorded when it was shipped."""
    card = S.read_card(card_path)
    ck, _ = S.shipped(card["method"], card["dataset_hash"])
    assert open_dataset(small_dataset).benchmark_hash == card["probe"]["dataset_hash"], "the probe dataset changed"
    now = S.probe(card["method"], ck, small_dataset, tmp_path)
    want = card["probe"]
    assert now["n_triplets"] == want["n_triplets"] and now["sample"]["ids"] == want["sample"]["ids"]
    if card["method"] == "two-stage":
        a = np.concatenate([np.asarray(x) for x in now["sample"]["labels"]])
        b = np.concatenate([np.asarray(x) for x in want["sample"]["labels"]])
        assert len(a) == len(b) and (a == b).mean() >= 0.95
    else:
        for a, b in zip(now["sample"]["transforms"], want["sample"]["transforms"]):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-3)
        for a, b in zip(now["sample"]["scores"], want["sample"]["scores"]):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-3)
    for k, v in want["metrics"].items():  # CPU kernels may move a borderline grasp: one triplet at most
        if v is None:
            assert now["metrics"][k] is None
        else:
            assert abs(now["metrics"][k] - v) <= 1.0 / want["n_triplets"] + 1e-9, k


def _tiny_run(small_dataset, tmp_path):
    run = tmp_path / "run"
    r = CliRunner().invoke(
        main,
        [
            "baseline",
            "cgn",
            "--dataset",
            str(small_dataset),
            "--tiny",
            "--steps",
            "2",
            "--val-every",
            "0",
            "--out-dir",
            str(run),
            "--no-progress",
        ],
    )
    assert r.exit_code == 0, r.output
    return run


@pytest.mark.slow
@pytest.mark.train
def test_ship_writes_a_card_and_shipped_refuses_a_changed_file(small_dataset, tmp_path, monkeypatch):
    """ship writes a checkpoint and its card that --pretrained then uses without training; shipping other bytes over
    it, a changed file and a card of another format version are refused."""
    run = _tiny_run(small_dataset, tmp_path)
    dest = tmp_path / "checkpoints"
    target = S.ship("cgn", run, dest, probe_dataset=small_dataset, work=tmp_path / "w")
    h = open_dataset(small_dataset).benchmark_hash
    assert target.name == f"cgn-{h[:12]}.pt"
    ck, card = S.shipped("cgn", h, dest)
    assert card["probe"]["dataset_hash"] == h and card["probe"]["n_triplets"] > 0
    assert card["test_metrics"]["success_rate@1"] is not None
    with pytest.raises(InputError, match="no shipped ostg checkpoint for dataset .*shipped: cgn-"):
        S.shipped("ostg", h, dest)
    # --pretrained predicts and scores with it, without training
    monkeypatch.setattr(S, "checkpoints_dir", lambda: dest)
    out = tmp_path / "pre"
    r = CliRunner().invoke(
        main,
        ["baseline", "cgn", "--dataset", str(small_dataset), "--pretrained", "--out-dir", str(out), "--no-progress"],
    )
    assert r.exit_code == 0, r.output
    assert f"shipped checkpoint {target.name}" in r.output and (out / "result-test.json").is_file()
    assert not (out / "cgn.pt").exists()
    assert json.loads((out / "run.json").read_text())["train"]["pretrained"] == target.name
    # shipping other bytes over it is refused; so is a file whose bytes are not the card's
    other = tmp_path / "other"
    shutil.copytree(run, other)
    with open(other / "cgn.pt", "ab") as f:
        f.write(b"\0")
    with pytest.raises(InputError, match="already shipped"):
        S.ship("cgn", other, dest, probe_dataset=small_dataset, work=tmp_path / "w2")
    with open(ck, "ab") as f:
        f.write(b"\0")
    with pytest.raises(InputError, match="SHA-256 .*'sha256'"):
        S.shipped("cgn", h, dest)
    bad = json.loads(target.with_suffix(".json").read_text())
    bad["format_version"] = 7
    target.with_suffix(".json").write_text(json.dumps(bad))
    with pytest.raises(InputError, match="format_version 7"):
        S.read_card(target.with_suffix(".json"))


def test_pretrained_says_what_is_shipped_and_refuses_training_options(small_dataset, tmp_path):
    """--pretrained without a checkpoint for the dataset names what is shipped, refuses training options, and writes
    nothing."""
    r = CliRunner().invoke(
        main, ["baseline", "ostg", "--dataset", str(small_dataset), "--pretrained", "--out-dir", str(tmp_path / "o")]
    )
    assert r.exit_code != 0 and "no shipped ostg checkpoint for dataset" in r.output and "shipped:" in r.output
    r = CliRunner().invoke(
        main,
        [
            "baseline",
            "ostg",
            "--dataset",
            str(small_dataset),
            "--pretrained",
            "--steps",
            "5",
            "--out-dir",
            str(tmp_path / "o"),
        ],
    )
    assert r.exit_code != 0 and "--steps does not apply" in r.output
    assert not (tmp_path / "o").exists()


def test_pretrained_on_a_build_that_differs_from_its_reference_says_so(small_dataset, tmp_path):
    """A build whose config has a reference build but whose hash is not the reference's: the error names
    both hashes and points at `sixdtg info`, since no checkpoint can match (a machine-dependence bug)."""
    import shutil

    from sixdtg import store

    data = tmp_path / "data"
    shutil.copytree(small_dataset, data)
    ref = {"benchmark_hash": "ab" * 32, "name": "small.json"}
    store.update_root_attrs(data, reference=ref)
    r = CliRunner().invoke(
        main, ["baseline", "ostg", "--dataset", str(data), "--pretrained", "--out-dir", str(tmp_path / "o")]
    )
    assert r.exit_code != 0 and "no shipped ostg checkpoint for dataset" in r.output
    assert "built from small.json" in r.output and "reference abababababab" in r.output and "sixdtg info" in r.output
    assert not (tmp_path / "o").exists()
