"""Hostile asset folders: every bad ACRONYM-layout folder is one ``Error:`` line that names the file and
what was expected, never a traceback, and the folder and its neighbours are left as they were. One valid
folder builds, so the corpus cannot pass by refusing everything."""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np
import pytest
import trimesh
from click.testing import CliRunner
from helpers.tree import snapshot

from sixdtg.assets.acronym_writer import write_acronym_file
from sixdtg.assets.meshes import ScaleError, check_scaled_extent
from sixdtg.cli import main

NAME = "Mug_box_1.0.h5"
MESH = "meshes/Mug/box.obj"


def _grasps(n=6):
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 2, 3] = np.linspace(-0.1, -0.05, n)
    return T, np.ones(n, np.int64)


def _folder(tmp_path: Path) -> Path:
    """A valid ACRONYM-layout folder: one 8 cm box filed as a mug, six grasps, and a file outside it."""
    root = tmp_path / "src"
    (root / "meshes" / "Mug").mkdir(parents=True)
    trimesh.creation.box(extents=(0.08, 0.08, 0.1)).export(root / MESH)
    T, ok = _grasps()
    write_acronym_file(root / "grasps" / NAME, mesh_file=MESH, scale=1.0, transforms=T, success=ok)
    outside = tmp_path / "outside"
    outside.mkdir()
    trimesh.creation.box(extents=(0.08, 0.08, 0.1)).export(outside / "secret.obj")
    (outside / "notes.txt").write_text("not the toolkit's\n")
    return root


def _rename(root, new):
    (root / "grasps" / NAME).rename(root / "grasps" / new)


def _set(root, key, value):
    with h5py.File(root / "grasps" / NAME, "r+") as f:
        del f[key]
        if value is not None:
            f[key] = value


def _mesh_bytes(root, data: bytes, rel=MESH):
    p = root / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(data)
    if rel != MESH:
        _set(root, "object/file", rel)


def _mm_mesh(root):
    trimesh.creation.box(extents=(80.0, 80.0, 100.0)).export(root / MESH)


def _random(n=4096, seed=0):
    return np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8).tobytes()


def _link_mesh_outside(root):
    (root / MESH).unlink()
    os.symlink(root.parent / "outside" / "secret.obj", root / MESH)


def _link_mesh_folder_outside(root):
    (root / MESH).unlink()
    (root / "meshes" / "Mug").rmdir()
    os.symlink(root.parent / "outside", root / "meshes" / "Mug")
    _set(root, "object/file", "meshes/Mug/secret.obj")


def _external_link(root):
    other = root.parent / "outside" / "other.h5"
    with h5py.File(other, "w") as g:
        g["t"] = _grasps()[0]
    with h5py.File(root / "grasps" / NAME, "r+") as f:
        del f["grasps/transforms"]
        f["grasps/transforms"] = h5py.ExternalLink(str(other), "/t")


def _fifo(root):
    (root / "grasps" / NAME).unlink()
    os.mkfifo(root / "grasps" / NAME)


def _transforms(root, T):
    _set(root, "grasps/transforms", T)


def _soft_link(root):
    with h5py.File(root / "grasps" / NAME, "r+") as f:
        f["grasps/transforms_adjust"] = h5py.SoftLink("/grasps/transforms")


def _unregistered_filter(root, key="grasps/transforms", code=32015):
    with h5py.File(root / "grasps" / NAME, "r+") as f:
        data = f[key][()]
        del f[key]
        dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
        dcpl.set_chunk(data.shape)
        dcpl.set_filter(code, h5py.h5z.FLAG_OPTIONAL)  # HDF5 writes the data unfiltered; the reader must refuse
        dsid = h5py.h5d.create(
            f.id, key.encode(), h5py.h5t.py_create(data.dtype), h5py.h5s.create_simple(data.shape), dcpl=dcpl
        )
        dsid.write(h5py.h5s.ALL, h5py.h5s.ALL, np.ascontiguousarray(data))


