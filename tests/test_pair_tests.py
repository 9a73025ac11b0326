"""The compiled pair tests (sixdtg.benchmark.pair_tests) against the numpy path: the same decision for every
pair, on real triplets and on pairs placed at the thresholds, the same scores from `score`, and no fused
multiply-add in the machine code."""

import math
import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sixdtg import gripper
from sixdtg.benchmark import metrics as M
from sixdtg.benchmark import pair_tests, write_predictions
from sixdtg.benchmark.scorer import score
from sixdtg.benchmark.truth import GroundTruth, ground_truth
from sixdtg.dataset import open_dataset

pytestmark = pytest.mark.skipif(not pair_tests.available(), reason="numba is not installed (the 'fast' extra)")


@pytest.fixture(scope="module")
def triplets(small_dataset):
    ds = open_dataset(small_dataset)
    ctx = GroundTruth(ds)
    out = []
    for i in ds.split_indices("test"):
        gt, pts = ground_truth(ctx, int(i))
        out.append((ds.ids[i], gt, pts))
    assert len(out) > 3
    return ds, out


def _perturb(g, dist, deg, rng):
    """Poses at exactly ``dist`` (grasp point) and ``deg`` (rotation) from g, in random directions."""
    n = len(g)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    R = Rotation.from_rotvec(axis * np.deg2rad(deg)).as_matrix() @ g[:, :3, :3]
    move = rng.normal(size=(n, 3))
    move *= dist / np.linalg.norm(move, axis=1, keepdims=True)
    gp = g[:, :3, 3] + gripper.GRIPPER_DEPTH * g[:, :3, 2] + move
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, :3] = R
    out[:, :3, 3] = gp - gripper.GRIPPER_DEPTH * R[:, :, 2]
    return out


def _both(pred, gt, pts):
    """(numpy path, compiled path) of the three pair tests."""
    gp, gg = M.grasp_points(pred), M.grasp_points(gt)
    numpy_ = (M.matched(pred, gt), M.closing_region_hits(pred, pts), M.gt_covered(gg, gp))
    comp = M.pair_tests_compiled(pred, gt, pts, None)
    return numpy_, comp


def _assert_same(a, b):
    for p in M.TOLERANCES:
        np.testing.assert_array_equal(a[0][p], b[0][p])
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[2], b[2])


def test_kernels_decide_every_pair_as_the_numpy_path_on_real_triplets(triplets):
    """On real triplets with near and far predictions, the compiled kernels decide every pair test as the numpy path
    and the dense reference do, with both outcomes seen."""
    _, trip = triplets
    rng = np.random.default_rng(3)
    seen = {"match": 0, "miss": 0, "cover": 0, "uncover": 0}
    for _tid, g, pts in trip:
        g = g[:150]
        pred = np.concatenate(
            [_perturb(g, 0.01, 10.0, rng), _perturb(g, 0.029, 29.0, rng), _perturb(g, 0.06, 50.0, rng)]
        )
        a, b = _both(pred, g, pts)
        _assert_same(a, b)
        for p, (d, ang) in M.TOLERANCES.items():  # and both equal the dense reference
            np.testing.assert_array_equal(b[0][p], M.match_matrix(pred, g, d, ang).any(1))
        np.testing.assert_array_equal(b[1], M.closing_region_hits_dense(pred, pts))
        seen["match"] += int(b[0][""].sum())
        seen["miss"] += int((~b[0][""]).sum())
        seen["cover"] += int(b[1].sum())
        seen["uncover"] += int((~b[1]).sum())
    assert min(seen.values()) > 0, seen


def test_kernels_agree_at_the_thresholds():
    """Pairs a hair either side of every threshold: the distance (both tolerances and GT coverage's
    2 cm), the angle, and each face of the box, a metre from the origin."""
    rng = np.random.default_rng(9)
    g = np.tile(np.eye(4), (40, 1, 1))
    g[:, :3, :3] = Rotation.random(40, random_state=4).as_matrix()
    g[:, :3, 3] = rng.uniform(-1, 1, size=(40, 3))
    preds = []
    for d in (0.03, 0.015, 0.02):
        for off in (-1e-12, 0.0, 1e-12, 1e-9, -1e-9):
            preds.append(_perturb(g, d + off, 5.0, rng))
    for deg in (30.0, 15.0):
        for off in (-1e-9, 0.0, 1e-9):
            preds.append(_perturb(g, 0.001, deg + off, rng))
    pred = np.concatenate(preds)
    a, b = _both(pred, g, np.zeros((1, 3)))
    _assert_same(a, b)
    # the box: points on, just inside and just outside each face, behind a decoy near the centre
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.3, -0.5, 0.2]).as_matrix()
    T[:3, 3] = [0.6, -0.4, 0.9]
    for axis in range(3):
        for face in (0, 1):
            for off in (-3e-9, -1e-12, 0.0, 1e-12, 3e-9, 1e-6):
                q = M.CLOSING_BOX.mean(0).copy()
                q[axis] = M.CLOSING_BOX[face, axis] + M.EPS * (1 if face else -1) + (off if face else -off)
                decoy = M.CLOSING_BOX.mean(0) + [0.0, M.CLOSING_BOX[1, 1] + 1e-3, 0.0]
                pts = exact_world(T, np.stack([decoy, q]))
                want = M.closing_region_hits_dense(T[None], pts)
                np.testing.assert_array_equal(M.pair_tests_compiled(T[None], g[:1], pts, None)[1], want)
                np.testing.assert_array_equal(M.closing_region_hits(T[None], pts), want)


