"""GraspNet-1Billion rows as a submission: ``from_graspnet`` turns rows of ``gripper.to_graspnet`` into a
predictions file that reads back to the same poses and scores as the ground truth it came from."""

import numpy as np

from sixdtg import gripper
from sixdtg.benchmark import read_predictions, write_predictions
from sixdtg.benchmark.predictions import expected_input_format, from_graspnet
from sixdtg.benchmark.scorer import score


def test_submission_round_trip_and_graspnet_converter(tmp_path, ds, truth):
    """Ground truth converted to GraspNet rows and back through from_graspnet keeps its poses, ids and
    method, and scores SR@1 = 1; the printed input format names the file's error codes and datasets."""
    ids = [t[0] for t in truth]
    rows = [gripper.to_graspnet(g, 0.05, score=0.5) for _, g, _ in truth]
    p = write_predictions(
        tmp_path / "gn.h5", **from_graspnet(rows, ids, dataset_hash=ds.benchmark_hash, split="test", method="gn")
    )
    r = read_predictions(p)
    assert r.triplet_ids == ids and r.method == "gn"
    np.testing.assert_allclose(r.transforms[r.of(0)], truth[0][1], atol=1e-9)
    assert score(p, ds, bootstrap=0)["metrics"]["success_rate@1"]["mean"] == 1.0
    assert "E050" in expected_input_format() and "/transforms" in expected_input_format()
