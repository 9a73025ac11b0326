"""The interactive 3-D pages (sixdtg.viz.scene_pages) and the leaderboard page (sixdtg.viz.leaderboard_page).

Browser tests load the pages in headless Chromium (Debian package ``chromium``; they skip when it is
absent) with ``--dump-dom`` and read what the page's own script wrote into the DOM: ``data-status`` on
<body> is "ready" only after the first frame was drawn, ``data-errors`` collects uncaught errors, the
viewer records its renderer and what it drew, and the leaderboard tables can be sorted from the URL
(``#sort=KEY``) so the order shows in the dumped DOM.
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from sixdtg.errors import InputError

REPO = Path(__file__).resolve().parents[1]
ENTRIES = REPO / "benchmark" / "entries"
CONSOLE_NOISE = ("GL Driver Message", "Automatic fallback to software WebGL")


# --- helpers -------------------------------------------------------------------------------------


def _browser() -> str:
    for name in ("chromium", "chromium-browser"):
        exe = shutil.which(name)
        if exe:
            return exe
    pytest.skip("headless Chromium not found (install the Debian package: apt-get install -y chromium)")


class _DOM(HTMLParser):
    def __init__(self):
        super().__init__()
        self.body: dict = {}
        self.tags: list = []
        self.tables: list = []

    def handle_starttag(self, tag, attrs):
        a = {k: (v if v is not None else "") for k, v in attrs}
        self.tags.append((tag, a))
        if tag == "body":
            self.body = a
        elif tag == "table":
            self.tables.append({"attrs": a, "rows": []})
        elif tag == "tr" and "data-method" in a and self.tables:
            self.tables[-1]["rows"].append(a["data-method"])

    def find(self, tag, **want):
        return [a for t, a in self.tags if t == tag and all(a.get(k.replace("_", "-")) == v for k, v in want.items())]


def _load(page: Path, tmp_path: Path, fragment: str = "", flags=()) -> _DOM:
    """Load a page in headless Chromium; return the parsed DOM after the scripts ran (no console errors)."""
    exe = _browser()
    profile = tmp_path / f"profile-{abs(hash((str(page), fragment)))}"
    cmd = [
        exe,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        f"--user-data-dir={profile}",
        "--window-size=1024,768",
        "--virtual-time-budget=5000",
        "--enable-logging=stderr",
        "--v=0",
        *flags,
        "--dump-dom",
        page.resolve().as_uri() + fragment,
    ]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    assert r.returncode == 0, r.stderr[-2000:]
    console = [ln for ln in r.stderr.splitlines() if ":CONSOLE" in ln and not any(n in ln for n in CONSOLE_NOISE)]
    bad = [ln for ln in console if re.search(r"Uncaught|Error|error|GL_INVALID", ln)]
    assert not bad, "console errors:\n" + "\n".join(bad)
    dom = _DOM()
    dom.feed(r.stdout)
    assert dom.body, f"no <body> in the dumped DOM: {r.stdout[:500]!r}"
    assert dom.body.get("data-errors", "") == "", dom.body["data-errors"]
    return dom


def _no_remote_resources(text: str) -> None:
    """No script, stylesheet, image or frame is loaded from anywhere: everything inline."""

    class P(HTMLParser):
        bad: list = []
        n_script = 0

        def handle_starttag(self, tag, attrs):
            a = dict(attrs)
            if tag == "script":
                P.n_script += 1
                if a.get("src") is not None:
                    P.bad.append((tag, a))
            if tag in ("link", "img", "iframe", "embed", "object", "source", "audio", "video") and any(
                a.get(k) for k in ("src", "href", "data", "srcset")
            ):
                P.bad.append((tag, a))

    P.bad = []
    P().feed(text)
    assert P.bad == [], P.bad
    assert P.n_script >= 1
    assert not re.search(r"<(script|link|img|iframe)[^>]+(src|href)\s*=\s*[\"']?\s*(https?:)?//", text, re.I)
    assert "@import" not in text and "url(http" not in text


def _payload(page: Path) -> dict:
    m = re.search(r'<script type="application/json" id="sixdtg-data">(.*?)</script>', page.read_text(), re.S)
    assert m, "no data block"
    return json.loads(m.group(1))


def _decode(a: dict) -> np.ndarray:
    dt = {"f4": "<f4", "u4": "<u4", "u2": "<u2", "u1": "u1"}[a["dtype"]]
    return np.frombuffer(base64.b64decode(a["b64"]), dtype=dt)


def _counts(data: dict, visible_only: bool = True, hidden_groups=()) -> dict:
    c = {"mesh": 0, "points": 0, "lines": 0}
    for L in data["layers"]:
        vis = L["visible"] and L["group"] not in hidden_groups
        if visible_only and not vis:
            continue
        n = len(_decode(L["positions"])) // 3
        c[L["type"]] += (
            len(_decode(L["indices"])) // 3 if L["type"] == "mesh" else (n // 2 if L["type"] == "lines" else n)
        )
    return c


# --- 3-D pages -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def scene_html(small_dataset, tmp_path_factory):
    from sixdtg.viz.scene_pages import scene_page

    return scene_page(small_dataset, 0, tmp_path_factory.mktemp("pages") / "scene0.html")


def test_scene_page_is_self_contained_and_small(scene_html, small_dataset):
    """A scene page loads nothing from outside, stays under 5 MB, cannot close its JSON early, and holds the meshes,
    every view's cloud and the world-frame grasps within the triangle budget."""
    text = scene_html.read_text()
    _no_remote_resources(text)
    assert scene_html.stat().st_size < 5e6
    assert text.count("</script>") == text.count("<script")  # the JSON cannot close its script early
    data = _payload(scene_html)
    groups = {L["group"] for L in data["layers"]}
    assert {"meshes", "cloud", "grasps"} <= groups
    from sixdtg.dataset import open_dataset
    from sixdtg.reader import StoreReader

    ds = open_dataset(small_dataset)
    sc = StoreReader(small_dataset).scene(0)
    ids = {L["id"] for L in data["layers"]}
    assert "mesh-objects" in ids and "mesh-table" in ids and ("mesh-cubes" in ids) == bool(sc.cubes)
    clouds = [L for L in data["layers"] if L["group"] == "cloud"]
    assert len(clouds) == ds.render_cfg.views_per_scene
    assert all(len(_decode(L["positions"])) == 3 * ds.render_cfg.n_points for L in clouds)
    # grasp layers: one per task present, in the world frame (points near the objects, above the table)
    for L in data["layers"]:
        if L["type"] == "mesh":
            v, f = _decode(L["positions"]).reshape(-1, 3), _decode(L["indices"]).reshape(-1, 3)
            assert len(f) and f.max() < len(v) and len(_decode(L["colors"])) == 3 * len(v)
        if L["group"] == "grasps" and L["visible"]:
            seg = _decode(L["positions"]).reshape(-1, 3)
            assert len(seg) % 8 == 0 and seg[:, 2].min() > -0.05
    assert sum(L.get("n_triangles", 0) for L in data["layers"]) <= 60000 + 5000


