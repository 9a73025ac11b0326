"""Predictions coloured by their physical verdict: the palette, the colour of each grasp
(sixdtg.viz.grasp_verdicts), ``sixdtg show prediction --color-by verdict`` and the triplet page's verdict
layers, legend and counts, on the small rendered dataset.

The predictions are ground-truth task grasps of one triplet (most of which work) and the same grasps
moved straight down into the table: "sunk" ones, moved until the palm's centre is on the table top (the
palm crosses the top face: ``collision-palm``), and "buried" ones, moved 30 cm down. The table is 60 cm
thick and the verdict tests the gripper's boxes against triangles, so a gripper wholly inside the table
touches none: a buried grasp fails (its palm crossing the top, or its fingers closing on air), but not
always by collision. The colours are tested through the colour assignment, not read from pixels.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from sixdtg import gripper
from sixdtg import verdict as V
from sixdtg.benchmark import metrics as M
from sixdtg.benchmark.predictions import write_predictions
from sixdtg.cli.show import show
from sixdtg.errors import InputError
from sixdtg.scenes import make_table
from sixdtg.viz import figures as F
from sixdtg.viz import grasp_verdicts as GV
from sixdtg.viz import palette
from sixdtg.viz import scene_pages as SP

SMALL = (320, 240)
OK = palette.VERDICT_COLORS["ok"]
PALM = palette.VERDICT_COLORS["collision-palm"]


def _down(T_cam: np.ndarray, T_wc: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """Grasps T_cam_gripper (n, 4, 4) moved down by dz (n,) metres in the world frame."""
    W = T_wc @ T_cam
    W[:, 2, 3] -= dz
    return np.linalg.inv(T_wc) @ W


@pytest.fixture(scope="module")
def case(ds, tmp_path_factory):
    """(triplet, predictions file, transforms in file order, {group: slice}): 6 ground-truth task grasps,
    then those 6 sunk (palm centre on the table top), then those 6 buried (30 cm down)."""
    i = int(np.argmax(ds.table["n_gt"] * (ds.table["n_points"] >= 100)))
    t = ds[i]
    assert len(t.gt_grasps) >= 6
    T_wc = np.asarray(t.T_world_cam, np.float64)
    good = np.asarray(t.gt_grasps[:6], np.float64)
    palm_centre = np.append(gripper.PALM_BOUNDS.mean(0), 1.0)
    top = float(make_table(ds.scene_cfg.table).mesh.bounds[1, 2])
    palm_z = (T_wc @ good @ palm_centre)[:, 2]
    sunk = _down(good, T_wc, palm_z - top)
    buried = _down(good, T_wc, np.full(len(good), 0.3))
    T = np.concatenate([good, sunk, buried])
    path = write_predictions(
        tmp_path_factory.mktemp("verdict") / "pred.h5",
        triplet_ids=[t.id],
        transforms=[T],
        scores=[np.linspace(1.0, 0.1, len(T))],  # file order is rank order
        dataset_hash=ds.benchmark_hash,
        split=t.split,
        method="verdict test",
    )
    groups = {"good": slice(0, 6), "sunk": slice(6, 12), "buried": slice(12, 18)}
    return t, path, T, groups


@pytest.fixture(scope="module")
def reasons(ds, case):
    """The verdicts of the case's 18 predictions, as the figures judge them."""
    t, _, T, _ = case
    return GV.judge_drawn(ds, t.index, T)


def test_one_verdict_colour_per_reason():
    """The palette has one colour per verdict, named and ordered as sixdtg.verdict.REASONS, all different; an
    unknown name is refused."""
    assert tuple(palette.VERDICT_COLORS) == V.REASONS
    colours = list(palette.VERDICT_COLORS.values())
    assert len(set(colours)) == len(colours)
    assert palette.verdict_color("friction") == palette.VERDICT_COLORS["friction"]
    with pytest.raises(InputError, match="verdict 'nope'"):
        palette.verdict_color("nope")
    assert GV.COLOR_BY == ("match", "verdict")


