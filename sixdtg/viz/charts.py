"""The PNG charts of ``sixdtg show chart`` and ``show curve`` (``docs/figures.md``): a score result's
per-task bars, several results side by side, and a training run's loss and validation curves.

Drawn with Pillow only (:mod:`sixdtg.viz.draw`), no GL; metrics carry their human names
(:func:`sixdtg.benchmark.leaderboard.metric_label`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from sixdtg import format as fmt
from sixdtg.benchmark.leaderboard import metric_label
from sixdtg.errors import InputError
from sixdtg.viz.draw import (
    DEFAULT_SIZE,
    draw_legend_row,
    load_font,
    new_canvas,
    parse_size,
    save_png,
    text_size,
    vertical_text,
)
from sixdtg.viz.palette import OVERALL_COLOR, TEXT_COLOR, VERDICT_COLORS, task_color
from sixdtg.vocab import vocabulary

DEFAULT_METRICS = ("success_rate@1", "success_rate@10", "precision", "success_rate@all", "coverage@all")
"""Metrics of :func:`task_bar_chart` unless ``metrics`` is given."""
METHOD_COLORS = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
)
"""One colour per method in :func:`methods_chart` (tab10, in the order the results are given)."""
LOSS_COLOR = (40, 90, 200)
"""Training loss per step (thin) and its moving average (thick)."""
VAL_LOSS_COLOR = (230, 120, 0)
"""Validation loss, one marker per validation."""
CURVE_METRIC_COLORS: tuple[tuple[int, int, int], ...] = ((200, 30, 120), (20, 150, 90), (120, 60, 200), (150, 110, 20))
"""Validation metrics (in the order the history lists them, loss excluded), cycled."""
HISTORY_FORMAT = fmt.HISTORY_FORMAT
"""The ``format`` of a training history (written by :func:`sixdtg.baselines.train.train`)."""


# --- bar charts of score results -------------------------------------------------------------------


def _load_result(result) -> tuple[dict, str]:
    if isinstance(result, dict):
        return result, "result"
    path = Path(result)
    if not path.is_file():
        raise InputError(f"{path}: result file not found (write one with 'sixdtg score ... --out result.json')")
    try:
        return json.loads(path.read_text()), str(path)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from None


def _chart_frame(size, title: str, legend: list, what: str):
    """A bar chart's canvas: the title, a legend row under it and a 0-100 % axis with grid lines.
    Returns (image, its drawer, the scale, (label font, value font), (left, right, top, bottom) of the
    plot area)."""
    W, H = size
    s = min(W / 960, H / 720)
    img, d = new_canvas(size)
    f_title, f_lab, f_val = (
        load_font(max(10, int(17 * s))),
        load_font(max(9, int(13 * s))),
        load_font(max(8, int(11 * s))),
    )
    d.text((W / 2, 10 * s), title, fill=TEXT_COLOR, font=f_title, anchor="mt")
    sw = max(8, int(12 * s))
    ly = 10 * s + text_size(d, title, f_title)[1] + 12 * s
    draw_legend_row(d, legend, W, ly, sw, s, f_lab)
    left, right = int(70 * s), W - int(20 * s)
    top, bottom = int(ly + sw + 24 * s), H - int(60 * s)
    if bottom - top < 40:
        raise InputError(f"size {W}x{H} is too small for {what}")
    d.line([(left, top), (left, bottom), (right, bottom)], fill=TEXT_COLOR, width=max(1, int(s)))
    for pct in range(0, 101, 20):
        y = bottom - (bottom - top) * pct / 100
        if pct:
            d.line([(left + 1, y), (right, y)], fill=(225, 225, 225), width=1)
        d.line([(left - 5, y), (left, y)], fill=TEXT_COLOR, width=1)
        d.text((left - 8, y), f"{pct}", fill=TEXT_COLOR, font=f_lab, anchor="rm")
    return img, d, s, (f_lab, f_val), (left, right, top, bottom)


def task_bar_chart(result, out, *, metrics=None, size=DEFAULT_SIZE) -> Path:
    """Per-task bar chart of a score result (``sixdtg score --out result.json``, or its dict).

    One group of bars per metric (``DEFAULT_METRICS`` unless ``metrics``), one bar per task of
    ``breakdowns.task`` in ``TASK_COLORS`` (vocabulary order) plus the overall value in
    ``OVERALL_COLOR``; values in percent above the bars.
    """
    size = parse_size(size)
    res, where = _load_result(result)
    tasks, metrics, vals = _task_values(res, where, metrics)
    title = (
        f"per-task scores: {res.get('method', '?')} on {res.get('split', '?')} ({res.get('n_triplets', '?')} triplets)"
    )
    labels = [(t, task_color(t)) for t in tasks] + [("all tasks", OVERALL_COLOR)]
    img, d, s, fonts, box = _chart_frame(size, title, labels, "the bar chart")
    left, right, top, bottom = box
    ylab = vertical_text("score (%)", fonts[0], text_size(d, "score (%)", fonts[0]))
    img.paste(ylab, (int(8 * s), int((top + bottom) / 2 - ylab.size[1] / 2)))
    _task_bars(img, d, s, fonts, box, tasks, metrics, vals)
    return save_png(img, out, "chart")


def _task_values(res: dict, where: str, metrics):
    """``(tasks, metrics, values (metrics, tasks + 1))`` of a score result's ``breakdowns.task`` (the last
    column: the overall value, NaN when the result lacks it); InputError on a malformed result."""
    voc = vocabulary()
    try:
        per_task = res["breakdowns"]["task"]
    except (KeyError, TypeError):
        raise InputError(f"{where}: no field breakdowns.task (expected a result of 'sixdtg score')") from None
    if not isinstance(per_task, dict) or not per_task:
        raise InputError(f"{where}: breakdowns.task is empty; expected {{task: {{metric: value}}}}")
    overall = res.get("metrics", {}) if isinstance(res.get("metrics"), dict) else {}
    tasks = [t for t in voc.tasks if t in per_task]
    unknown = sorted(set(per_task) - set(voc.tasks))
    if unknown:
        raise InputError(f"{where}: breakdowns.task has unknown tasks {unknown}; valid tasks: {', '.join(voc.tasks)}")
    if metrics is None:
        first = per_task[tasks[0]]
        metrics = [m for m in DEFAULT_METRICS if m in first] or sorted(first)
    metrics = list(metrics)
    if not metrics:
        raise InputError(f"{where}: no metrics to draw")
    vals = np.zeros((len(metrics), len(tasks) + 1))
    for i, m in enumerate(metrics):
        for j, t in enumerate(tasks):
            v = per_task[t].get(m) if isinstance(per_task[t], dict) else None
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                have = ", ".join(sorted(per_task[t])) if isinstance(per_task[t], dict) else "nothing"
                raise InputError(
                    f"{where}: breakdowns.task.{t}.{m} is {v!r}, expected a number in [0, 1] (metrics there: {have})"
                )
            vals[i, j] = v
        o = overall.get(m, {})
        o = o.get("mean") if isinstance(o, dict) else o
        vals[i, -1] = o if isinstance(o, (int, float)) and not isinstance(o, bool) else np.nan
    return tasks, metrics, vals


def _task_bars(img, d, s: float, fonts, box, tasks: list, metrics: list, vals: np.ndarray) -> None:
    """The bars of :func:`task_bar_chart`: a group per metric, a bar per task and "all tasks", each with
    its value in percent above it."""
    f_lab, f_val = fonts
    left, right, top, bottom = box
    n_bars = len(tasks) + 1
    group = (right - left) / len(metrics)
    slot = group * 0.86 / n_bars
    bar = max(1.0, slot * 0.82)
    for i, m in enumerate(metrics):
        g0 = left + i * group + group * 0.07
        for j in range(n_bars):
            v = vals[i, j]
            x0 = g0 + j * slot + (slot - bar) / 2
            rgb = task_color(tasks[j]) if j < len(tasks) else OVERALL_COLOR
            if not np.isfinite(v):
                continue
            y = bottom - (bottom - top) * float(np.clip(v, 0, 1))
            d.rectangle([x0, min(y, bottom - 1), x0 + bar, bottom - 1], fill=rgb)
            _bar_value(img, d, f_val, v, x0, bar, slot, y)
        d.text((left + (i + 0.5) * group, bottom + 8 * s), metric_label(m), fill=TEXT_COLOR, font=f_lab, anchor="mt")


def _bar_value(img, d, f_val, v: float, x0: float, bar: float, slot: float, y: float) -> None:
    """A bar's value in percent above it (at ``y``), written upwards where the bar's slot is too narrow."""
    txt = f"{100 * v:.0f}" if v >= 0.1 or v == 0 else f"{100 * v:.1f}"
    tw = text_size(d, txt, f_val)[0]
    if tw <= slot + 2:
        d.text((x0 + bar / 2, y - 2), txt, fill=TEXT_COLOR, font=f_val, anchor="mb")
    else:  # too narrow: write the value upwards
        t_img = vertical_text(txt, f_val, (tw + 2, text_size(d, txt, f_val)[1] + 4), (1, 1))
        img.paste(t_img, (int(x0 + bar / 2 - t_img.size[0] / 2), int(y - 2 - t_img.size[1])))


def _result_metric(res: dict, m: str, where: str):
    """(mean, (lo, hi) or None) of metric ``m`` of a score result; (None, None) when it lacks it."""
    v = res.get("metrics", {}).get(m) if isinstance(res.get("metrics"), dict) else None
    if v is None:
        return None, None
    if not isinstance(v, dict) or not isinstance(v.get("mean"), (int, float)) or isinstance(v.get("mean"), bool):
        raise InputError(f"{where}: metrics.{m} is {v!r}, expected {{'mean': number, 'ci95': [lo, hi]}}")
    ci = v.get("ci95")
    ok = isinstance(ci, (list, tuple)) and len(ci) == 2 and all(isinstance(c, (int, float)) for c in ci)
    return float(v["mean"]), (tuple(float(c) for c in ci) if ok else None)


def methods_chart(results, out, *, metrics=None, size=DEFAULT_SIZE) -> Path:
    """Several score results side by side: one group of bars per metric (``DEFAULT_METRICS`` of the
    result's track unless ``metrics``), one bar per result in ``METHOD_COLORS``, with its 95% bootstrap
    interval as a whisker and the value in percent above it; metrics under their human names
    (:func:`sixdtg.benchmark.leaderboard.metric_label`). ``results``: result JSON paths or dicts
    (``sixdtg score ... --out result.json``), all of one track."""
    size = parse_size(size)
    loaded = [_load_result(r) for r in results]
    if not loaded:
        raise InputError("methods_chart: no result given")
    tracks = {r.get("track", fmt.ONE_STAGE) for r, _ in loaded}
    if len(tracks) > 1:
        raise InputError(
            f"results of both tracks given ({', '.join(w for _, w in loaded)}): their metrics differ; "
            "chart one track at a time"
        )
    if metrics is None:
        have = set.intersection(*[set(r.get("metrics", {})) for r, _ in loaded])
        metrics = [m for m in DEFAULT_METRICS if m in have] or sorted(have)
    metrics = list(metrics)
    if not metrics:
        raise InputError("methods_chart: the results share no metric")
    vals = [[_result_metric(r, m, w) for m in metrics] for r, w in loaded]
    names = []
    for r, w in loaded:
        n = str(r.get("method") or Path(w).stem)
        names.append(n if n not in names else f"{n} ({Path(w).name})")
    splits = sorted({str(r.get("split", "?")) for r, _ in loaded})
    title = f"{len(loaded)} methods on {', '.join(splits)} (bars: mean; whiskers: 95% bootstrap interval)"
    img, d, s, fonts, box = _chart_frame(
        size, title, [(n, METHOD_COLORS[i % len(METHOD_COLORS)]) for i, n in enumerate(names)], "the chart"
    )
    _method_bars(d, s, fonts, box, metrics, vals)
    return save_png(img, out, "chart")


def _method_bars(d, s: float, fonts, box, metrics: list, vals: list) -> None:
    """The bars of :func:`methods_chart`: a group per metric, a bar per result with its whisker and its
    value in percent."""
    f_lab, f_val = fonts
    left, right, top, bottom = box
    n = len(vals)
    group = (right - left) / len(metrics)
    slot = group * 0.86 / n
    bar = max(1.0, slot * 0.78)
    to_y = lambda v: bottom - (bottom - top) * float(np.clip(v, 0, 1))  # noqa: E731
    for i, m in enumerate(metrics):
        g0 = left + i * group + group * 0.07
        for j in range(n):
            mean, ci = vals[j][i]
            if mean is None:
                continue
            x0 = g0 + j * slot + (slot - bar) / 2
            d.rectangle(
                [x0, min(to_y(mean), bottom - 1), x0 + bar, bottom - 1], fill=METHOD_COLORS[j % len(METHOD_COLORS)]
            )
            y_text = to_y(mean)
            if ci is not None:
                xc, cap = x0 + bar / 2, max(2.0, bar / 4)
                d.line([(xc, to_y(ci[0])), (xc, to_y(ci[1]))], fill=TEXT_COLOR, width=max(1, int(s)))
                for c in ci:
                    d.line([(xc - cap, to_y(c)), (xc + cap, to_y(c))], fill=TEXT_COLOR, width=max(1, int(s)))
                y_text = min(y_text, to_y(ci[1]))
            txt = f"{100 * mean:.1f}"
            if text_size(d, txt, f_val)[0] <= slot + 2:
                d.text((x0 + bar / 2, y_text - 3), txt, fill=TEXT_COLOR, font=f_val, anchor="mb")
        d.text((left + (i + 0.5) * group, bottom + 8 * s), metric_label(m), fill=TEXT_COLOR, font=f_lab, anchor="mt")


# --- training curves -------------------------------------------------------------------------------


def _load_history(history) -> tuple[dict, str]:
    if isinstance(history, dict):
        h, where = history, "history"
    else:
        path = Path(history)
        if not path.is_file():
            raise InputError(f"{path}: training history not found (training writes NAME.history.json beside NAME.pt)")
        try:
            h, where = json.loads(path.read_text()), str(path)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(h, dict) or h.get("format") != HISTORY_FORMAT:
        raise InputError(f"{where}: not a training history (field 'format' should be '{HISTORY_FORMAT}')")
    loss = h.get("loss")
    if (
        not isinstance(loss, dict)
        or not isinstance(loss.get("step"), list)
        or not isinstance(loss.get("total"), list)
        or len(loss["step"]) != len(loss["total"])
    ):
        raise InputError(f"{where}: field loss should hold equally long lists 'step' and 'total'")
    if not isinstance(h.get("val", []), list):
        raise InputError(f"{where}: field val should be a list of {{step, loss, metric: value}}")
    return h, where


def _polyline(d, xs, ys, to_px, rgb, width: int) -> None:
    pts = [to_px(x, y) for x, y in zip(xs, ys, strict=False) if y is not None and math.isfinite(y)]
    if len(pts) >= 2:
        d.line(pts, fill=rgb, width=width, joint="curve")
    for p in pts if len(pts) < 2 else []:
        d.ellipse([p[0] - width, p[1] - width, p[0] + width, p[1] + width], fill=rgb)


def training_curve(history, out, *, size=DEFAULT_SIZE, legend: bool = True) -> Path:
    """Loss and validation metrics of one training run against step, as a PNG.

    ``history``: a ``NAME.history.json`` file (or its dict). Top panel: the training loss of every step
    in ``LOSS_COLOR`` (thin) with its moving average (thick) and the validation loss as markers in
    ``VAL_LOSS_COLOR``, on a log scale; bottom panel: each validation metric in percent, in
    ``CURVE_METRIC_COLORS``. Both panels share the step axis.
    """
    size = parse_size(size)
    h, where = _load_history(history)
    steps = [float(s) for s in h["loss"]["step"]]
    total = [float(v) for v in h["loss"]["total"]]
    val = [v for v in h.get("val", []) if isinstance(v, dict) and isinstance(v.get("step"), (int, float))]
    names = [m for m in (h.get("validation", {}) or {}).get("metrics", []) if m != "loss"]
    names = names or sorted({k for v in val for k in v if k not in ("step", "loss")})
    if not steps and not val:
        raise InputError(f"{where}: the history has no steps to draw")
    W, H = size
    s = min(W / 960, H / 720)
    img, d = new_canvas(size)
    f_title, f_lab = load_font(max(10, int(17 * s))), load_font(max(9, int(13 * s)))
    cfg = h.get("train_config", {}) or {}
    title = (
        f"{h.get('method', '?')}: seed {cfg.get('seed', '?')}, batch {cfg.get('batch_size', '?')}, {len(steps)} steps"
    )
    d.text((W / 2, 8 * s), title, fill=TEXT_COLOR, font=f_title, anchor="mt")
    left, right = int(80 * s), W - int(24 * s)
    top = int(8 * s + text_size(d, title, f_title)[1] + 34 * s)
    bottom = H - int(44 * s)
    mid = (top + bottom) // 2
    if bottom - top < 80 or right - left < 80:
        raise InputError(f"size {W}x{H} is too small for the training curve")
    panels = ((top, mid - int(14 * s)), (mid + int(14 * s), bottom))
    x_max = max([steps[-1] if steps else 1.0] + [float(v["step"]) for v in val])

    def xpx(x):
        return left + (right - left) * x / max(x_max, 1.0)

    _step_axis(d, panels, xpx, x_max, (left, right), s, f_lab)
    _loss_panel(d, panels[0], xpx, (left, right), steps, total, val, s, f_lab)
    _metrics_panel(d, panels[1], xpx, (left, right), val, names, h, s, f_lab)
    if not legend:
        return save_png(img, out, "curve")
    # legend row under the title
    items = [("train loss", LOSS_COLOR), ("val loss", VAL_LOSS_COLOR)]
    items += [(metric_label(n), CURVE_METRIC_COLORS[i % len(CURVE_METRIC_COLORS)]) for i, n in enumerate(names)]
    draw_legend_row(d, items, W, 8 * s + text_size(d, title, f_title)[1] + 10 * s, max(8, int(12 * s)), s, f_lab)
    return save_png(img, out, "curve")


def _step_axis(d, panels, xpx, x_max: float, lr, s: float, f_lab) -> None:
    """Both panels' axes, and the step ticks and label under the lower one."""
    left, right = lr
    bottom = panels[1][1]
    for y0, y1 in panels:
        d.line([(left, y0), (left, y1), (right, y1)], fill=TEXT_COLOR, width=max(1, int(s)))
    for k in range(6):  # step ticks under the lower panel
        x = x_max * k / 5
        d.line([(xpx(x), bottom), (xpx(x), bottom + 5)], fill=TEXT_COLOR, width=1)
        d.text((xpx(x), bottom + 8 * s), f"{x:.0f}", fill=TEXT_COLOR, font=f_lab, anchor="mt")
    d.text((right, bottom + 24 * s), "step", fill=TEXT_COLOR, font=f_lab, anchor="rt")


def _loss_panel(d, panel, xpx, lr, steps: list, total: list, val: list, s: float, f_lab) -> None:
    """The upper panel, log scale: the training loss of every step (thin), its moving average (thick) and
    the validation loss as markers."""
    left, right = lr
    y0, y1 = panel
    val_loss = [(float(v["step"]), float(v["loss"])) for v in val if isinstance(v.get("loss"), (int, float))]
    pos = [v for v in total + [vl for _, vl in val_loss] if v > 0 and math.isfinite(v)]
    if pos:
        lo, hi = math.log10(min(pos)), math.log10(max(pos))
        lo, hi = (lo - 0.05, hi + 0.05) if hi - lo > 1e-6 else (lo - 0.5, hi + 0.5)

        def lpx(x, y):
            return xpx(x), y1 - (y1 - y0) * (math.log10(y) - lo) / (hi - lo)

        for k in range(math.floor(lo), math.ceil(hi) + 1):
            for m in (1, 2, 5):
                v = m * 10.0**k
                if lo <= math.log10(v) <= hi:
                    yy = lpx(0, v)[1]
                    d.line([(left + 1, yy), (right, yy)], fill=(228, 228, 228), width=1)
                    d.text((left - 6, yy), f"{v:g}", fill=TEXT_COLOR, font=f_lab, anchor="rm")
        ok = [(x, y) for x, y in zip(steps, total, strict=False) if y > 0 and math.isfinite(y)]
        _polyline(d, [x for x, _ in ok], [y for _, y in ok], lpx, LOSS_COLOR, 1)
        win = max(1, len(ok) // 50)
        ys = np.array([y for _, y in ok])
        if len(ys):
            smooth = np.convolve(ys, np.ones(win) / win, mode="valid")
            _polyline(
                d, [ok[i + win - 1][0] for i in range(len(smooth))], list(smooth), lpx, LOSS_COLOR, max(2, int(3 * s))
            )
        r = max(3, int(4 * s))
        for x, y in val_loss:
            if y > 0:
                px, py = lpx(x, y)
                d.ellipse([px - r, py - r, px + r, py + r], fill=VAL_LOSS_COLOR)
    d.text((left + 8, y0 + 4), "loss (log scale)", fill=TEXT_COLOR, font=f_lab, anchor="lt")


def _metrics_panel(d, panel, xpx, lr, val: list, names: list, h: dict, s: float, f_lab) -> None:
    """The lower panel: each validation metric in percent against step."""
    left, right = lr
    y0, y1 = panel
    for pct in range(0, 101, 25):
        yy = y1 - (y1 - y0) * pct / 100
        if pct:
            d.line([(left + 1, yy), (right, yy)], fill=(228, 228, 228), width=1)
        d.text((left - 6, yy), f"{pct}%", fill=TEXT_COLOR, font=f_lab, anchor="rm")

    def mpx(x, y):
        return xpx(x), y1 - (y1 - y0) * float(np.clip(y, 0, 1))

    for i, name in enumerate(names):
        pts = [(float(v["step"]), v.get(name)) for v in val]
        pts = [(x, float(y)) for x, y in pts if isinstance(y, (int, float)) and not isinstance(y, bool)]
        _polyline(
            d,
            [x for x, _ in pts],
            [y for _, y in pts],
            mpx,
            CURVE_METRIC_COLORS[i % len(CURVE_METRIC_COLORS)],
            max(2, int(3 * s)),
        )
    if not val:
        d.text(((left + right) / 2, (y0 + y1) / 2), "no validation recorded", fill=TEXT_COLOR, font=f_lab, anchor="mm")
    how = (h.get("validation", {}) or {}).get("how")
    d.text((left + 8, y0 + 4), "validation" + (f" ({how})" if how else ""), fill=TEXT_COLOR, font=f_lab, anchor="lt")


# --- the verdict's outcomes per category ---------------------------------------------------------------


def verdict_chart(report: dict, out, *, size=DEFAULT_SIZE) -> Path:
    """Stacked bars of the physical verdicts of a dataset's ground truth, one bar per category: the share
    of its grasps with each outcome (:data:`sixdtg.viz.palette.VERDICT_COLORS`), with the number of
    grasps and the share of those that close on their target that passes friction under each bar.

    ``report``: the JSON of ``scripts/perf/bench_verdict.py`` (``by_category``: ``{category: {"grasps":
    n, "reasons": {reason: count}, "friction_pass_of_closing": share}}``, plus ``dataset`` and ``split``).
    """
    size = parse_size(size)
    cats = report.get("by_category")
    if not isinstance(cats, dict) or not cats:
        raise InputError("verdict chart: the report has no 'by_category' counts (write it with bench_verdict.py)")
    names = sorted(cats)
    present = [r for r in VERDICT_COLORS if any(cats[c]["reasons"].get(r) for c in names)]
    title = f"physical verdicts of the ground truth: {report.get('dataset', '?')}, {report.get('split', '?')}"
    img, d, s, fonts, box = _chart_frame(size, title, [(r, VERDICT_COLORS[r]) for r in present], "the chart")
    left, right, top, bottom = box
    f_lab, f_val = fonts
    ylab = vertical_text("grasps (%)", f_lab, text_size(d, "grasps (%)", f_lab))
    img.paste(ylab, (int(8 * s), int((top + bottom) / 2 - ylab.size[1] / 2)))
    slot = (right - left) / len(names)
    bar = slot * 0.6
    for i, c in enumerate(names):
        n = max(1, int(cats[c]["grasps"]))
        x0 = left + i * slot + (slot - bar) / 2
        y = float(bottom)
        for r in present:
            h = (bottom - top) * cats[c]["reasons"].get(r, 0) / n
            if h > 0:
                d.rectangle([x0, y - h, x0 + bar, y], fill=VERDICT_COLORS[r])
            y -= h
        share = cats[c].get("friction_pass_of_closing")
        under = f"{c} ({cats[c]['grasps']:,})"
        d.text((x0 + bar / 2, bottom + 8 * s), under, fill=TEXT_COLOR, font=f_lab, anchor="mt")
        if share is not None:
            lab = f"friction {100 * share:.2f}%"
            d.text((x0 + bar / 2, bottom + 26 * s), lab, fill=TEXT_COLOR, font=f_val, anchor="mt")
    return save_png(img, out, "verdict-chart")