def test_scene_page_respects_budgets(small_dataset, tmp_path):
    """A scene page keeps to the triangle and grasp budgets it is given."""
    from sixdtg.viz.scene_pages import scene_page

    p = scene_page(small_dataset, 1, tmp_path / "s.html", max_triangles=3000, max_grasps=5)
    data = _payload(p)
    objects = [L for L in data["layers"] if L["id"] == "mesh-objects"][0]
    assert objects["n_triangles"] <= 3000
    for L in data["layers"]:
        if L["group"] == "grasps":
            assert L["n_segments"] <= 5 * 4


@pytest.mark.browser
@pytest.mark.parametrize("renderer", ["webgl", "canvas"])
def test_scene_page_renders_in_chromium(scene_html, tmp_path, renderer):
    """The scene page draws every layer's triangles, points and lines in Chromium, with WebGL and with the canvas
    fallback, and offers a toggle for every group and layer."""
    flags = ["--enable-unsafe-swiftshader"] if renderer == "webgl" else []
    dom = _load(scene_html, tmp_path, "" if renderer == "webgl" else "#renderer=canvas", flags)
    b = dom.body
    assert b["data-status"] == "ready"
    if renderer == "webgl":
        if b["data-webgl"] == "unavailable":
            pytest.skip("this Chromium has no WebGL at all (the canvas fallback is tested separately)")
        assert b["data-webgl"] == "ok" and b["data-renderer"] == "webgl"
    else:
        assert b["data-renderer"] == "canvas2d" and b["data-webgl"] == "off"
    assert dom.find("canvas", id="view")
    data = _payload(scene_html)
    want = _counts(data)
    assert int(b["data-layers"]) == len(data["layers"])
    assert int(b["data-drawn-triangles"]) == want["mesh"] > 0
    assert int(b["data-drawn-points"]) == want["points"] > 0
    assert int(b["data-drawn-lines"]) == want["lines"] > 0
    assert float(b["data-painted"]) > 0.05  # pixels other than the background
    toggles = {a["data-group-toggle"] for a in dom.find("input") if "data-group-toggle" in a}
    assert {"meshes", "cloud", "grasps"} <= toggles
    assert {a["data-layer"] for a in dom.find("input") if "data-layer" in a} == {L["id"] for L in data["layers"]}