def _corrupt_chunk(root, key="grasps/transforms"):
    path = root / "grasps" / NAME
    with h5py.File(path, "r+") as f:
        data = f[key][()]
        del f[key]
        f.create_dataset(key, data=data, chunks=data.shape, compression="gzip")
    with h5py.File(path, "r") as f:
        info = f[key].id.get_chunk_info(0)
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset + 2)
        fh.write(b"\x00garbage\xff" * max(1, info.size // 10 - 1))


# name -> (mutation, words the one error line must hold)
CASES = {
    "scale_zero": (lambda r: _rename(r, "Mug_box_0.h5"), ["Mug_box_0.h5", "scale '0'", "positive finite"]),
    "scale_negative": (lambda r: _rename(r, "Mug_box_-0.5.h5"), ["Mug_box_-0.5.h5", "positive finite"]),
    "scale_nan": (lambda r: _rename(r, "Mug_box_nan.h5"), ["Mug_box_nan.h5", "'nan'", "positive finite"]),
    "scale_inf": (lambda r: _rename(r, "Mug_box_inf.h5"), ["Mug_box_inf.h5", "positive finite"]),
    "scale_word": (lambda r: _rename(r, "Mug_box_big.h5"), ["Mug_box_big.h5", "'big' is not a number"]),
    "scale_1e300": (lambda r: _rename(r, "Mug_box_1e300.h5"), ["Mug_box_1e300.h5", "scale 1e+300", "m across"]),
    "scale_1e-300": (lambda r: _rename(r, "Mug_box_1e-300.h5"), ["Mug_box_1e-300.h5", "scale 1e-300", "m across"]),
    "scale_overflows": (lambda r: _mm_mesh(r) or _rename(r, "Mug_box_1e307.h5"), ["Mug_box_1e307.h5", "non-finite"]),
    "scale_a_building": (lambda r: _rename(r, "Mug_box_1000.h5"), ["Mug_box_1000.h5", "100 m across"]),
    "mesh_random_bytes_obj": (lambda r: _mesh_bytes(r, _random()), ["cannot parse mesh", "box.obj"]),
    "mesh_random_bytes_ply": (
        lambda r: _mesh_bytes(r, _random(), "meshes/Mug/box.ply"),
        ["cannot parse mesh", "box.ply"],
    ),
    "mesh_random_bytes_stl": (
        lambda r: _mesh_bytes(r, _random(1000), "meshes/Mug/box.stl"),
        ["cannot parse mesh", "box.stl"],
    ),
    "mesh_empty_file": (lambda r: _mesh_bytes(r, b""), ["cannot parse mesh", "box.obj"]),
    "mesh_vertices_only": (
        lambda r: _mesh_bytes(r, b"v 0 0 0\nv 1 0 0\nv 0 1 0\n"),
        ["cannot parse mesh", "box.obj", "no triangles"],
    ),
    "mesh_nan_vertices": (
        lambda r: _mesh_bytes(r, b"v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
        ["cannot parse mesh", "box.obj"],
    ),
    "mesh_unknown_format": (
        lambda r: _mesh_bytes(r, b"solid\n", "meshes/Mug/box.xyz9"),
        ["cannot parse mesh", "box.xyz9"],
    ),
    "mesh_linked_outside": (_link_mesh_outside, [NAME, "resolves outside the mesh root"]),
    "mesh_folder_linked_outside": (_link_mesh_folder_outside, [NAME, "resolves outside the mesh root"]),
    "mesh_path_absolute": (
        lambda r: _set(r, "object/file", str(r.parent / "outside" / "secret.obj")),
        [NAME, "absolute path"],
    ),
    "mesh_path_dotdot": (
        lambda r: _set(r, "object/file", "../outside/secret.obj"),
        [NAME, "resolves outside the mesh root"],
    ),
    "mesh_path_empty": (lambda r: _set(r, "object/file", ""), [NAME, "/object/file is empty"]),
    "mesh_missing": (lambda r: (r / MESH).unlink(), [NAME, "mesh not found"]),
    "mesh_is_a_folder": (lambda r: _set(r, "object/file", "meshes/Mug"), [NAME, "not a regular file"]),
    "grasp_file_random_bytes": (lambda r: (r / "grasps" / NAME).write_bytes(_random()), [NAME, "not an HDF5 file"]),
    "grasp_file_is_a_fifo": (_fifo, [NAME, "is a FIFO, expected a regular file"]),
    "grasp_file_without_transforms": (lambda r: _set(r, "grasps/transforms", None), [NAME, "/grasps/transforms"]),
    "grasp_transforms_nan": (lambda r: _transforms(r, np.full((6, 4, 4), np.nan)), [NAME, "non-finite"]),
    "grasp_transforms_shape": (lambda r: _transforms(r, np.zeros((6, 3, 3))), [NAME, "(N, 4, 4)"]),
    "grasp_transforms_external_link": (_external_link, [NAME, "external link"]),
    "grasp_transforms_soft_link": (_soft_link, [NAME, "/grasps/transforms_adjust is a soft link"]),
    "grasp_transforms_unregistered_filter": (_unregistered_filter, [NAME, "/grasps/transforms uses filter 32015"]),
    "grasp_transforms_corrupt_chunk": (_corrupt_chunk, [NAME, "/grasps/transforms cannot be decoded"]),
    "gripper_type_other": (lambda r: _set(r, "gripper/type", "robotiq"), [NAME, "panda"]),
    "split_file_not_json": (
        lambda r: (r / "splits").mkdir() or (r / "splits" / "Mug.json").write_text("{"),
        ["Mug.json", "cannot read split file"],
    ),
}


def _build(root, out):
    return CliRunner().invoke(
        main, ["assets", "build", "--source", "acronym", str(root), "--out", str(out), "--no-progress"]
    )


def test_the_valid_folder_builds(tmp_path):
    """The unedited folder builds its one object, so the hostile cases are refused for their edit."""
    root = _folder(tmp_path)
    r = _build(root, tmp_path / "lib")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "lib" / "objects" / "Mug_box_1.0.h5").is_file()


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_asset_folder_is_one_error_line_naming_the_file(tmp_path, name):
    """Each hostile edit of the folder makes `assets build` exit 2 with one `Error:` line holding the expected words,
    no traceback, nothing changed outside the output and no object written."""
    mutate, words = CASES[name]
    root = _folder(tmp_path)
    mutate(root)
    before = snapshot(tmp_path)
    out = tmp_path / "lib"
    r = _build(root, out)
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output and r.exception is None or isinstance(r.exception, SystemExit), r.output
    lines = [x for x in r.output.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error: "), r.output
    for w in words:
        assert w in lines[0], f"{w!r} not in {lines[0]!r}"
    after = snapshot(tmp_path)
    for k in set(before) | set(after):
        if k == "lib" or k.startswith("lib" + os.sep):
            continue
        assert before.get(k) == after.get(k), f"{k} changed outside the output folder"
    assert not any(k.startswith("lib" + os.sep + "objects" + os.sep) for k in after), "an object was written"


def test_at_least_twenty_hostile_asset_folders():
    """The corpus keeps at least twenty hostile folders."""
    assert len(CASES) >= 20


def test_scale_checks_keep_every_real_scale_and_refuse_absurd_ones():
    """The scale check accepts millimetre meshes and AGD's smallest scale and refuses scales that make an object
    absurdly large or small."""
    box = trimesh.creation.box(extents=(80.0, 80.0, 100.0))  # a mesh in millimetres
    check_scaled_extent(box, 0.001, "f.h5", "box")
    huge = trimesh.creation.box(extents=(1e8, 1e8, 1e8))  # AGD's smallest scale is 5e-10
    check_scaled_extent(huge, 5e-10, "f.h5", "box")
    for s in (1e-300, 1e300, 1e6, 1e-6):
        with pytest.raises(ScaleError, match="f.h5: scale"):
            check_scaled_extent(box, s, "f.h5", "box")


def test_sample_grasps_refuses_an_unparsable_mesh_and_an_absurd_scale(tmp_path):
    """`assets sample-grasps` refuses an unparsable mesh and an absurd scale with one error, writing nothing."""
    bad = tmp_path / "junk.obj"
    bad.write_bytes(_random())
    r = CliRunner().invoke(
        main, ["assets", "sample-grasps", str(bad), "--category", "mug", "--out", str(tmp_path / "o")]
    )
    assert r.exit_code == 2 and "cannot parse mesh" in r.output and "junk.obj" in r.output, r.output
    good = tmp_path / "box.obj"
    trimesh.creation.box(extents=(0.08, 0.08, 0.1)).export(good)
    r = CliRunner().invoke(
        main,
        ["assets", "sample-grasps", str(good), "--category", "mug", "--scale", "1e-300", "--out", str(tmp_path / "o")],
    )
    assert r.exit_code == 2 and "m across" in r.output, r.output
    assert not (tmp_path / "o").exists()
