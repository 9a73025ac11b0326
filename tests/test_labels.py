"""Task labels of object-level grasps (sixdtg.assets.labels): from parts under the contacts, from task sets,
from 3D AffordanceNet point labels, the verification list applied last, and the task points."""

import numpy as np
import pytest
import trimesh

from sixdtg.assets import labels as L
from sixdtg.errors import InputError
from sixdtg.vocab import Verification, affordancenet_map, load_verification, procedural_parts, vocabulary

VOC = vocabulary()


def bit(t):
    return 1 << VOC.task_id(t)


def test_part_face_masks_follow_annotation():
    """Each face gets the task bit its part has in the procedural annotation, and a part without a task is refused."""
    spec = procedural_parts()["knife"]["parts"]
    names = tuple(spec)
    fm = L.part_face_masks("knife", np.arange(len(names)), names)
    assert fm.tolist() == [bit(spec[n]) for n in names]
    with pytest.raises(InputError, match="no task"):
        L.part_face_masks("knife", np.zeros(1, int), ("spoon",))


def test_contact_rule_same_task_precedence_and_misses():
    """A grasp whose pads touch one part gets its task, two parts the task that comes first in the category's
    precedence, one missed pad the other's task, none no task."""
    spec = procedural_parts()["mug"]
    names = tuple(spec["parts"])
    fm = L.part_face_masks("mug", np.arange(len(names)), names)
    f = {n: i for i, n in enumerate(names)}
    cf = np.array(
        [
            [f["handle"], f["handle"]],  # same part
            [f["inner"], f["body"]],  # differ -> precedence
            [f["rim"], -1],  # one pad missed
            [-1, -1],  # none
        ]
    )
    out = L.label_from_contact_faces("mug", fm, cf)
    first = [t for t in spec["precedence"] if t in (spec["parts"]["inner"], spec["parts"]["body"])][0]
    assert out.tolist() == [bit(spec["parts"]["handle"]), bit(first), bit(spec["parts"]["rim"]), 0]


def test_label_from_sets():
    """Task sets of grasp indices become per-grasp task bits, a grasp in two sets getting both."""
    m = L.label_from_sets(5, {"cut": np.array([0, 2]), "handover": np.array([2, 4])})
    assert m.tolist() == [bit("cut"), 0, bit("cut") | bit("handover"), 0, bit("handover")]


def _npz(tmp_path, **arrays):
    p = tmp_path / "a.npz"
    np.savez(p, **arrays)
    return p


def test_affordance_npz_maps_to_tasks(tmp_path):
    """3D AffordanceNet labels above the threshold map to the category's tasks (a knife's grasp affordance to cut),
    and grasps take the task of the nearest point."""
    names = affordancenet_map()["affordances"]
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    lab = np.zeros((3, 18))
    lab[0, names.index("grasp")] = 0.9  # knife handle -> cut
    lab[1, names.index("cut")] = 0.6  # knife blade -> handover
    lab[2, names.index("cut")] = 0.2  # below threshold
    p = _npz(tmp_path, points=pts, labels=lab, names=np.array(names))
    P, M = L.load_affordance_npz(p, "knife")
    assert M.tolist() == [bit("cut"), bit("handover"), 0]
    g = L.label_from_points(np.array([[0.1, 0, 0], [0.9, 0.1, 0]]), P, M)
    assert g.tolist() == [bit("cut"), bit("handover")]


@pytest.mark.parametrize(
    "arrays,match",
    [
        (dict(points=np.zeros((3, 3))), "missing array 'labels'"),
        (dict(points=np.zeros((3, 2)), labels=np.zeros((3, 18))), r"points has shape \(3, 2\)"),
        (dict(points=np.zeros((3, 3)), labels=np.zeros((3, 17))), r"labels has shape \(3, 17\)"),
        (dict(points=np.full((3, 3), np.nan), labels=np.zeros((3, 18))), "NaN"),
        (dict(points=np.zeros((3, 3)), labels=np.zeros((3, 18)), names=np.array(["x"] * 18)), "names"),
    ],
)
def test_affordance_npz_errors_name_file_and_field(tmp_path, arrays, match):
    """An affordance npz with a missing array, a wrong shape, NaN points or wrong names is refused naming the file
    and the field."""
    p = _npz(tmp_path, **arrays)
    with pytest.raises(InputError, match=match) as e:
        L.load_affordance_npz(p, "knife")
    assert "a.npz" in str(e.value)


def test_affordance_npz_refuses_pickles(tmp_path):
    """An affordance npz holding pickled objects is refused, not unpickled."""
    p = tmp_path / "a.npz"
    np.savez(p, points=np.array([object()], dtype=object), labels=np.zeros((1, 18)))
    with pytest.raises(InputError, match="a.npz"):
        L.load_affordance_npz(p, "knife")


def test_verification_applied_last(tmp_path):
    """Verification rows of an asset set or clear single task bits of single grasps after labelling, and a grasp
    index out of range is refused."""
    rows = [
        Verification("a", 1, "cut", False),
        Verification("a", 0, "handover", True),
        Verification("b", 0, "cut", False),
    ]
    m, n = L.apply_verification("a", np.array([bit("cut"), bit("cut")], np.uint8), rows)
    assert n == 2 and m.tolist() == [bit("cut") | bit("handover"), 0]
    with pytest.raises(InputError, match="out of range"):
        L.apply_verification("a", np.zeros(1, np.uint8), [Verification("a", 3, "cut", True)])


def test_verification_file_parsing(tmp_path):
    """The verification CSV parses with comments, refuses an unknown decision or task naming the row, and the shipped
    list parses."""
    p = tmp_path / "v.csv"
    p.write_text("# comment\nasset_id,grasp_index,task,decision,note\nx,3,cut,reject,bad\n")
    assert load_verification(p) == [Verification("x", 3, "cut", False, "bad")]
    p.write_text("asset_id,grasp_index,task,decision,note\nx,3,cut,maybe,\n")
    with pytest.raises(InputError, match="row 2: decision"):
        load_verification(p)
    p.write_text("asset_id,grasp_index,task,decision,note\nx,3,slice,accept,\n")
    with pytest.raises(InputError, match="unknown task 'slice'"):
        load_verification(p)
    assert load_verification() is not None  # the shipped list parses


def test_task_points_region_and_contact_radius():
    """Task points carry the task of the faces they lie on, plus the task of grasps whose contact is within the
    contact radius."""
    box = trimesh.creation.box(extents=[0.2, 0.04, 0.04])
    face_masks = np.where(box.triangles_center[:, 0] > 0, bit("cut"), 0).astype(np.uint8)
    contacts = np.array([[[-0.1, 0, 0], [np.nan] * 3]])
    cfg = L.LabelConfig(n_task_points=3000, contact_radius=0.01)
    pts, nrm, m = L.task_points(
        box,
        np.random.default_rng(0),
        cfg,
        grasp_masks=np.array([bit("handover")], np.uint8),
        contacts=contacts,
        face_masks=face_masks,
    )
    assert pts.shape == (3000, 3) and nrm.shape == (3000, 3) and m.dtype == np.uint8
    ctr = box.triangles_center[box.nearest.on_surface(pts)[2]]
    assert ((m & bit("cut")) != 0).tolist() == (ctr[:, 0] > 0).tolist()
    near = np.linalg.norm(pts - [-0.1, 0, 0], axis=1) <= 0.01
    assert near.any()
    assert ((m & bit("handover")) != 0).tolist() == near.tolist()