@pytest.mark.browser
def test_scene_page_layer_toggles(scene_html, tmp_path):
    """Hiding groups from the URL removes their triangles and lines from the drawing and keeps the cloud."""
    dom = _load(scene_html, tmp_path, "#renderer=canvas&hide=meshes,grasps")
    b = dom.body
    assert b["data-status"] == "ready"
    want = _counts(_payload(scene_html), hidden_groups=("meshes", "grasps"))
    assert int(b["data-drawn-triangles"]) == 0
    assert int(b["data-drawn-points"]) == want["points"] > 0
    assert int(b["data-drawn-lines"]) == want["lines"]  # the camera frusta only


_INTERACT = """<script>
setTimeout(function () {
  var c = document.getElementById("view"), cam = window.sixdtgViewer.camera, b = document.body;
  var yaw = cam.yaw, dist = cam.dist, tx = cam.target[0] + cam.target[1] + cam.target[2];
  function mouse(type, x, y, button, on) {
    (on || window).dispatchEvent(new MouseEvent(type, {clientX: x, clientY: y, button: button, bubbles: true}));
  }
  mouse("mousedown", 300, 300, 0, c); mouse("mousemove", 360, 310, 0); mouse("mouseup", 360, 310, 0);
  b.setAttribute("data-orbit", String(cam.yaw !== yaw));
  mouse("mousedown", 300, 300, 2, c); mouse("mousemove", 340, 330, 2); mouse("mouseup", 340, 330, 2);
  b.setAttribute("data-pan", String(cam.target[0] + cam.target[1] + cam.target[2] !== tx));
  c.dispatchEvent(new WheelEvent("wheel", {deltaY: -200, bubbles: true, cancelable: true}));
  b.setAttribute("data-zoom", String(cam.dist < dist));
  document.querySelector("[data-group-toggle=grasps]").click();
  document.querySelector("[data-layer=mesh-table]").click();
  setTimeout(function () { b.setAttribute("data-interacted", "yes"); }, 1000);
}, 50);
</script></body>"""


@pytest.mark.browser
def test_scene_page_mouse_and_checkboxes(scene_html, tmp_path):
    """Mouse orbit, pan and wheel zoom move the camera, and the group and layer checkboxes hide what they name."""
    page = tmp_path / "interact.html"
    page.write_text(scene_html.read_text().replace("</body>", _INTERACT))
    dom = _load(page, tmp_path, "", ["--enable-unsafe-swiftshader"])
    b = dom.body
    assert b["data-interacted"] == "yes" and int(b["data-frames"]) >= 2
    assert b["data-orbit"] == b["data-pan"] == b["data-zoom"] == "true"
    data = _payload(scene_html)
    want = _counts(data, hidden_groups=("grasps",))
    table = [L for L in data["layers"] if L["id"] == "mesh-table"][0]
    assert int(b["data-drawn-lines"]) == want["lines"]  # grasps hidden by their group's checkbox
    assert int(b["data-drawn-triangles"]) == want["mesh"] - table["n_triangles"]