def test_verdict_colours_ok_for_ground_truth_collision_for_sunk(ds, case, reasons):
    """Ground-truth grasps take the ok colour (most of them), sunk ones the collision-palm colour, buried ones
    never the ok colour; each colour is its verdict's, and the legend and counts name what is there."""
    t, _, T, g = case
    assert reasons.dtype == np.int8 and len(reasons) == len(T)
    colours = GV.verdict_colors(reasons)
    assert colours.shape == (len(T), 3) and colours.dtype == np.uint8
    is_ok = (colours == OK).all(1)
    assert is_ok[g["good"]].sum() >= 3, [V.REASONS[r] for r in reasons]
    assert (colours[g["sunk"]] == PALM).all(), [V.REASONS[r] for r in reasons[g["sunk"]]]
    assert not is_ok[g["sunk"]].any() and not is_ok[g["buried"]].any()
    for r, c in zip(reasons, colours, strict=True):
        assert tuple(int(x) for x in c) == palette.VERDICT_COLORS[V.REASONS[r]]
    assert (GV.verdict_colors(GV.reason_names(reasons)) == colours).all()  # names or indices
    counts = GV.verdict_counts(reasons)
    assert list(counts) == list(V.REASONS) and sum(counts.values()) == len(T)
    assert counts["ok"] == int(is_ok.sum()) and counts["collision-palm"] >= 6
    legend = GV.verdict_legend(reasons)
    present = [r for r in V.REASONS if counts[r]]
    assert legend == [(f"{r} ({counts[r]})", palette.VERDICT_COLORS[r]) for r in present]
    assert GV.verdict_colors([]).shape == (0, 3) and GV.judge_drawn(ds, t.index, T, []).shape == (0,)


def test_verdicts_match_the_benchmark_and_the_reference(ds, case, reasons):
    """The colours follow the benchmark's own verdict (judge_triplet), compiled or not: the numpy reference
    (the fall-back without numba) gives the same verdicts."""
    t, _, T, _ = case
    order = np.array([3, 7, 14, 0])
    assert (GV.judge_drawn(ds, t.index, T, order, compiled=False) == reasons[order]).all()


def _stub_render(calls):
    def render(cam, solids, overlays, **kw):
        calls.append([tuple(int(c) for c in rgb) for _, rgb in overlays])
        return Image.new("RGB", (cam.intrinsics.width, cam.intrinsics.height), palette.BACKGROUND)

    return render


def test_default_colouring_is_unchanged(ds, case, tmp_path, monkeypatch):
    """The default colouring is the match colouring: it never judges, draws matched and unmatched predictions
    only, and writes the same bytes as color_by="match"; color_by="verdict" draws the verdict colours instead
    (the renderer is stubbed, so the bytes are the figure's own: caption, legend, camera)."""
    t, path, T, _ = case
    calls = []
    monkeypatch.setattr(F, "render", _stub_render(calls))

    def no_judging(*a, **k):
        raise AssertionError("the match colouring judged the grasps")

    monkeypatch.setattr(F, "judge_drawn", no_judging)
    a = F.prediction_figure(ds, path, t.id, tmp_path / "a.png", size=SMALL)
    b = F.prediction_figure(ds, path, t.id, tmp_path / "b.png", size=SMALL, color_by="match")
    assert a.read_bytes() == b.read_bytes()
    # the default's caption and legend, as they were before the verdict colouring
    text = []
    monkeypatch.setattr(F, "draw_caption", lambda img, lines, scale: text.append(("caption", list(lines))))
    monkeypatch.setattr(F, "draw_legend_band", lambda img, items, top, rows, scale: text.append(("legend", items)))
    F.prediction_figure(ds, path, t.id, tmp_path / "d.png", size=SMALL)
    nm = int(M.match_matrix(T, t.gt_grasps).any(1).sum())
    (_, caption), (_, items) = text
    assert caption[0] == f"{t.id} ({t.category}, {t.task}), verdict test"
    assert caption[1].startswith(f"{len(T)} predictions: {nm} matched, {len(T) - nm} unmatched; "), caption
    target = (f"target: object {t.object} ({t.category})", palette.shade(palette.object_color(t.object), 0.8))
    assert items == [
        ("matched", palette.MATCHED_COLOR),
        ("unmatched", palette.UNMATCHED_COLOR),
        ("ground truth", palette.GT_COLOR),
        target,
    ]
    calls[2:] = []
    assert calls[0] == calls[1] and calls[0][-3:] == [palette.GT_COLOR, palette.MATCHED_COLOR, palette.UNMATCHED_COLOR]
    assert not set(calls[0]) & set(palette.VERDICT_COLORS.values())
    monkeypatch.undo()
    monkeypatch.setattr(F, "render", _stub_render(calls))
    c = F.prediction_figure(ds, path, t.id, tmp_path / "c.png", size=SMALL, color_by="verdict")
    assert c.read_bytes() != a.read_bytes()
    assert palette.MATCHED_COLOR not in calls[2] and {OK, PALM} <= set(calls[2])
    with pytest.raises(InputError, match="color_by 'task'"):
        F.prediction_figure(ds, path, t.id, tmp_path / "x.png", color_by="task")


