"""The leaderboard as a static, self-contained web page, and the page head every generated page shares.

``leaderboard_page(entries, out)`` writes one HTML file from the leaderboard entries
(:mod:`sixdtg.benchmark.leaderboard`): the two tracks as separate parts, as in the paper's Table 3
(two-stage first), and in each a section per (dataset hash, scorer version, split), reference entries
with a null hash in their own section ("original 6DTG data, not comparable"), a table per section
that sorts on a click on a column header (or from the URL: ``#sort=coverage@all``, ``&dir=asc``),
the kind and verification of each entry as badges, and inline SVG bar charts: the overall metrics and,
for entries that carry a per-task breakdown, each metric per task. One-stage tables show the grasps
behind success_rate@all (flagged over 100) and keep the bracketing rows in a second table body below
the methods, which sorting leaves in place. Nothing is fetched from the network.

A per-task breakdown is read from ``breakdowns.task`` (the form ``sixdtg score`` writes:
``{task: {metric: value}}``) or ``per_task`` (``{task: {metric: value or {"mean": value}}}``).

The pages' click commands live in :mod:`sixdtg.cli.pages`.
"""

from __future__ import annotations

import html
from pathlib import Path

from sixdtg import format as fmt
from sixdtg._version import __version__
from sixdtg.benchmark.leaderboard import (
    COLUMNS,
    MANY_GRASPS,
    NOT_COMPARABLE,
    TRACK_COLUMNS,
    TRACK_LEGENDS,
    TRACK_TITLES,
    TRACKS,
    check_entry,
    group_entries,
    load_entries,
    metric_label,
    migrate_entry,
    rank_key,
)
from sixdtg.errors import InputError

SERIES_COLORS = [
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
]
_KNOWN = [c[0] for c in COLUMNS]
_e = html.escape


def _entries(entries_or_dir) -> list[dict]:
    if entries_or_dir is None or isinstance(entries_or_dir, (str, Path)):
        if entries_or_dir is not None and not Path(entries_or_dir).is_dir():
            raise InputError(f"{entries_or_dir}: not a folder of leaderboard entries (--entries)")
        return load_entries(entries_or_dir)
    out = []
    for i, e in enumerate(entries_or_dir):
        where = str(e.get("_file", f"entry {i}")) if isinstance(e, dict) else f"entry {i}"
        e = migrate_entry(e, where)
        check_entry(e, where)
        out.append(e)
    return out


def _mean(v):
    if isinstance(v, dict):
        v = v.get("mean")
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def per_task(e: dict) -> dict:
    """``{task: {metric: value}}`` of an entry's per-task breakdown (empty when it has none)."""
    src = None
    b = e.get("breakdowns")
    if isinstance(b, dict) and isinstance(b.get("task"), dict):
        src = b["task"]
    elif isinstance(e.get("per_task"), dict):
        src = e["per_task"]
    out = {}
    for task, vals in (src or {}).items():
        if not isinstance(vals, dict):
            continue
        row = {str(m): _mean(v) for m, v in vals.items() if _mean(v) is not None}
        if row:
            out[str(task)] = row
    return out


def _metric_order(keys, track: str | None = None) -> list[str]:
    """The track's columns first (in their order), then the other known metrics, then the rest."""
    keys = set(keys)
    first = [c[0] for c in TRACK_COLUMNS[track]] if track else []
    known = first + [k for k in _KNOWN if k not in first]
    return [k for k in known if k in keys] + sorted(k for k in keys if k not in known)


def _fmt(v: dict) -> str:
    s = f"{100 * v['mean']:.2f}"
    if isinstance(v.get("std"), (int, float)):
        s += f' <span class="std">&plusmn; {100 * v["std"]:.2f}</span>'
    return s


def _grasps_note(e: dict) -> str:
    """The most grasps a one-stage entry sent for one triplet, flagged over MANY_GRASPS."""
    g = e.get("grasps_per_triplet")
    if not isinstance(g, dict):
        return ""
    n = int(g["max"])
    if n > MANY_GRASPS:
        return f' <span class="flag-many" title="more than {MANY_GRASPS} grasps per triplet">({n} grasps, over {MANY_GRASPS})</span>'
    return f' <span class="grasps">({n} grasps)</span>'