@pytest.mark.browser
def test_triplet_page_with_predictions(small_dataset, tmp_path):
    """A triplet page escapes the method name, draws matched and missed predictions, the ground truth in the world
    frame and the target's task points, and opens looking down obliquely at the target."""
    from sixdtg.benchmark.predictions import write_predictions
    from sixdtg.dataset import open_dataset
    from sixdtg.viz.scene_pages import triplet_page

    ds = open_dataset(small_dataset)
    i = int(np.argmax(ds.table["n_gt"])) if "n_gt" in ds.table else 0
    t = ds[i]
    assert len(t.gt_grasps) >= 3
    far = t.gt_grasps[:3].copy()
    far[:, :3, 3] += 0.3
    pred = write_predictions(
        tmp_path / "p.h5",
        triplet_ids=[t.id],
        transforms=[np.concatenate([t.gt_grasps[:3], far])],
        scores=[np.array([0.9, 0.8, 0.7, 0.6, 0.5, 0.4])],
        dataset_hash=ds.benchmark_hash,
        split=t.split,
        method="unit <test>",
    )
    page = triplet_page(small_dataset, t.id, tmp_path / "t.html", predictions=pred)
    text = page.read_text()
    _no_remote_resources(text)
    assert "unit &lt;test&gt;" in text and "unit <test>" not in text.split('id="sixdtg-data"')[0]
    data = _payload(page)
    by = {L["id"]: L for L in data["layers"]}
    assert by["pred-match"]["n_segments"] == 3 * 4 and by["pred-miss"]["n_segments"] == 3 * 4
    from sixdtg.viz.scene_pages import TRIPLET_GRASPS

    assert by["grasps-gt"]["n_segments"] == 4 * min(len(t.gt_grasps), TRIPLET_GRASPS)
    task_pts = by["cloud-task"]["n_points"]
    on = t.instance_labels == t.instance
    assert task_pts == int((on & ((t.task_mask.astype(int) >> ds.table["task"][i] & 1) == 1)).sum()) > 0
    # ground truth drawn in the world frame: grasp bases coincide with T_world_cam @ gt
    seg = _decode(by["grasps-gt"]["positions"]).reshape(-1, 8, 3)
    base = (t.T_world_cam @ t.gt_grasps[0])[:3, 3]
    assert np.allclose(seg[0, 0], base, atol=1e-4)
    dom = _load(page, tmp_path, "#renderer=canvas")
    b = dom.body
    assert b["data-status"] == "ready" and b["data-renderer"] == "canvas2d"
    want = _counts(data)
    assert int(b["data-drawn-points"]) == want["points"] and int(b["data-drawn-lines"]) == want["lines"] > 0
    # the page opens with the meshes on and the frustum off, looking down obliquely at the target
    assert int(b["data-drawn-triangles"]) > 0
    assert all(L["visible"] for L in data["layers"] if L["group"] == "meshes")
    assert not by["camera"]["visible"]
    eye, target = np.array(data["camera"]["eye"]), np.array(data["camera"]["target"])
    d = eye - target
    assert np.degrees(np.arcsin(d[2] / np.linalg.norm(d))) > 30
    cam_dir = t.T_world_cam[:3, 3] - target
    cos = (d[:2] @ cam_dir[:2]) / np.linalg.norm(d[:2]) / np.linalg.norm(cam_dir[:2])
    assert cos < 0.95, "not turned away from the camera's own line of sight"
    # ground truth and task points never share a colour
    assert by["grasps-gt"]["color"] != by["cloud-task"]["swatch"]
    assert float(b["data-painted"]) > 0.02


def test_page_errors(small_dataset, tmp_path):
    """Pages of an out-of-range scene or triplet, with predictions of another dataset or without the triplet, are
    refused naming why."""
    from sixdtg.benchmark.predictions import write_predictions
    from sixdtg.dataset import open_dataset
    from sixdtg.viz.scene_pages import scene_page, triplet_page

    ds = open_dataset(small_dataset)
    with pytest.raises(InputError, match="scene 99 out of range"):
        scene_page(small_dataset, 99, tmp_path / "x.html")
    with pytest.raises(InputError, match="no triplet"):
        triplet_page(small_dataset, "s000000-v0-o9-cut", tmp_path / "x.html")
    with pytest.raises(InputError, match="out of range"):
        triplet_page(small_dataset, str(len(ds) + 5), tmp_path / "x.html")
    t = ds[0]
    other = write_predictions(
        tmp_path / "o.h5",
        triplet_ids=[t.id],
        transforms=[t.gt_grasps[:1]],
        scores=[[1.0]],
        dataset_hash="0" * 64,
        split=t.split,
        method="m",
    )
    with pytest.raises(InputError, match="E060"):
        triplet_page(small_dataset, t.id, tmp_path / "x.html", predictions=other)
    elsewhere = write_predictions(
        tmp_path / "e.h5",
        triplet_ids=[ds.ids[-1]],
        transforms=[t.gt_grasps[:1]],
        scores=[[1.0]],
        dataset_hash=ds.benchmark_hash,
        split=t.split,
        method="m",
    )
    if ds.ids[-1] != t.id:
        with pytest.raises(InputError, match="triplet_ids"):
            triplet_page(small_dataset, t.id, tmp_path / "x.html", predictions=elsewhere)


