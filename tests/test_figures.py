"""PNG figures of ``sixdtg show`` (sixdtg.viz.figures, sixdtg.viz.charts, sixdtg.cli.show) on the small
rendered dataset.

The checks read pixels: palette colours must appear where the figure draws them (the figure's camera
is in its PNG text chunk, so grasps can be projected onto it) and must be absent where nothing of
that kind is drawn.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from sixdtg import gripper, store
from sixdtg.benchmark import metrics as M
from sixdtg.benchmark.predictions import write_predictions
from sixdtg.cli.show import show
from sixdtg.errors import InputError
from sixdtg.reader import StoreReader
from sixdtg.viz import charts as C
from sixdtg.viz import figures as F
from sixdtg.viz import palette
from sixdtg.viz.offscreen import project
from sixdtg.vocab import vocabulary

SMALL = (320, 240)


def _rgb(path) -> np.ndarray:
    with Image.open(path) as im:
        assert im.format == "PNG"
        return np.asarray(im.convert("RGB")).astype(np.int64)


def _near(img, rgb, tol=10) -> np.ndarray:
    """(H, W) bool: pixels within ``tol`` of ``rgb`` in every channel."""
    return np.abs(img - np.asarray(rgb)).max(-1) <= tol


@pytest.fixture(scope="module")
def rich_object(ds):
    """(scene, object, {task id: n grasps}) of the object with the most tasks that have >= 5 grasps."""
    best = None
    for s in range(ds.n_scenes):
        g = StoreReader(ds.path).grasps(s)
        for k in np.unique(g["object"]):
            m = g["task_mask"][g["object"] == k].astype(np.int64)
            counts = {t: int(np.count_nonzero(m & (1 << t))) for t in range(len(vocabulary().tasks))}
            counts = {t: c for t, c in counts.items() if c >= 5}
            if best is None or len(counts) > len(best[2]):
                best = (s, int(k), counts)
    assert best is not None and len(best[2]) >= 2, "the small dataset should have an object with two tasks"
    return best


def _grasp_box(ds, scene, obj, cam_png, pad=8):
    """Pixel bounding box of the object's grasp markers (base, grasp point, fingertips) in a figure."""
    g = StoreReader(ds.path).grasps(scene)
    T = g["pose"][g["object"] == obj].astype(np.float64)
    pts = [T[:, :3, 3], gripper.to_grasp_point(T)[0]]
    for x in (-gripper.MAX_WIDTH / 2, gripper.MAX_WIDTH / 2):
        pts.append((T @ np.array([x, 0, gripper.FINGERTIP_Z, 1.0]))[:, :3])
    uv = project(cam_png, np.concatenate(pts))
    return uv.min(0) - pad, uv.max(0) + pad


def test_grasps_figure_colours_by_task(ds, rich_object, tmp_path):
    """The grasps figure draws each task's grasps in that task's colour, only where the grasps project, no colour of
    an absent task, and one task alone when asked."""
    scene, obj, counts = rich_object
    out = F.grasps_figure(ds, scene, obj, tmp_path / "g.png", size=SMALL, legend=False)
    img = _rgb(out)
    assert img.shape == (SMALL[1], SMALL[0], 3)
    lo, hi = _grasp_box(ds, scene, obj, out)
    vv, uu = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    inside = (uu + 0.5 >= lo[0]) & (uu + 0.5 <= hi[0]) & (vv + 0.5 >= lo[1]) & (vv + 0.5 <= hi[1])
    for t, rgb in enumerate(palette.TASK_COLORS[: len(vocabulary().tasks)]):
        px = _near(img, rgb)
        if t in counts:
            assert px.sum() >= 15, f"task {t} has {counts[t]} grasps but only {px.sum()} pixels of its colour"
            assert px[inside].sum() >= 0.98 * px.sum(), "task-coloured pixels outside the grasps' projection"
        else:
            assert px.sum() <= 2, f"task {t} has no grasps on this object but {px.sum()} pixels of its colour"
    # one task only: the other tasks' colours disappear
    keep = min(counts, key=lambda t: -counts[t])
    name = vocabulary().tasks[keep]
    img1 = _rgb(F.grasps_figure(ds, scene, obj, tmp_path / "g1.png", tasks=[name], size=SMALL, legend=False))
    for t in counts:
        n = _near(img1, palette.TASK_COLORS[t]).sum()
        assert (n >= 15) if t == keep else (n <= 2), (t, n)