def test_cli_color_by_verdict_writes_a_png(ds, case, tmp_path):
    """`sixdtg show prediction ... --color-by verdict` writes the PNG; an unknown colouring is a usage error."""
    t, path, _, _ = case
    out = tmp_path / "v" / "p.png"
    args = ["prediction", str(ds.path), str(path), t.id, "--out", str(out), "--size", "320x240"]
    r = CliRunner().invoke(show, [*args, "--color-by", "verdict"])
    assert r.exit_code == 0, r.output
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size == SMALL and im.text["sixdtg:figure"] == "prediction"
        img = np.asarray(im.convert("RGB")).astype(np.int64)
    assert (np.abs(img - OK).max(-1) <= 10).sum() > 0  # at least the legend's swatch
    r = CliRunner().invoke(show, [*args, "--color-by", "reason"])
    assert r.exit_code == 2 and "--color-by" in r.output
    assert "match|verdict" in r.output or "'match', 'verdict'" in r.output


def _page_payload(text: str) -> dict:
    m = re.search(r'<script type="application/json" id="sixdtg-data">(.*?)</script>', text, re.S)
    assert m, "no data block"
    return json.loads(m.group(1))


def test_triplet_page_colours_by_verdict_with_legend_and_counts(ds, case, reasons, tmp_path):
    """With predictions the triplet page draws one layer per verdict present in its colour (the match layers
    hidden), names each verdict with its count in the legend and counts every verdict in a table; without
    predictions it has none of them."""
    t, path, T, _ = case
    text = SP.triplet_page(ds, t.id, tmp_path / "t.html", predictions=path).read_text()
    data = _page_payload(text)
    counts = GV.verdict_counts(reasons)
    layers = {L["id"]: L for L in data["layers"] if L["group"] == "verdicts"}
    assert sorted(layers) == sorted(f"verdict-{r}" for r in V.REASONS if counts[r])
    for r in V.REASONS:
        if counts[r]:
            L = layers[f"verdict-{r}"]
            assert L["visible"] and L["n_segments"] == 4 * counts[r] and tuple(L["color"]) == palette.VERDICT_COLORS[r]
            assert {"label": f"verdict {r} ({counts[r]})", "color": list(palette.VERDICT_COLORS[r])} in data["legend"]
    match = [L for L in data["layers"] if L["group"] == "predictions"]
    assert len(match) == 2 and not any(L["visible"] for L in match)
    table = re.search(r'<table id="verdicts".*?</table>', text, re.S)
    assert table, "no verdict table"
    rows = dict(re.findall(r'<tr data-verdict="([a-z-]+)" data-count="(\d+)">', table.group(0)))
    assert rows == {r: str(n) for r, n in counts.items()}
    assert f"physical verdicts of the {len(T)} drawn predictions" in table.group(0)
    assert "verdicts" not in data  # the counts are the table's, not the viewer's
    bare = SP.triplet_page(ds, t.id, tmp_path / "bare.html").read_text()
    assert 'id="verdicts"' not in bare and "verdict" not in json.dumps(_page_payload(bare)["legend"])
    assert not [L for L in _page_payload(bare)["layers"] if L["group"] in ("verdicts", "predictions")]


def test_triplet_page_without_meshes_keeps_the_match_layers(ds, case, tmp_path, monkeypatch):
    """When the verdicts cannot be computed (the asset library moved) the page says so and shows the match
    layers, without a verdict table."""
    t, path, _, _ = case

    def moved(*a, **k):
        raise InputError("/gone: not an asset library")

    monkeypatch.setattr(SP, "judge_drawn", moved)
    text = SP.triplet_page(ds, t.id, tmp_path / "t.html", predictions=path).read_text()
    data = _page_payload(text)
    assert "physical verdicts not shown" in text and 'id="verdicts"' not in text
    assert not [L for L in data["layers"] if L["group"] == "verdicts"]
    assert all(L["visible"] for L in data["layers"] if L["group"] == "predictions")