def test_decimate_and_markers():
    """Decimation keeps the shape within its triangle budget (or every triangle when under it), and grasp segments
    reach the fingertips at the width, or the full opening without one."""
    import trimesh

    from sixdtg import gripper
    from sixdtg.viz.scene_pages import decimate, grasp_segments

    m = trimesh.creation.icosphere(subdivisions=5)
    v, f = decimate(m.vertices, m.faces, 2000)
    assert 300 < len(f) <= 2000 and f.max() < len(v)
    assert np.abs(np.linalg.norm(v, axis=1) - 1).max() < 0.1  # still the sphere
    v2, f2 = decimate(m.vertices, m.faces, 10**6)
    assert len(f2) == len(m.faces)
    s = grasp_segments(np.eye(4)[None], [0.06])
    assert s.shape == (4, 2, 3)
    tips = s[2:, 1]
    assert np.allclose(sorted(tips[:, 0]), [-0.03, 0.03]) and np.allclose(tips[:, 2], gripper.FINGERTIP_Z)
    assert np.allclose(grasp_segments(np.eye(4)[None], [np.nan])[2, 1, 0], gripper.MAX_WIDTH / 2)


@pytest.mark.browser
def test_render_html_escapes_payload(tmp_path):
    """Script in titles, notes and layer names is escaped: the page keeps its own three scripts and renders."""
    from sixdtg.viz.scene_pages import points_layer, write_page

    evil = "</script><script>document.body.dataset.errors='pwned'</script>"
    data = {
        "title": evil,
        "subtitle": "<b>x</b>",
        "info": [("k", evil)],
        "notes": [evil],
        "layers": [points_layer("p", "cloud", evil, np.random.default_rng(0).random((50, 3)), (10, 20, 30))],
    }
    page = write_page(data, tmp_path / "e.html")
    text = page.read_text()
    assert text.count("<script") == 3 and text.count("</script>") == 3
    dom = _load(page, tmp_path, "#renderer=canvas")
    assert dom.body["data-status"] == "ready" and int(dom.body["data-drawn-points"]) == 50


# --- leaderboard page ----------------------------------------------------------------------------


def _entry(method, h, scorer="1.0", kind="submitted", verification="self-reported", split="test", **metrics):
    e = {
        "format": "sixdtg-leaderboard-entry",
        "format_version": 1,
        "method": method,
        "paper": "a paper",
        "code": "https://example.org/code",
        "dataset": {"name": "small", "hash": h},
        "scorer_version": scorer,
        "split": split,
        "metrics": {
            k.replace("_at_", "@"): ({"mean": v} if not isinstance(v, dict) else v) for k, v in metrics.items()
        },
        "kind": kind,
        "verification": verification,
        "command": f"sixdtg baseline {method} --dataset d",
    }
    return e


@pytest.fixture()
def made_entries(tmp_path):
    d = tmp_path / "entries"
    d.mkdir()
    ha, hb = "a" * 64, "b" * 64
    es = [
        _entry(
            "alpha",
            ha,
            kind="reproduced",
            verification="verified",
            success_rate_at_1=0.2,
            success_rate_at_all=0.5,
            coverage_at_all={"mean": 0.10, "std": 0.01},
            precision=0.3,
        ),
        _entry(
            'beta <script>alert(1)</script> "q"',
            ha,
            success_rate_at_1=0.4,
            success_rate_at_all=0.3,
            coverage_at_all=0.30,
        ),
        _entry("gamma", ha, success_rate_at_1=0.1, coverage_at_all=0.20),
        _entry("delta", hb, success_rate_at_all=0.9),
        _entry("ref", None, scorer="paper", kind="reference", precision=0.25),
    ]
    es[0]["breakdowns"] = {
        "task": {
            "cut": {"success_rate@all": 0.6, "coverage@all": 0.1},
            "pour": {"success_rate@all": 0.4, "coverage@all": 0.05},
        }
    }
    es[1]["per_task"] = {"cut": {"success_rate@all": {"mean": 0.2}}}
    for i, e in enumerate(es):
        (d / f"e{i}.json").write_text(json.dumps(e))
    return d, es