def test_grasps_subsample_is_seeded_and_capped():
    """The grasp markers are a seeded sample, capped at max_markers (each grasp drawn once), that keeps every task."""
    mask = np.array([1] * 500 + [2] * 40 + [3] * 7, np.uint8)  # task 0, task 1, both
    a = F.select_task_grasps(mask, [0, 1], max_markers=50, seed=3)
    b = F.select_task_grasps(mask, [0, 1], max_markers=50, seed=3)
    assert a == b and len(a) <= 52
    assert len({i for i, _ in a}) == len(a), "a grasp is drawn once"
    assert {t for _, t in a} == {0, 1}
    assert F.select_task_grasps(mask, [0, 1], max_markers=50, seed=4) != a
    assert len(F.select_task_grasps(mask, [1], max_markers=1000)) == 47


def test_scene_figure_frusta_and_no_task_colours(ds, rich_object, tmp_path):
    """The scene figure frames every object, draws each camera's frustum along its optical axis and no task colour,
    and a store without rendered views draws the scene without frusta."""
    scene = rich_object[0]
    out = F.scene_figure(ds, scene, tmp_path / "s.png", size=(400, 300))
    img = _rgb(out)
    assert img.shape == (300, 400, 3)
    for t, rgb in enumerate(palette.TASK_COLORS):
        assert _near(img, rgb).sum() <= 2, f"scene figure has no grasps but shows task {t}'s colour"
    assert not np.all(img == img[0, 0]), "empty picture"
    # the picture frames the objects: every object's origin projects inside it
    sc = ds.reader.scene(scene)
    uv = project(out, np.array([np.asarray(o.pose)[:3, 3] for o in sc.objects]))
    assert ((uv >= 0) & (uv < [400, 300])).all(), uv
    # both cameras are drawn: their optical axes (camera -> table) run along frustum-coloured pixels
    # (the cameras themselves may stand outside the picture)
    frustum = _near(img, palette.FRUSTUM_COLOR, tol=4)
    vv, uu = np.nonzero(frustum)
    vps = ds.render_cfg.views_per_scene
    for k in range(vps):
        T = ds.view(scene * vps + k)["T_world_cam"]
        c, z = T[:3, 3], T[:3, 2]
        axis = c[None] + np.linspace(0, -c[2] / z[2], 60)[:, None] * z[None]
        q = project(out, axis)
        q = q[(q[:, 0] > 5) & (q[:, 0] < 395) & (q[:, 1] > 40) & (q[:, 1] < 295)]
        assert len(q), f"camera {k}'s axis does not cross the picture"
        # where it enters the picture (farther on, the objects it points at may hide it)
        near = [np.min(np.hypot(uu + 0.5 - a, vv + 0.5 - b)) < 4 for a, b in q[:3]]
        assert all(near), f"no frustum line along camera {k}'s axis"
    with Image.open(out) as im:
        assert im.text["sixdtg:figure"] == "scene"
    # a store whose views are not rendered yet: the scene without frusta
    copy = tmp_path / "scenes_only"
    shutil.copytree(ds.path, copy, ignore=shutil.ignore_patterns("views", "triplets"))
    store.update_root_attrs(copy, render_complete=False)
    img = _rgb(F.scene_figure(copy, scene, tmp_path / "s0.png", size=(400, 300), legend=False))
    assert _near(img[30:], palette.FRUSTUM_COLOR, tol=4).sum() == 0  # below the caption
    assert _near(img, palette.CUBE_COLOR, tol=60).sum() + _near(img, palette.TABLE_COLOR, tol=60).sum() > 1000