def _code_link(e: dict) -> str:
    code = str(e.get("code", ""))
    if code.startswith(("https://", "http://")):
        return f'<a href="{_e(code, quote=True)}" rel="noopener">{_e(e["method"])}</a>'
    return _e(e["method"])


def bar_chart(title: str, categories: list[str], series: list[tuple[str, list]], *, chart_id: str = "") -> str:
    """An inline SVG grouped bar chart, values in [0, 1] shown in %; ``series`` = [(name, values)], None = no bar."""
    n_cat, n_ser = max(1, len(categories)), max(1, len(series))
    bw = max(6, min(22, 160 // n_ser))
    gw = n_ser * bw + 18
    left, top, ph = 44, 28, 180
    width = max(480, left + n_cat * gw + 10)
    height = top + ph + 64
    out = [
        f'<svg class="chart" width="{width}" height="{height}" '
        f'viewBox="0 0 {width} {height}" role="img" data-chart="{_e(chart_id, quote=True)}" '
        f'aria-label="{_e(title, quote=True)}">',
        f'<text x="{left}" y="16" class="chart-title">{_e(title)}</text>',
    ]
    for pct in (0, 25, 50, 75, 100):
        y = top + ph - ph * pct / 100
        out.append(
            f'<line x1="{left}" x2="{width - 6}" y1="{y:.1f}" y2="{y:.1f}" class="grid"/>'
            f'<text x="{left - 6}" y="{y + 4:.1f}" class="tick" text-anchor="end">{pct}%</text>'
        )
    for ci, cat in enumerate(categories):
        x0 = left + ci * gw + 9
        for si, (name, vals) in enumerate(series):
            v = vals[ci] if ci < len(vals) else None
            if v is None:
                continue
            h = ph * max(0.0, min(1.0, v))
            x = x0 + si * bw
            col = SERIES_COLORS[si % len(SERIES_COLORS)]
            out.append(
                f'<rect class="bar" x="{x}" y="{top + ph - h:.1f}" width="{bw - 2}" height="{max(h, 0.5):.1f}" '
                f'fill="{col}"><title>{_e(name)}, {_e(cat)}: {100 * v:.2f}%</title></rect>'
            )
        out.append(
            f'<text x="{x0 + n_ser * bw / 2:.1f}" y="{top + ph + 14}" class="tick" text-anchor="middle">'
            f"{_e(metric_label(cat))}</text>"
        )
    ly = top + ph + 32
    lx = left
    for si, (name, _) in enumerate(series):
        col = SERIES_COLORS[si % len(SERIES_COLORS)]
        label = name if len(name) <= 40 else name[:39] + "\u2026"
        w = 26 + 7 * len(label)
        if lx > left and lx + w > width - 6:
            lx, ly = left, ly + 15
        out.append(
            f'<rect x="{lx}" y="{ly - 9}" width="10" height="10" fill="{col}"/>'
            f'<text x="{lx + 14}" y="{ly}" class="tick">{_e(label)}</text>'
        )
        lx += w
    out.append("</svg>")
    svg = "".join(out)
    if ly > top + ph + 32:  # the legend wrapped: make room
        svg = svg.replace(
            f'height="{height}" viewBox="0 0 {width} {height}"',
            f'height="{ly + 12}" viewBox="0 0 {width} {ly + 12}"',
            1,
        )
    return svg


def _group_section(gi: int, key: tuple, es: list[dict]) -> str:
    track, h, scorer, _split = key
    es = sorted(es, key=rank_key)
    metrics = _metric_order({m for e in es for m in e["metrics"]}, track)
    names = sorted({e["dataset"]["name"] for e in es})
    splits = sorted({e["split"] for e in es})
    heading, sub = _group_heading(h, scorer, names)
    p = [
        f'<section class="group" id="group-{gi}" data-track="{_e(track, quote=True)}" '
        f'data-hash="{_e(str(h) if h else "null", quote=True)}" '
        f'data-scorer="{_e(scorer, quote=True)}" data-entries="{len(es)}">',
        f"<h3>{_e(heading)}</h3>",
        sub,
        f'<p class="meta">{len(es)} entr{"y" if len(es) == 1 else "ies"}; split{"s" if len(splits) > 1 else ""} '
        f"{_e(', '.join(splits))}. Values in %, mean &plusmn; std over seeds where available. "
        f"Click a column header to sort.</p>",
    ]
    split_col = len(splits) > 1  # a group is one split: the column shows only when a group holds several
    p += _table_head(gi, metrics, split_col)
    in_brackets = False
    for rank, e in enumerate(es):
        if e["kind"] == "bracket" and not in_brackets:  # a second body: sorting moves the methods only
            p.append('</tbody><tbody class="brackets">')
            in_brackets = True
        p += _entry_row(rank, e, metrics, split_col)
    p.append("</tbody></table>")
    p += _group_charts(gi, es, metrics)
    p.append("</section>")
    return "\n".join(p)


def _group_heading(h, scorer: str, names: list[str]) -> tuple[str, str]:
    """``(heading, the paragraph under it)`` of a group of dataset hash ``h`` (None: the paper's data)."""
    if h is None:
        heading = "original 6DTG data, not comparable"
        sub = (
            f'<p class="warn">{_e(NOT_COMPARABLE)}: numbers as reported in the paper '
            f"({_e(', '.join(names))}, scorer {_e(scorer)}).</p>"
        )
    else:
        heading = f"{', '.join(names)}, scorer {scorer}"
        sub = f'<p class="meta">dataset hash <code>{_e(h)}</code>, scorer version {_e(scorer)}</p>'
    return heading, sub


def _table_head(gi: int, metrics: list[str], split_col: bool) -> list[str]:
    """The lines that open a group's table, up to its first ``<tbody>``: a sortable header per column."""
    cols = (
        [("method", "Method", "text")]
        + ([("split", "Split", "text")] if split_col else [])
        + [(m, metric_label(m), "num") for m in metrics]
        + [("kind", "Kind", "text"), ("verification", "Verification", "text"), ("command", "Command", "text")]
    )
    p = [f'<table class="board" data-group="{gi}"><thead><tr>']
    for k, label, typ in cols:
        p.append(
            f'<th data-key="{_e(k, quote=True)}" data-type="{typ}" title="{_e(k, quote=True)}" tabindex="0">'
            f'{_e(label)}<span class="arrow"></span></th>'
        )
    p.append("</tr></thead><tbody>")
    return p


def _entry_facts(e: dict) -> str:
    """The folded ``details`` of an entry's method cell (paper, seeds, hardware, training, note), or ``""``."""
    note = e.get("note") if not e.get("legacy") else f"{e.get('note') or ''} [legacy: {e['legacy']}]".strip()
    facts = [
        (lbl, e.get(f))
        for f, lbl in (("paper", "paper"), ("seeds", "seeds"), ("hardware", "hardware"), ("training_time", "training"))
    ] + [("note", note)]
    facts = "".join(f"<div><b>{_e(lbl)}</b>: {_e(str(v))}</div>" for lbl, v in facts if v not in (None, ""))
    return f'<details class="facts"><summary>details</summary>{facts}</details>' if facts else ""


def _entry_row(rank: int, e: dict, metrics: list[str], split_col: bool) -> list[str]:
    """The lines of one entry's table row: method, (split), the metrics, kind, verification and command."""
    cls = ' class="bracket"' if e["kind"] == "bracket" else ""
    p = [
        f'<tr{cls} data-method="{_e(e["method"], quote=True)}" data-file="{_e(str(e.get("_file", "")), quote=True)}" '
        f'data-rank="{rank}">'
    ]
    p.append(
        f'<td class="method" data-value="{_e(e["method"].lower(), quote=True)}">{_code_link(e)}{_entry_facts(e)}</td>'
    )
    if split_col:
        p.append(f'<td data-value="{_e(e["split"], quote=True)}">{_e(e["split"])}</td>')
    for m in metrics:
        v = e["metrics"].get(m)
        if v is None:
            p.append('<td class="num" data-value="">&ndash;</td>')
        else:
            p.append(
                f'<td class="num" data-value="{float(v["mean"])!r}">{_fmt(v)}{_grasps_note(e) if m == "success_rate@all" else ""}</td>'
            )
    kind, ver = ("local", "not an entry") if e.get("_local") else (e["kind"], e["verification"])
    p.append(
        f'<td data-value="{_e(kind, quote=True)}"><span class="badge kind-{_e(kind, quote=True)}">{_e(kind)}</span></td>'
    )
    mark = "\u2713 " if ver == "verified" else ""
    p.append(
        f'<td data-value="{_e(ver, quote=True)}"><span class="badge ver-{_e(ver, quote=True)}">{mark}{_e(ver)}</span></td>'
    )
    p.append(f'<td data-value="{_e(e["command"], quote=True)}"><code>{_e(e["command"])}</code></td></tr>')
    return p


def _group_charts(gi: int, es: list[dict], metrics: list[str]) -> list[str]:
    """The lines of a group's bar charts: the overall metrics, then each metric per task for the entries
    that carry a per-task breakdown (or a note that none does)."""
    series = [(e["method"], [(_mean(e["metrics"].get(m))) for m in metrics]) for e in es]
    p = ['<div class="charts">' + bar_chart("Overall", metrics, series, chart_id=f"{gi}-overall")]
    with_tasks = [(e, per_task(e)) for e in es]
    with_tasks = [(e, t) for e, t in with_tasks if t]
    if with_tasks:
        tasks = sorted({t for _, pt in with_tasks for t in pt})
        tm = _metric_order({m for _, pt in with_tasks for row in pt.values() for m in row})
        for m in tm:
            ser = [(e["method"], [pt.get(t, {}).get(m) for t in tasks]) for e, pt in with_tasks]
            if any(v is not None for _, vals in ser for v in vals):
                p.append(bar_chart(f"{metric_label(m)} per task", tasks, ser, chart_id=f"{gi}-task-{m}"))
        p.append("</div>")
    else:
        p.append('</div><p class="meta no-tasks">No per-task breakdown in these entries.</p>')
    return p


SORT_JS = r"""(function () {
  "use strict";
  function cellValue(row, i, num) {
    var v = row.cells[i].getAttribute("data-value");
    if (num) return v === "" || v === null ? null : parseFloat(v);
    return (v || "").toLowerCase();
  }
  function sortTable(table, key, dir) {
    var ths = table.tHead.rows[0].cells, col = -1, num = false;
    for (var i = 0; i < ths.length; i++) {
      if (ths[i].getAttribute("data-key") === key) { col = i; num = ths[i].getAttribute("data-type") === "num"; }
    }
    if (col < 0) return false;
    dir = dir || (num ? "desc" : "asc");
    var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows), sign = dir === "asc" ? 1 : -1;
    rows.sort(function (a, b) {
      var x = cellValue(a, col, num), y = cellValue(b, col, num);
      if (x === null && y === null) return a.getAttribute("data-rank") - b.getAttribute("data-rank");
      if (x === null) return 1;  // empty cells last in both directions
      if (y === null) return -1;
      if (x < y) return -sign;
      if (x > y) return sign;
      return a.getAttribute("data-rank") - b.getAttribute("data-rank");
    });
    rows.forEach(function (r) { body.appendChild(r); });
    for (i = 0; i < ths.length; i++) {
      ths[i].removeAttribute("aria-sort");
      ths[i].querySelector(".arrow").textContent = "";
    }
    ths[col].setAttribute("aria-sort", dir === "asc" ? "ascending" : "descending");
    ths[col].querySelector(".arrow").textContent = dir === "asc" ? " \u25b2" : " \u25bc";
    table.setAttribute("data-sort", key);
    table.setAttribute("data-dir", dir);
    return true;
  }
  function fromHash() {
    var h = (window.location.hash || "").replace(/^#/, ""), o = {};
    h.split("&").forEach(function (kv) {
      var i = kv.indexOf("=");
      if (i > 0) o[decodeURIComponent(kv.slice(0, i))] = decodeURIComponent(kv.slice(i + 1));
    });
    if (o.sort) {
      var tables = document.querySelectorAll("table.board");
      for (var t = 0; t < tables.length; t++) sortTable(tables[t], o.sort, o.dir);
    }
  }
  var tables = document.querySelectorAll("table.board");
  Array.prototype.forEach.call(tables, function (table) {
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th) {
      function go() {
        var key = th.getAttribute("data-key"), num = th.getAttribute("data-type") === "num";
        var dir = table.getAttribute("data-sort") === key
          ? (table.getAttribute("data-dir") === "asc" ? "desc" : "asc") : (num ? "desc" : "asc");
        sortTable(table, key, dir);
      }
      th.addEventListener("click", go);
      th.addEventListener("keydown", function (ev) { if (ev.key === "Enter" || ev.key === " ") { ev.preventDefault(); go(); } });
    });
  });
  window.addEventListener("hashchange", fromHash);
  fromHash();
  window.sixdtgSort = sortTable;
  document.body.setAttribute("data-status", "ready");
})();"""

_CSS = """
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", sans-serif; color: #222; margin: 0 auto; padding: 16px 24px 40px; max-width: 1400px; }
h1 { font-size: 22px; margin: 0 0 4px; }
h2 { font-size: 18px; margin: 28px 0 4px; border-bottom: 1px solid #ddd; padding-bottom: 4px; }
.meta { color: #555; margin: 4px 0; }
.warn { background: #fff6e0; border: 1px solid #f0d890; padding: 6px 8px; border-radius: 4px; margin: 6px 0; }
table.board { border-collapse: collapse; margin: 10px 0; font-size: 13px; }
table.board th, table.board td { border-bottom: 1px solid #e6e6e6; padding: 5px 8px; text-align: left; vertical-align: top; }
table.board th { background: #f4f5f7; cursor: pointer; user-select: none; white-space: nowrap; position: sticky; top: 0; }
table.board th:hover { background: #e8eaee; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
.std { color: #777; font-size: 11px; }
.small { color: #666; font-size: 11px; }
code { font-size: 12px; background: #f4f4f4; padding: 1px 3px; border-radius: 3px; word-break: break-word; }
.badge { display: inline-block; border-radius: 10px; padding: 1px 8px; font-size: 12px; white-space: nowrap; border: 1px solid transparent; }
.kind-reference { background: #eceff3; color: #444; border-color: #ccd; }
.kind-reproduced { background: #e0efff; color: #0b4f8a; border-color: #9cc6f0; }
.kind-submitted { background: #fff1dc; color: #8a4b00; border-color: #f0c98c; }
.kind-bracket { background: #f3eefa; color: #553377; border-color: #c9b4e6; }
tbody.brackets tr td { font-style: italic; background: #fafafa; }
tbody.brackets tr:first-child td { border-top: 2px solid #bbb; }
.flag-many { color: #a40000; font-size: 11px; font-weight: 600; }
.grasps { color: #777; font-size: 11px; }
section.track > h2 { font-size: 20px; border-bottom: 2px solid #bbb; }
h3 { font-size: 16px; margin: 22px 0 4px; }
.ver-verified { background: #e3f6e5; color: #1c6b2a; border-color: #9fd6a7; }
.ver-self-reported { background: #fff; color: #666; border-color: #bbb; border-style: dashed; }
td.method { min-width: 280px; max-width: 420px; font-weight: 600; }
details summary { cursor: pointer; color: #555; font-size: 11px; font-weight: normal; }
details.facts { font-size: 12px; color: #444; font-weight: normal; }
details.facts div { margin: 2px 0; }
.charts { display: flex; flex-wrap: wrap; gap: 12px; }
svg.chart { background: #fff; border: 1px solid #eee; border-radius: 4px; }
svg .chart-title { font-size: 13px; font-weight: 600; fill: #222; }
svg .tick { font-size: 11px; fill: #555; }
svg .grid { stroke: #e4e4e4; stroke-width: 1; }
"""


ERROR_HOOK = """(function () {
  var b = document.body;
  function rec(m) { var e = b.getAttribute("data-errors"); b.setAttribute("data-errors", (e ? e + " | " : "") + String(m)); }
  window.onerror = function (msg, src, line, col) { rec(msg + " (line " + line + ":" + col + ")"); };
  window.addEventListener("unhandledrejection", function (ev) { rec("unhandled rejection: " + ev.reason); });
  window.sixdtgError = rec;
})();"""
"""Records uncaught errors in ``<body data-errors>``, where tests and users can read them."""


def page_head(title: str, css: str) -> str:
    """``<!DOCTYPE html>`` to ``</head>`` of every generated page, with its format version; ``title``
    is escaped here."""
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="sixdtg-format" content="{fmt.PAGE_FORMAT} v{fmt.PAGE_VERSION}">
<meta name="generator" content="sixdtg {__version__}">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{html.escape(title)}</title>
<style>{css}</style>
</head>
"""


def render_leaderboard(entries_or_dir=None, *, title: str = "sixdtg leaderboard") -> str:
    """The leaderboard page as a string (see :func:`leaderboard_page`)."""
    entries = _entries(entries_or_dir)
    groups = group_entries(entries)
    toc, parts, gi = [], [], 0
    for track in TRACKS:
        mine = [(k, es) for k, es in groups if k[0] == track]
        if not mine:
            continue
        items, secs = [], []
        for (tr, h, scorer, split), es in mine:
            name = (
                "original 6DTG data, not comparable"
                if h is None
                else ", ".join(sorted({e["dataset"]["name"] for e in es})) + f", split {split}, scorer {scorer}"
            )
            items.append(f'<li><a href="#group-{gi}">{_e(name)}</a> ({len(es)})</li>')
            secs.append(_group_section(gi, (tr, h, scorer, split), es))
            gi += 1
        toc.append(f'<li><a href="#track-{track}">{_e(TRACK_TITLES[track])}</a><ul>{"".join(items)}</ul></li>')
        parts.append(
            f'<section class="track" id="track-{track}" data-track="{track}"><h2>{_e(TRACK_TITLES[track])}</h2>'
            f'<p class="meta">{_e(TRACK_LEGENDS[track])}</p>\n' + "\n".join(secs) + "</section>"
        )
    toc = "".join(toc)
    sections = "\n".join(parts)
    if not groups:
        sections = '<p class="meta">No entries.</p>'
    return (
        page_head(title, _CSS)
        + f"""<body data-status="loading" data-errors="" data-groups="{len(groups)}" data-entries="{len(entries)}">
<script>{ERROR_HOOK}</script>
<h1>{_e(title)}</h1>
<p class="meta">{len(entries)} entries in {len(groups)} group{"" if len(groups) == 1 else "s"}, in two tracks as in the paper's
Table 3; a group per dataset (benchmark hash), scorer version and split: numbers are comparable only inside a group. Kinds: <span class="badge kind-reference">reference</span>
numbers reported elsewhere, <span class="badge kind-reproduced">reproduced</span> run with this toolkit by its maintainers,
<span class="badge kind-submitted">submitted</span>, <span class="badge kind-bracket">bracket</span> a bracketing row computed
by the toolkit; <span class="badge ver-verified">&#x2713; verified</span> the maintainers reran
the command, <span class="badge ver-self-reported">self-reported</span> not rerun. Metrics: <code>docs/benchmark.md</code>.</p>
<ul class="toc">{toc}</ul>
{sections}
<script>{SORT_JS}</script>
</body>
</html>
"""
    )


def leaderboard_page(entries_dir_or_entries=None, out="leaderboard.html", *, title: str = "sixdtg leaderboard") -> Path:
    """Write the leaderboard page; ``entries_dir_or_entries`` is a folder of entry JSON files (None:
    ``benchmark/entries``) or a list of entry dicts (each checked with ``check_entry``). Returns the path."""
    text = render_leaderboard(entries_dir_or_entries, title=title)
    out = Path(out)
    if out.is_dir():
        raise InputError(f"{out}: is a folder; --out needs an HTML file name")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    return out