def test_the_committed_leaderboard_pages_are_what_the_entries_make(tmp_path):
    """benchmark/leaderboard.md and benchmark/leaderboard.html are regenerated from benchmark/entries: an
    entry added or changed without its pages fails here (both are deterministic: no time, no machine)."""
    from click.testing import CliRunner

    from sixdtg.cli import main

    r = CliRunner().invoke(main, ["leaderboard", "--entries", str(ENTRIES), "--write", str(tmp_path / "lb.md")])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["leaderboard", "html", "--entries", str(ENTRIES), "--out", str(tmp_path / "lb.html")])
    assert r.exit_code == 0, r.output
    for name in ("leaderboard.md", "leaderboard.html"):
        assert (tmp_path / f"lb{Path(name).suffix}").read_text() == (REPO / "benchmark" / name).read_text(), (
            f"benchmark/{name} is not what benchmark/entries make: regenerate it (docs/benchmark.md)"
        )


@pytest.mark.browser
def test_leaderboard_page_reference_entries(tmp_path):
    """The leaderboard page of the committed entries shows one table per group, two-stage first, no ground-truth
    method in a one-stage table, human metric names, sorting from the URL and folded details."""
    from sixdtg.benchmark.leaderboard import load_entries
    from sixdtg.viz.leaderboard_page import leaderboard_page

    entries = load_entries(ENTRIES)
    page = leaderboard_page(ENTRIES, tmp_path / "lb.html")
    _no_remote_resources(page.read_text())
    dom = _load(page, tmp_path, "#sort=coverage@all")
    assert dom.body["data-status"] == "ready"
    groups = {(e["track"], e["dataset"]["hash"], e["scorer_version"], e["split"]) for e in entries}
    assert len(dom.tables) == len(groups) == int(dom.body["data-groups"])
    assert sum(len(t["rows"]) for t in dom.tables) == len(entries)
    # two tracks as separate parts, two-stage first (the paper's Table 3); no one-stage table lists a
    # method handed the ground-truth stable grasps
    tracks = [a["data-track"] for a in dom.find("section", **{"class": "track"})]
    assert tracks == ["two-stage", "one-stage"]
    sections = dom.find("section", **{"class": "group"})
    assert [s["data-track"] for s in sections] == sorted(
        (s["data-track"] for s in sections), key=["two-stage", "one-stage"].index
    )
    gt_methods = {e["method"] for e in entries if e["uses_gt_grasps"]}
    assert gt_methods and {"Random (two-stage, ground-truth stable grasps)"} <= gt_methods
    for sec, table in zip(sections, dom.tables):
        assert (set(table["rows"]) <= gt_methods) == (sec["data-track"] == "two-stage"), table["rows"]
    # the paper's one-stage reference entries form the last group
    cov = {
        e["method"]: e["metrics"].get("coverage@all", {}).get("mean")
        for e in entries
        if e["dataset"]["hash"] is None and e["track"] == "one-stage"
    }
    with_cov = sorted((m for m in cov if cov[m] is not None), key=lambda m: -cov[m])
    rows = dom.tables[-1]["rows"]
    assert rows[: len(with_cov)] == with_cov and set(rows[len(with_cov) :]) == {m for m in cov if cov[m] is None}
    assert dom.tables[-1]["attrs"]["data-sort"] == "coverage@all"
    assert any(a.get("class") == "badge kind-reference" for _, a in dom.tags)
    # one naming scheme: every header is its metric's human name (raw keys only in the tooltip), and a
    # chart title names its metric once
    from sixdtg.benchmark.leaderboard import metric_label

    text = page.read_text()
    for key, label in re.findall(r'<th data-key="([^"]+)" data-type="num" title="[^"]*" tabindex="0">([^<]*)<', text):
        assert label == metric_label(key) and "_" not in label, (key, label)
    titles = re.findall(r'class="chart-title">([^<]*)<', text)
    assert titles and not any("(" + t.split(" per task")[0] in t for t in titles if "per task" in t), titles
    assert not any(re.search(r"[a-z]_[a-z]", t) for t in titles), titles
    # the method cell is wide; an entry's paper, seeds and hardware fold into one closed details row
    assert "td.method { min-width: 280px" in text
    cells = re.findall(r'<td class="method"[^>]*>(.*?)</td>', text, flags=re.S)
    assert len(cells) == len(entries)
    for c in cells:
        assert c.count("<details") <= 1 and '<div class="small">' not in c
    assert any("<b>paper</b>" in c for c in cells) and any("<b>hardware</b>" in c for c in cells)