def test_cloud_figure_by_task_and_instance(ds, tmp_path):
    """The cloud figure colours points by their lowest task or by their object, and a triplet's cloud colours only
    its target's points of its task."""
    voc = vocabulary()
    view = int(np.argmax([np.count_nonzero(ds.view(v)["task_mask"]) for v in range(ds.n_views)]))
    vw = ds.view(view)
    m = vw["task_mask"].astype(np.int64)
    lowest = np.full(len(m), -1)  # a multi-task point shows its lowest task id
    for t in range(len(voc.tasks) - 1, -1, -1):
        lowest[(m & (1 << t)) != 0] = t
    expected = {t for t in range(len(voc.tasks)) if np.count_nonzero(lowest == t) >= 20}
    assert expected
    img = _rgb(F.cloud_figure(ds, view, tmp_path / "c.png", "task", size=SMALL, legend=False))
    assert img.shape == (SMALL[1], SMALL[0], 3)
    for t in range(len(voc.tasks)):
        n = _near(img, palette.TASK_COLORS[t]).sum()
        if t in expected:
            assert n >= 5, f"task {t}: {np.count_nonzero(lowest == t)} points, {n} pixels"
        elif not np.any(lowest == t):
            assert n <= 2, f"task {t} is absent from the view but has {n} pixels of its colour"
    assert _near(img, palette.NO_TASK_COLOR).sum() > 100
    # by instance: every visible object in its colour
    img = _rgb(F.cloud_figure(ds, str(view), tmp_path / "ci.png", "instance", size=SMALL, legend=False))
    objs = [int(i) - 16 for i in np.unique(vw["instance"]) if i >= 16 and np.count_nonzero(vw["instance"] == i) >= 30]
    for k in objs:
        assert _near(img, palette.object_color(k), tol=6).sum() >= 5, f"object {k}"
    # a triplet: only its target's points of its task are coloured
    i = int(np.argmax(ds.table["n_points"]))
    trip = ds[i]
    img = _rgb(F.cloud_figure(ds, trip.id, tmp_path / "ct.png", "task", size=SMALL, legend=False))
    tid = voc.task_id(trip.task)
    n_target = np.count_nonzero(
        (trip.instance_labels == trip.instance) & ((trip.task_mask.astype(int) & (1 << tid)) != 0)
    )
    if n_target >= 20:
        assert _near(img, palette.TASK_COLORS[tid]).sum() >= 5
    for t in set(range(len(voc.tasks))) - {tid}:
        assert _near(img, palette.TASK_COLORS[t]).sum() <= 2


@pytest.fixture(scope="module")
def prediction_case(ds, tmp_path_factory):
    """A triplet with >= 4 ground-truth grasps, and prediction files: GT (matched), shifted (unmatched), both."""
    i = int(np.argmax(ds.table["n_gt"] * (ds.table["n_points"] >= 100)))
    t = ds[i]
    assert len(t.gt_grasps) >= 4
    rng = np.random.default_rng(0)
    good = t.gt_grasps[rng.choice(len(t.gt_grasps), 4, replace=False)]
    bad = good.copy()
    bad[:, :3, 3] += np.array([0.07, 0.0, 0.0])  # 7 cm off: no ground-truth grasp within 3 cm
    bad = bad[~M.match_matrix(bad, t.gt_grasps).any(1)]
    assert len(bad) >= 2
    d = tmp_path_factory.mktemp("pred")
    files = {}
    for name, T in (("good", good), ("bad", bad), ("both", np.concatenate([good, bad]))):
        files[name] = write_predictions(
            d / f"{name}.h5",
            triplet_ids=[t.id],
            transforms=[T],
            scores=[np.linspace(1, 0.5, len(T))],
            dataset_hash=ds.benchmark_hash,
            split=t.split,
            method="test",
        )
    return t, files


