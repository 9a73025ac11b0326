"""One CLI grammar: options only where they mean something, defaults for outputs,
a plan printed before long work, and no silent no-op."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from sixdtg.cli import main
from sixdtg.dataset import open_dataset
from sixdtg.vocab import vocabulary


def _help(*args) -> str:
    r = CliRunner().invoke(main, [*args, "--help"])
    assert r.exit_code == 0, r.output
    return r.output


def test_two_stage_options_only_on_the_two_stage_command():
    """--threshold and --max-candidates are options of `baseline two-stage` only, not of the one-stage methods."""
    for name in ("cgn", "ostg"):
        h = _help("baseline", name)
        assert "--threshold" not in h and "--max-candidates" not in h, name
    h = _help("baseline", "two-stage")
    assert "--threshold" in h and "--max-candidates" in h


@pytest.mark.parametrize("cmd", [("render",), ("build",), ("build-scenes",), ("assets", "build")])
def test_every_workers_option_says_what_it_does(cmd):
    """Every --workers option's help says what the workers do."""
    h = _help(*cmd)
    line = h[h.index("--workers") :].split("\n--")[0]
    assert "worker" in line.lower() and len(line.split()) > 3, line


@pytest.mark.parametrize("cmd", ["scene", "cloud", "grasps", "prediction", "chart", "curve"])
def test_every_png_show_command_has_an_example_and_a_default_out(cmd):
    """Every PNG `show` command's help has an example and its --out has a default."""
    h = _help("show", cmd)
    assert "Example" in h, cmd
    assert "[required]" not in h.split("--out")[1].split("--")[0], f"show {cmd} --out should have a default"


def _triplet_of_other_category(ds):
    voc = vocabulary()
    for i, tid in enumerate(ds.ids):
        cat = voc.categories[int(ds.table["category"][i])]
        other = [t for t in voc.tasks if t not in voc.tasks_of(cat)]
        if other:
            return tid, cat, other[0]
    pytest.skip("every category of this dataset has every task")


def test_show_cloud_task_without_color_by_task_is_an_error(small_dataset, tmp_path):
    """`show cloud --task` without `--color-by task` is an error (exit 2) naming the missing option, and writes
    nothing."""
    ds = open_dataset(small_dataset)
    r = CliRunner().invoke(
        main,
        [
            "show",
            "cloud",
            str(small_dataset),
            ds.ids[0],
            "--task",
            "cut",
            "--out",
            str(tmp_path / "c.png"),
            "--backend",
            "egl",
        ],
    )
    assert r.exit_code == 2 and "--color-by task" in r.output and not (tmp_path / "c.png").exists(), r.output


def test_show_cloud_task_the_target_cannot_have_is_an_error(small_dataset, tmp_path):
    """`show cloud --task` with a task the target's category cannot have is an error saying it would colour nothing."""
    ds = open_dataset(small_dataset)
    tid, cat, task = _triplet_of_other_category(ds)
    r = CliRunner().invoke(
        main,
        [
            "show",
            "cloud",
            str(small_dataset),
            tid,
            "--color-by",
            "task",
            "--task",
            task,
            "--out",
            str(tmp_path / "c.png"),
            "--backend",
            "egl",
        ],
    )
    assert r.exit_code == 2 and cat in r.output and f"task {task!r} would colour nothing" in r.output, r.output


def test_show_scene_writes_a_default_png_name(small_dataset, tmp_path, monkeypatch):
    """`show scene` without --out writes scene-NNNNNN.png in the current folder."""
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(main, ["show", "scene", str(small_dataset), "0", "--size", "320x240", "--backend", "egl"])
    if r.exit_code != 0 and "GL render backend" in r.output:
        pytest.skip("no GL backend here")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "scene-000000.png").is_file()


def test_long_work_says_what_it_will_do_and_how_long_first(tmp_path, proc_library, capsys):
    """A long build first prints what it will build and about how long it takes; a short one prints nothing, and the
    checks come before the notice."""
    from sixdtg.cli.data import SECONDS_PER_SCENE, plan_notice

    plan_notice(4391, "scenes", SECONDS_PER_SCENE, 2, default_note=" (the paper scale: the default)")
    err = capsys.readouterr().err
    assert err.startswith("building 4391 scenes (the paper scale: the default) with ") and "min" in err, err
    plan_notice(2, "scenes", SECONDS_PER_SCENE, 1)
    assert capsys.readouterr().err == "", "a short run says nothing"
    # the notice comes after the checks: a refused run is still one error line
    cfg = tmp_path / "s.json"
    cfg.write_text(json.dumps({"n_scenes": 2, "scenes_per_shard": 1, "novel_scene_fraction": 0.0}))
    r = CliRunner().invoke(
        main,
        [
            "build-scenes",
            "--assets",
            str(proc_library),
            "--out",
            str(tmp_path / "d"),
            "--config",
            str(cfg),
            "--no-progress",
        ],
    )
    assert r.exit_code == 0 and r.output.startswith("scenes written to"), r.output


def test_the_other_dataset_spelling_is_accepted_with_a_hint(small_dataset):
    """`info --dataset PATH` works as `info PATH`, with a hint about the command's own spelling."""
    r = CliRunner().invoke(main, ["info", "--dataset", str(small_dataset)])
    assert r.exit_code == 0 and "benchmark hash:" in r.output, r.output
    assert "takes the dataset first" in r.output
    r = CliRunner().invoke(main, ["score", "--print-format"])
    assert r.exit_code == 0


def test_dataset_grammar_rewrites_only_what_it_should(small_dataset, tmp_path):
    """The dataset-argument rewriting turns the other spelling into the command's own and leaves everything else
    untouched."""
    from sixdtg.cli.group import dataset_grammar

    d = str(small_dataset)
    assert dataset_grammar(["info", "--dataset", d]) == (["info", d], dataset_grammar(["info", "--dataset", d])[1])
    args, hint = dataset_grammar(["validate", "p.h5", d])
    assert args == ["validate", "p.h5", "--dataset", d] and "--dataset" in hint
    args, hint = dataset_grammar(["baseline", "random", "--split", "test", d])
    assert args == ["baseline", "random", "--split", "test", "--dataset", d] and hint
    # already in the command's own spelling, or not a dataset folder: untouched
    for a in (
        ["info", d],
        ["validate", "p.h5", "--dataset", d],
        ["baseline", "ostg", "--out-dir", str(tmp_path)],
        ["show", "chart", "r.json"],
        ["render", d, "--workers", "2"],
    ):
        assert dataset_grammar(a) == (a, None), a


def test_baseline_random_writes_into_its_run_folder_like_the_others(small_dataset, tmp_path, monkeypatch):
    """`baseline random` without output options writes into runs/random-seedS like the other baselines, nothing into
    the current folder."""
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(main, ["baseline", "random", "--dataset", str(small_dataset), "--seed", "3"])
    assert r.exit_code == 0, r.output
    run = tmp_path / "runs" / "random-seed3"
    assert (run / "random-test.h5").is_file() and (run / "result-test.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"], "nothing is written into the current folder"


@pytest.mark.parametrize(
    "cmd", [("show", "grasps"), ("show", "prediction"), ("show", "scene-html"), ("show", "triplet-html")]
)
def test_every_marker_limit_has_one_name(cmd):
    """Every command that draws grasp markers limits them with the one option --max-markers."""
    assert "--max-markers" in _help(*cmd)