@pytest.mark.browser
def test_leaderboard_page_groups_sort_escape(made_entries, tmp_path):
    """The leaderboard page groups entries by dataset, escapes method names, sorts from the URL (best SR@1 first by
    default), badges kinds and draws the per-task charts an entry has."""
    from sixdtg.viz.leaderboard_page import leaderboard_page

    d, es = made_entries
    page = leaderboard_page(d, tmp_path / "lb.html")
    text = page.read_text()
    _no_remote_resources(text)
    assert "<script>alert(1)</script>" not in text and "&lt;script&gt;alert(1)&lt;/script&gt;" in text
    assert text.count("<script") == 2  # the error hook and the sorter, nothing from the entries
    dom = _load(page, tmp_path, "#sort=success_rate@1&dir=asc")
    b = dom.body
    assert b["data-status"] == "ready" and int(b["data-groups"]) == 3 and int(b["data-entries"]) == 5
    sections = dom.find("section", **{"class": "group"})
    assert [s["data-hash"] for s in sections] == ["a" * 64, "b" * 64, "null"]
    assert {s["data-track"] for s in sections} == {"one-stage"}  # version 1 entries, migrated on reading
    assert [int(s["data-entries"]) for s in sections] == [3, 1, 1]
    assert [len(t["rows"]) for t in dom.tables] == [3, 1, 1]
    assert dom.tables[0]["rows"] == ["gamma", "alpha", es[1]["method"]]  # ascending SR@1
    assert dom.tables[0]["attrs"]["data-dir"] == "asc"
    classes = [a.get("class", "") for _, a in dom.tags]
    for c in (
        "badge kind-reproduced",
        "badge kind-submitted",
        "badge kind-reference",
        "badge ver-verified",
        "badge ver-self-reported",
    ):
        assert c in classes
    charts = {a["data-chart"] for a in dom.find("svg") if "data-chart" in a}
    assert {"0-overall", "0-task-success_rate@all", "0-task-coverage@all", "1-overall", "2-overall"} <= charts
    assert not any(c.startswith("1-task") for c in charts)
    bars = [a for t, a in dom.tags if t == "rect" and a.get("class") == "bar"]
    assert len(bars) > 0
    # default order without a hash: the one-stage headline, best success_rate@1 first
    dom2 = _load(page, tmp_path)
    assert dom2.tables[0]["rows"] == [es[1]["method"], "alpha", "gamma"]


def test_leaderboard_page_bad_entries(tmp_path):
    """The leaderboard page refuses an entry with an impossible metric and an entries folder that does not exist."""
    from sixdtg.viz.leaderboard_page import leaderboard_page

    bad = _entry("x", "a" * 64)
    bad["metrics"] = {"success_rate@1": {"mean": 7}}
    with pytest.raises(InputError, match="metrics.success_rate@1.mean"):
        leaderboard_page([bad], tmp_path / "x.html")
    with pytest.raises(InputError, match="not a folder"):
        leaderboard_page(tmp_path / "missing", tmp_path / "x.html")