def test_prediction_figure_matched_green_unmatched_red(ds, prediction_case, tmp_path):
    """The prediction figure draws matched predictions in the matched colour, unmatched ones in the unmatched colour,
    beside the ground truth."""
    t, files = prediction_case
    counts = {}
    for name, path in files.items():
        img = _rgb(F.prediction_figure(ds, path, t.id, tmp_path / f"{name}.png", size=SMALL, legend=False))
        assert img.shape == (SMALL[1], SMALL[0], 3)
        counts[name] = (
            _near(img, palette.MATCHED_COLOR).sum(),
            _near(img, palette.UNMATCHED_COLOR).sum(),
            _near(img, palette.GT_COLOR, tol=3).sum(),
        )
    g, r, gt = counts["both"]
    assert g >= 15 and r >= 15 and gt >= 5, counts
    assert counts["good"][0] >= 15 and counts["good"][1] == 0, counts
    assert counts["bad"][0] == 0 and counts["bad"][1] >= 15, counts


def test_prediction_figure_errors(ds, prediction_case, tmp_path):
    """The prediction figure refuses an unknown or malformed triplet id, a triplet the file has no entry for, and a
    file of another dataset (E060)."""
    t, files = prediction_case
    with pytest.raises(InputError, match="no triplet 's000000-v0-o9-cut'"):
        F.prediction_figure(ds, files["both"], "s000000-v0-o9-cut", tmp_path / "x.png")
    with pytest.raises(InputError, match="not of the form"):
        F.prediction_figure(ds, files["both"], "nonsense", tmp_path / "x.png")
    other = next(tid for tid in ds.ids if tid != t.id)
    with pytest.raises(InputError, match=f"no entry for triplet '{other}'"):
        F.prediction_figure(ds, files["both"], other, tmp_path / "x.png")
    wrong = write_predictions(
        tmp_path / "wrong.h5",
        triplet_ids=[t.id],
        transforms=[t.gt_grasps[:1]],
        scores=[[1.0]],
        dataset_hash="0" * 64,
        split=t.split,
        method="x",
    )
    with pytest.raises(InputError, match="E060"):
        F.prediction_figure(ds, wrong, t.id, tmp_path / "x.png")


def _result(values: dict) -> dict:
    return {
        "method": "m",
        "split": "test",
        "n_triplets": 9,
        "metrics": {m: {"mean": 0.5} for m in C.DEFAULT_METRICS},
        "breakdowns": {"task": {t: {m: v for m in C.DEFAULT_METRICS} for t, v in values.items()}},
    }


def test_task_bar_chart_bars(tmp_path):
    """The per-task bar chart's bar areas follow the values, absent tasks have no bar, and a result without per-task
    breakdowns or the asked metric is refused."""
    voc = vocabulary()
    a, b = voc.tasks[0], voc.tasks[4]
    out = C.task_bar_chart(_result({a: 0.8, b: 0.2}), tmp_path / "chart.png", size=(800, 500))
    img = _rgb(out)
    assert img.shape == (500, 800, 3)
    na, nb = _near(img, palette.TASK_COLORS[0], 2).sum(), _near(img, palette.TASK_COLORS[4], 2).sum()
    assert nb > 100 and 2.5 < na / nb < 5.5, (na, nb)  # bar areas follow the values (plus legend swatches)
    assert _near(img, palette.OVERALL_COLOR, 2).sum() > 100
    for t in (1, 2, 3, 5, 6):
        assert _near(img, palette.TASK_COLORS[t], 2).sum() == 0
    with pytest.raises(InputError, match=r"breakdowns\.task"):
        C.task_bar_chart({"metrics": {}}, tmp_path / "x.png")
    with pytest.raises(InputError, match=rf"breakdowns\.task\.{a}\.nope"):
        C.task_bar_chart(_result({a: 0.1}), tmp_path / "x.png", metrics=["nope"])
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InputError, match="bad.json: not valid JSON"):
        C.task_bar_chart(bad, tmp_path / "x.png")


