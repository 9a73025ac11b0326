"""The Random baseline: reproducible, valid predictions, scores between the extremes."""

import numpy as np
from click.testing import CliRunner

from sixdtg.baselines.random_baseline import predict, stable_grasps
from sixdtg.benchmark.predictions import read_predictions
from sixdtg.benchmark.scorer import ScoringContext, ground_truth, score
from sixdtg.cli import main
from sixdtg.dataset import open_dataset
from sixdtg.vocab import vocabulary


def test_random_baseline_is_reproducible_valid_and_in_between(small_dataset, tmp_path):
    a = predict(small_dataset, tmp_path / "a.h5", seed=0)
    b = predict(small_dataset, tmp_path / "b.h5", seed=0)
    c = predict(small_dataset, tmp_path / "c.h5", seed=1)
    pa, pb, pc = read_predictions(a), read_predictions(b), read_predictions(c)
    np.testing.assert_array_equal(pa.transforms, pb.transforms)
    assert pa.transforms.shape != pc.transforms.shape or not np.array_equal(pa.transforms, pc.transforms)
    ds = open_dataset(small_dataset)
    ctx = ScoringContext(ds)
    voc = vocabulary()
    kept = total = 0
    for j, tid in enumerate(pa.triplet_ids):
        i = ds.index_of(tid)
        stable = stable_grasps(ctx, i)
        gt, _ = ground_truth(ctx, i)
        assert len(stable) >= len(gt)
        mine = pa.transforms[pa.of(j)]
        # every kept grasp is one of the target's stable grasps
        d = np.abs(mine[:, None] - stable[None]).reshape(len(mine), len(stable), -1).max(-1) if len(mine) else np.zeros((0, 1))
        assert (d.min(1) < 1e-5).all() if len(mine) else True
        kept += len(mine)
        total += len(stable) / len(voc.tasks_of(voc.categories[int(ds.table["category"][i])]))
    assert 0.7 < kept / total < 1.3  # about 1 / n_tasks of the stable grasps
    r = score(a, ds, bootstrap=0)
    prec = r["metrics"]["precision"]["mean"]
    assert 0.05 < prec < 0.95


def test_cli_baseline_random(small_dataset, tmp_path):
    r = CliRunner().invoke(main, ["baseline", "random", "--dataset", str(small_dataset), "--out", str(tmp_path / "r.h5"),
                                  "--result", str(tmp_path / "r.json")])
    assert r.exit_code == 0, r.output
    assert "random (seed 0)" in r.output and "precision" in r.output
    assert (tmp_path / "r.json").is_file()