def test_click_commands(small_dataset, tmp_path):
    """`show scene-html`, `show triplet-html` and `leaderboard html` write their pages, and an out-of-range scene is
    an input error."""
    from click.testing import CliRunner

    from sixdtg.cli.pages import html_scene, html_triplet, leaderboard_html

    r = CliRunner()
    res = r.invoke(html_scene, [str(small_dataset), "2", "--out", str(tmp_path / "s.html"), "--max-grasps", "10"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "s.html").is_file() and "page written" in res.output
    res = r.invoke(html_triplet, [str(small_dataset), "0", "--out", str(tmp_path / "t.html")])
    assert res.exit_code == 0, res.output
    res = r.invoke(leaderboard_html, ["--out", str(tmp_path / "l.html"), "--entries", str(ENTRIES)])
    assert res.exit_code == 0 and (tmp_path / "l.html").is_file()
    res = r.invoke(html_scene, [str(small_dataset), "1000", "--out", str(tmp_path / "s.html")])
    assert isinstance(res.exception, InputError) and "out of range" in str(res.exception)


@pytest.mark.browser
def test_leaderboard_page_flags_many_grasps_and_keeps_brackets_below(tmp_path):
    """The leaderboard page flags entries of over 100 grasps per triplet, and sorting moves the methods only, the
    bracket rows staying below."""
    from sixdtg.benchmark.leaderboard import migrate_entry
    from sixdtg.viz.leaderboard_page import leaderboard_page

    h = "c" * 64
    es = [
        migrate_entry(_entry(m, h, success_rate_at_1=v, success_rate_at_all=0.9))
        for m, v in (
            ("many", 0.5),
            ("few", 0.1),
            ("bracket: ground truth (upper bound)", 1.0),
            ("bracket: uniform random poses (floor)", 0.0),
        )
    ]
    es[0]["grasps_per_triplet"] = {"mean": 1000.0, "max": 1000}
    es[1]["grasps_per_triplet"] = {"mean": 100.0, "max": 100}
    for e in es[2:]:
        e["kind"] = "bracket"
    es.append(migrate_entry(_entry("two-stage thing", h, task_precision_is_not_parsed=0.2)))
    es[-1].update(track="two-stage", uses_gt_grasps=True, metrics={"task_precision": {"mean": 0.2}})
    page = leaderboard_page(es, tmp_path / "lb.html")
    text = page.read_text()
    assert "(1000 grasps, over 100)" in text and "(100 grasps)</span>" in text
    dom = _load(page, tmp_path, "#sort=success_rate@1&dir=asc")
    one = [t for t, s in zip(dom.tables, dom.find("section", **{"class": "group"})) if s["data-track"] == "one-stage"]
    assert len(one) == 1 and len(dom.tables) == 2
    # sorting moves the methods only: the bracketing rows stay below, in their own body
    assert one[0]["rows"] == [
        "few",
        "many",
        "bracket: ground truth (upper bound)",
        "bracket: uniform random poses (floor)",
    ]
    assert len([a for t, a in dom.tags if t == "tbody" and a.get("class") == "brackets"]) == 1


def test_pages_carry_no_local_path_and_say_what_they_show(small_dataset):
    """The payload names the dataset by its folder and benchmark hash, never by its absolute path; the
    legend reads "<task> grasps" (not "grasp for grasp") and the subtitle names the benchmark."""
    from sixdtg.dataset import open_dataset
    from sixdtg.viz.scene_pages import scene_data, triplet_data

    ds = open_dataset(small_dataset)
    for data in (scene_data(ds, 0), triplet_data(ds, ds.ids[0])):
        text = json.dumps({k: data[k] for k in ("title", "subtitle", "info", "notes") if k in data})
        assert str(ds.path.resolve()) not in text and str(ds.path) not in text, text[:300]
    sd = scene_data(ds, 0)
    assert sd["subtitle"].startswith(f"benchmark {ds.benchmark_hash[:12]}, split ")
    assert not any("grasp for" in item["label"] for item in sd.get("legend", []))


@pytest.mark.browser
def test_leaderboard_html_shows_ones_own_result_and_no_split_column(small_dataset, made_entries, tmp_path):
    """`leaderboard html --result` shows one's own result in its dataset's group, marked local, with no split column."""
    import numpy as np
    from click.testing import CliRunner

    import sixdtg
    from sixdtg.benchmark.scorer import write_result
    from sixdtg.cli import main

    ev = sixdtg.Evaluator(small_dataset, "test")
    res = ev.eval({tid: (np.zeros((0, 4, 4)), np.zeros(0)) for tid in ev.triplet_ids}, method="my method")
    write_result(res, tmp_path / "res.json")
    d, _ = made_entries
    out = tmp_path / "lb.html"
    r = CliRunner().invoke(
        main, ["leaderboard", "html", "--entries", str(d), "--result", str(tmp_path / "res.json"), "--out", str(out)]
    )
    assert r.exit_code == 0, r.output
    dom = _load(out, tmp_path)
    sections = dom.find("section", **{"class": "group"})
    mine = [s for s in sections if s["data-hash"] == res["dataset_hash"]]
    assert len(mine) == 1 and int(mine[0]["data-entries"]) == 1
    assert "my method" in out.read_text() and "badge kind-local" in out.read_text()
    assert not [a for t, a in dom.tags if t == "th" and a.get("data-key") == "split"], "one split per group: no column"