def test_input_errors(ds, tmp_path):
    """Out-of-range scenes, objects and views, an unknown colouring, a bad size and a folder that is no store are
    refused, and nothing is written."""
    with pytest.raises(InputError, match=rf"scene 99 out of range: the dataset has {ds.n_scenes} scenes"):
        F.scene_figure(ds, 99, tmp_path / "x.png")
    with pytest.raises(InputError, match="scene 0 has .* objects .*got object 40"):
        F.grasps_figure(ds, 0, 40, tmp_path / "x.png")
    with pytest.raises(InputError, match=rf"view 500 out of range: the dataset has {ds.n_views} views"):
        F.cloud_figure(ds, 500, tmp_path / "x.png")
    with pytest.raises(InputError, match="color_by 'colour'"):
        F.cloud_figure(ds, 0, tmp_path / "x.png", "colour")
    with pytest.raises(InputError, match="size '320x'"):
        F.scene_figure(ds, 0, tmp_path / "x.png", size="320x")
    with pytest.raises(InputError, match="not a sixdtg dataset store"):
        F.scene_figure(tmp_path, 0, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


def test_cli(ds, prediction_case, tmp_path):
    """`sixdtg show scene|cloud|grasps|prediction|chart` write their PNGs, and a bad argument is one `Error:` line
    with exit status 2."""
    t, files = prediction_case
    run = CliRunner().invoke
    r = run(show, ["scene", str(ds.path), "0", "--out", str(tmp_path / "a" / "s.png"), "--size", "200x150"])
    assert r.exit_code == 0, r.output
    with Image.open(tmp_path / "a" / "s.png") as im:
        assert im.size == (200, 150)
    r = run(
        show, ["cloud", str(ds.path), t.id, "--color-by", "task", "--out", str(tmp_path / "c.png"), "--size", "200x150"]
    )
    assert r.exit_code == 0, r.output
    r = run(
        show,
        [
            "grasps",
            str(ds.path),
            str(t.scene),
            str(t.object),
            "--task",
            t.task,
            "--out",
            str(tmp_path / "g.png"),
            "--size",
            "200x150",
            "--backend",
            "auto",
        ],
    )
    assert r.exit_code == 0, r.output
    r = run(
        show,
        ["prediction", str(ds.path), str(files["both"]), t.id, "--out", str(tmp_path / "p.png"), "--size", "200x150"],
    )
    assert r.exit_code == 0, r.output
    res = tmp_path / "result.json"
    res.write_text(json.dumps(_result({t.task: 0.5})))
    r = run(show, ["chart", str(res), "--out", str(tmp_path / "ch.png")])
    assert r.exit_code == 0 and (tmp_path / "ch.png").is_file(), r.output
    # errors: one line naming the problem, exit status 2
    r = run(show, ["scene", str(ds.path), "99", "--out", str(tmp_path / "x.png")])
    assert r.exit_code == 2 and "Error:" in r.output and "scene 99 out of range" in r.output
    r = run(show, ["cloud", str(ds.path), "s000000-v0-o9-cut", "--out", str(tmp_path / "x.png")])
    assert r.exit_code == 2 and "no triplet 's000000-v0-o9-cut'" in r.output
    r = run(show, ["scene", str(ds.path), "0", "--out", str(tmp_path / "x.png"), "--size", "big"])
    assert r.exit_code == 2 and "expected WxH" in r.output


def test_prediction_figure_frames_every_near_prediction(ds, prediction_case, tmp_path):
    """Every drawn prediction within PREDICTION_FRAME_RADIUS of the target lies inside the picture, below
    the caption and legend rows (the legend never covers a marker)."""
    from sixdtg.benchmark.predictions import read_predictions

    t, files = prediction_case
    out = F.prediction_figure(ds, files["both"], t.id, tmp_path / "p.png", size=SMALL)
    pred = read_predictions(files["both"])
    P = t.T_world_cam @ np.asarray(pred.transforms[pred.of(pred.triplet_ids.index(t.id))], np.float64)
    pts = gripper.control_points(P).reshape(-1, 3)
    uv = project(out, pts)
    top = 3 * round(34 * min(SMALL) / 720) - 2  # the two caption rows and the legend row
    assert ((uv[:, 0] >= 0) & (uv[:, 0] < SMALL[0]) & (uv[:, 1] >= top) & (uv[:, 1] < SMALL[1])).all()


def test_methods_chart_one_bar_per_method_with_intervals(tmp_path):
    """The methods chart draws one bar per result in its own colour with heights following the values, and refuses
    results of both tracks or with a malformed metric."""

    def res(method, v):
        return {
            "method": method,
            "split": "test",
            "track": "one-stage",
            "metrics": {m: {"mean": v, "ci95": [v - 0.05, v + 0.05]} for m in C.DEFAULT_METRICS},
        }

    out = C.methods_chart([res("a", 0.8), res("b", 0.2)], tmp_path / "m.png", size=(800, 500))
    img = _rgb(out)
    na, nb = _near(img, C.METHOD_COLORS[0], 2).sum(), _near(img, C.METHOD_COLORS[1], 2).sum()
    assert nb > 100 and 2.5 < na / nb < 5.5, (na, nb)  # bar areas follow the values
    assert _near(img, C.METHOD_COLORS[2], 2).sum() == 0  # two results: two colours
    two = dict(res("c", 0.5), track="two-stage")
    with pytest.raises(InputError, match="both tracks"):
        C.methods_chart([res("a", 0.8), two], tmp_path / "x.png")
    with pytest.raises(InputError, match="metrics.success_rate@1"):
        C.methods_chart([{"method": "z", "metrics": {"success_rate@1": 3}}], tmp_path / "y.png")


def test_metric_labels_are_one_scheme():
    """Every metric key maps to its one human-readable label (SR@1, Cov@all, Prec strict, ...), an unknown key to
    itself."""
    from sixdtg.benchmark.leaderboard import metric_label

    assert [
        metric_label(m)
        for m in (
            "success_rate@1",
            "success_rate@10",
            "success_rate@all",
            "coverage@all",
            "coverage@10",
            "precision",
            "strict_success_rate@all",
            "strict_precision",
            "gt_coverage",
            "task_precision",
            "something_else",
        )
    ] == [
        "SR@1",
        "SR@10",
        "SR@all",
        "Cov@all",
        "Cov@10",
        "Prec",
        "SR@all strict",
        "Prec strict",
        "GT cov",
        "Task precision (SR)",
        "something_else",
    ]


def test_verdict_chart_stacks_each_categorys_outcomes(tmp_path):
    """The verdict chart draws one stacked bar per category, in the verdict colours, and refuses a report
    without counts."""

    from sixdtg.errors import InputError
    from sixdtg.viz.charts import verdict_chart
    from sixdtg.viz.palette import VERDICT_COLORS

    report = {
        "dataset": "d",
        "split": "test",
        "by_category": {
            "knife": {"grasps": 100, "reasons": {"ok": 70, "closing-other": 30}, "friction_pass_of_closing": 1.0},
            "mug": {"grasps": 50, "reasons": {"ok": 40, "friction": 10}, "friction_pass_of_closing": 0.8},
        },
    }
    out = verdict_chart(report, tmp_path / "v.png")
    img = np.asarray(Image.open(out).convert("RGB")).reshape(-1, 3)
    colours = {tuple(c) for c in np.unique(img, axis=0)}
    for r in ("ok", "closing-other", "friction"):
        assert VERDICT_COLORS[r] in colours, r
    assert VERDICT_COLORS["collision-palm"] not in colours
    with pytest.raises(InputError, match="by_category"):
        verdict_chart({"by_category": {}}, tmp_path / "w.png")
