"""``sixdtg show curve``: loss and validation metrics against step, checked on the pixels."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from sixdtg.cli.show import show
from sixdtg.errors import InputError
from sixdtg.viz import charts as F

SIZE = (640, 480)


def _rgb(path) -> np.ndarray:
    with Image.open(path) as im:
        assert im.format == "PNG" and im.text.get("sixdtg:figure") == "curve"
        return np.asarray(im.convert("RGB")).astype(np.int64)


def _near(img, rgb, tol=12) -> np.ndarray:
    return np.abs(img - np.asarray(rgb)).max(-1) <= tol


def _history(n=200, val_steps=(50, 100, 150, 200)):
    steps = list(range(1, n + 1))
    loss = [4.0 * 0.99**s for s in steps]  # 4 -> 0.54
    val = [
        {
            "step": s,
            "loss": 3.0 * 0.99**s,
            "success_rate@1": 0.1 + 0.7 * s / n,
            "precision": 0.3,
            "coverage@all": 0.9 - 0.7 * s / n,
        }
        for s in val_steps
    ]
    return {
        "format": F.HISTORY_FORMAT,
        "format_version": 1,
        "method": "ostg",
        "train_config": {"seed": 0, "batch_size": 4},
        "validation": {
            "how": "test",
            "triplets": 8,
            "metrics": ["loss", "success_rate@1", "precision", "coverage@all"],
        },
        "loss": {"step": steps, "total": loss},
        "val": val,
    }


def _ys(mask, cols):
    v, u = np.nonzero(mask)
    sel = np.isin(u, cols)
    return v[sel]


def test_curve_draws_falling_loss_and_each_metric_where_it_is(tmp_path):
    """The training curve draws the loss falling across the step axis, each validation metric in its colour below it
    from the first validation step, and one marker per validation."""
    out = F.training_curve(_history(), tmp_path / "c.png", size=SIZE, legend=False)
    img = _rgb(out)
    assert img.shape == (SIZE[1], SIZE[0], 3)
    loss = _near(img, F.LOSS_COLOR)
    cols = np.nonzero(loss.any(0))[0]
    assert loss.sum() > 200 and cols.max() - cols.min() > 0.6 * SIZE[0], "the loss spans the step axis"
    left, right = cols[cols < cols.min() + 40], cols[cols > cols.max() - 40]
    assert _ys(loss, left).mean() < _ys(loss, right).mean() - 40, "the loss falls (drawn higher at the start)"
    sr, prec, cov = (_near(img, F.CURVE_METRIC_COLORS[i]) for i in range(3))
    for m in (sr, prec, cov):
        assert m.sum() > 100
    # metrics share the lower panel, below every loss pixel
    assert np.nonzero(sr)[0].min() > np.nonzero(loss)[0].max()
    mc = np.nonzero(sr.any(0))[0]
    a, b = mc[mc < mc.min() + 20], mc[mc > mc.max() - 20]
    assert _ys(sr, a).mean() > _ys(sr, b).mean() + 40, "success rate rises"
    assert _ys(cov, a).mean() < _ys(cov, b).mean() - 40, "coverage falls"
    pv = np.nonzero(prec)[0]
    assert pv.max() - pv.min() <= 8, "a constant precision is a flat line"
    # the metrics start at the first validation step (50 of 200), not at step 0
    assert mc.min() > cols.min() + 0.15 * (cols.max() - cols.min())
    from scipy import ndimage

    assert ndimage.label(_near(img, F.VAL_LOSS_COLOR))[1] == 4, "one marker per validation"


def test_curve_without_validation_and_input_errors(tmp_path):
    """A history without validation draws the loss only; a file that is no history, unequal lengths, a missing file
    and a too small size are refused."""
    h = _history()
    h["val"] = []
    img = _rgb(F.training_curve(h, tmp_path / "n.png", size=SIZE, legend=False))
    assert _near(img, F.LOSS_COLOR).sum() > 200
    for rgb in (*F.CURVE_METRIC_COLORS, F.VAL_LOSS_COLOR):
        assert _near(img, rgb).sum() == 0
    with pytest.raises(InputError, match="not a training history"):
        F.training_curve({"format": "x"}, tmp_path / "x.png")
    bad = _history()
    bad["loss"]["total"] = bad["loss"]["total"][:-1]
    with pytest.raises(InputError, match="equally long"):
        F.training_curve(bad, tmp_path / "x.png")
    with pytest.raises(InputError, match="not found"):
        F.training_curve(tmp_path / "missing.history.json", tmp_path / "x.png")
    with pytest.raises(InputError, match="too small"):
        F.training_curve(_history(), tmp_path / "x.png", size=(100, 60))


def test_show_curve_cli_one_png_per_run(tmp_path):
    """`show curve` writes one PNG beside each history of a run folder, refuses one --out for two histories, takes a
    single history file, and refuses a folder without one."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "ostg.history.json").write_text(json.dumps(_history()))
    r = CliRunner().invoke(show, ["curve", str(run), "--size", "480x360"])
    assert r.exit_code == 0, r.output
    png = run / "ostg.curve.png"
    assert png.is_file() and str(png) in r.output
    assert _near(_rgb(png), F.CURVE_METRIC_COLORS[0]).sum() > 50
    (run / "cgn.history.json").write_text(json.dumps(_history(50, (25, 50))))
    r = CliRunner().invoke(show, ["curve", str(run)])
    assert r.exit_code == 0, r.output
    assert (run / "cgn.curve.png").is_file()
    r = CliRunner().invoke(show, ["curve", str(run), "--out", str(tmp_path / "one.png")])
    assert r.exit_code != 0 and "2 training histories" in r.output
    r = CliRunner().invoke(show, ["curve", str(run / "cgn.history.json"), "--out", str(tmp_path / "one.png")])
    assert r.exit_code == 0 and (tmp_path / "one.png").is_file()
    empty = tmp_path / "empty"
    empty.mkdir()
    r = CliRunner().invoke(show, ["curve", str(empty)])
    assert r.exit_code != 0 and "no training history" in r.output