def test_the_choice_of_path(monkeypatch):
    """Small files take the numpy path (importing numba costs more than it saves), big ones the kernels;
    the environment variable forces either, and a wrong value is an error that names it."""
    from sixdtg.errors import ConfigError

    monkeypatch.delenv(pair_tests.ENV, raising=False)
    assert not pair_tests.use_for(pair_tests.MIN_GRASPS - 1) and pair_tests.use_for(pair_tests.MIN_GRASPS)
    monkeypatch.setenv(pair_tests.ENV, "numpy")
    assert not pair_tests.use_for(10**9)
    monkeypatch.setenv(pair_tests.ENV, "Numba")
    assert pair_tests.use_for(1)
    monkeypatch.setenv(pair_tests.ENV, "fast")
    with pytest.raises(ConfigError, match="SIXDTG_KERNELS.*auto, numba or numpy.*'fast'"):
        pair_tests.use_for(1)


def test_numba_is_not_imported_by_the_scorer_until_used():
    """Importing the scorer and the CLI does not import numba."""
    import subprocess
    import sys

    code = "import sys; import sixdtg.benchmark.scorer, sixdtg.cli; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False"


def exact_world(T, q):
    from sixdtg import detmath

    return detmath.transform(T, q)


def test_chunks_hold_every_point_once_within_their_spheres(triplets):
    """The kernels' point chunks hold every task point once, at most CHUNK per chunk, each inside its bounding
    sphere."""
    _, trip = triplets
    pts = trip[0][2]
    sorted_pts, starts, centres, radii = pair_tests.chunked(pts)
    assert starts[0] == 0 and starts[-1] == len(pts) and (np.diff(starts) > 0).all()
    assert (np.diff(starts) <= pair_tests.CHUNK).all()
    np.testing.assert_array_equal(np.sort(sorted_pts.view("f8,f8,f8"), axis=0), np.sort(pts.view("f8,f8,f8"), axis=0))
    for c in range(len(centres)):
        seg = sorted_pts[starts[c] : starts[c + 1]]
        assert (np.linalg.norm(seg - centres[c], axis=1) <= radii[c]).all()


def test_scores_are_identical_with_and_without_the_kernels(tmp_path, triplets, monkeypatch):
    """`score` gives identical results and per-triplet CSV bytes with the numpy path and the compiled kernels."""
    ds, trip = triplets
    rng = np.random.default_rng(1)
    ids, T, S = [], [], []
    for tid, g, _ in trip:
        ids.append(tid)
        t = np.concatenate([_perturb(g[:80], 0.02, 20.0, rng), _perturb(g[:40], 0.05, 40.0, rng)])
        T.append(t)
        S.append(rng.random(len(t)))
    p = write_predictions(
        tmp_path / "p.h5",
        triplet_ids=ids,
        transforms=T,
        scores=S,
        dataset_hash=ds.benchmark_hash,
        split="test",
        method="t",
    )
    monkeypatch.setenv(pair_tests.ENV, "numpy")
    assert not pair_tests.use_for(10**9)
    a = score(p, ds, bootstrap=100, per_triplet_csv=tmp_path / "a.csv")
    monkeypatch.setenv(pair_tests.ENV, "numba")
    assert pair_tests.use_for(1)
    b = score(p, ds, bootstrap=100, per_triplet_csv=tmp_path / "b.csv")
    assert a == b
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    assert 0 < a["metrics"]["precision"]["mean"] < 1 and 0 < a["metrics"]["coverage@all"]["mean"] < 1


def test_kernels_compile_without_fused_multiply_add():
    """A fused multiply-add rounds once where the numpy path rounds twice: it would change decisions
    at the thresholds. numba contracts none without fastmath; this checks the machine code."""
    import numba

    from sixdtg.benchmark import pair_tests_numba

    pair_tests.warm()
    fused = re.compile(r"\bv?f(n)?m(add|sub)[0-9a-z]*\b|\bfml[as]\b", re.I)
    assert fused.search("vfmadd231sd %xmm1, %xmm2, %xmm0")  # the pattern finds one
    for fn in (pair_tests_numba.box_hits, pair_tests_numba.match, pair_tests_numba.covered):
        assert fn.signatures
        # numba cannot show cached machine code: compile the same source with the same options afresh
        fresh = numba.njit(cache=False, **pair_tests_numba.OPTIONS)(fn.py_func)
        for sig in fn.signatures:
            fresh.compile(sig)
            asm = fresh.inspect_asm(sig)
            assert "mul" in asm  # real machine code, not a placeholder
            assert not fused.search(asm), f"{fn.__name__}: {fused.search(asm).group(0)}"
    assert math.isclose(pair_tests.CULL_SLACK, 1e-9)
