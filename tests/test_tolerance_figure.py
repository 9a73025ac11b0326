"""The one-stage track's tolerance figure (docs/benchmark.md): drawn over a real object, its colours
agree with the scorer, and its ground-truth grasp lands where the figure's camera says."""

import numpy as np
import pytest
from PIL import Image

from sixdtg import gripper
from sixdtg.benchmark.truth import GroundTruth, ground_truth_object_frame
from sixdtg.dataset import open_dataset
from sixdtg.viz import palette
from sixdtg.viz import tolerance_figure as F
from sixdtg.viz.offscreen import project


def test_tolerance_figure(small_dataset, tmp_path):
    """The tolerance figure draws every legend colour, its camera projects the shown grasp inside the picture, and
    its moved copies are the scorer's verdicts."""
    ds = open_dataset(small_dataset)
    i = int(ds.split_indices("test")[0])
    try:
        png = F.tolerance_figure(ds, ds.ids[i], tmp_path / "t.png", size=(480, 360), supersample=1)
    except Exception as exc:  # no GL backend on this machine
        if "backend" in str(exc).lower() or "egl" in str(exc).lower():
            pytest.skip(f"no offscreen GL: {exc}")
        raise
    with Image.open(png) as im:
        assert im.size == (480, 360) and im.text["sixdtg:figure"] == "tolerance"
        rgb = np.asarray(im.convert("RGB"))
    # every colour of the legend is drawn
    for col in (palette.GT_COLOR, F.BOX_COLOR, palette.MATCHED_COLOR, F.STRICT_COLOR, palette.UNMATCHED_COLOR):
        assert (np.abs(rgb.astype(int) - np.array(col)).sum(-1) < 30).sum() > 20, col
    # the figure's camera projects the shown grasp's point inside the picture
    ctx = GroundTruth(ds)
    gt, pts, _ = ground_truth_object_frame(ctx, i)
    T_wo = ctx.scene(int(ds.table["scene_index"][i]))["pose"][int(ds.table["object"][i])]
    uv = project(png, gripper.to_grasp_point(T_wo @ gt)[0])
    assert ((uv[:, 0] > 0) & (uv[:, 0] < 480) & (uv[:, 1] > 0) & (uv[:, 1] < 360)).any()
    # the moved copies are the scorer's verdicts (the figure refuses to draw otherwise)
    g = gt[0]
    for d, a, loose, strict in ((0.029, 29.0, True, False), (0.014, 14.0, True, True), (0.031, 0.0, False, False)):
        m = F.moved_grasp(g, d, a, [1.0, 0, 0], [0, 0, 1.0])
        from sixdtg.benchmark.metrics import matched

        hit = matched(m[None], g[None])
        assert hit[""][0] == loose and hit["strict_"][0] == strict
