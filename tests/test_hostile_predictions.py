"""Hostile submission files: every file is refused with its own error code, quickly, in bounded memory,
without following a link out of the file, without echoing what it holds, and without changing anything
outside it.

Each case starts from a valid submission of the small dataset's test split and edits it (the style of
the corrupt-file corpus in tests/test_predictions_file.py)."""

from __future__ import annotations

import os
import threading
import time
import tracemalloc
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from helpers.tree import snapshot

from sixdtg.benchmark import ValidationError, two_stage_file, write_predictions
from sixdtg.benchmark import two_stage_track as ts
from sixdtg.benchmark.scorer import score, validate
from sixdtg.cli import main

SECRET = "secret-line-that-must-never-be-printed"
TIMINGS: dict = {}


@pytest.fixture(scope="module")
def test_ids(ds):
    """The ids of the small dataset's test triplets (at least two), the triplets of every valid submission here."""
    ids = [ds.ids[i] for i in ds.split_indices("test")]
    assert len(ids) >= 2
    return ids


def _valid(path, ds, ids, **kw):
    args = dict(dataset_hash=ds.benchmark_hash, split="test", method="hostile")
    args.update(kw)
    return write_predictions(
        path, triplet_ids=ids, transforms=[np.eye(4)[None]] * len(ids), scores=[np.ones(1)] * len(ids), **args
    )


def _set(f, name, data, **kw):
    del f[name]
    f.create_dataset(name, data=data, **kw)


def _outside(tmp: Path) -> Path:
    """A file outside the submission whose lines must never appear in an error message."""
    p = tmp / "outside.txt"
    p.write_text("\n".join([SECRET] * 50) + "\n")
    return p


def _other_valid(tmp: Path, ds, ids) -> Path:
    return _valid(tmp / "other.h5", ds, ids)


# --- the edits ----------------------------------------------------------------------------------------


def e_external_link_ids(f, tmp, ds, ids):
    other = _other_valid(tmp, ds, ids)
    del f["triplet_ids"]
    f["triplet_ids"] = h5py.ExternalLink(str(other), "/triplet_ids")


def e_external_link_all(f, tmp, ds, ids):  # every dataset an external link to a valid file
    other = _other_valid(tmp, ds, ids)
    for n in ("triplet_ids", "offsets", "transforms", "scores"):
        del f[n]
        f[n] = h5py.ExternalLink(str(other), f"/{n}")


def e_external_link_dangling(f, tmp, ds, ids):
    del f["scores"]
    f["scores"] = h5py.ExternalLink(str(tmp / "nowhere.h5"), "/scores")


def e_soft_link(f, tmp, ds, ids):
    f["widths"] = h5py.SoftLink("/scores")


def e_soft_link_dangling(f, tmp, ds, ids):
    del f["transforms"]
    f["transforms"] = h5py.SoftLink("/nothing/here")


def e_soft_link_self(f, tmp, ds, ids):
    del f["offsets"]
    f["offsets"] = h5py.SoftLink("/offsets")


def _external(f, tmp, name, dtype, n):
    src = _outside(tmp)
    del f[name]
    f.create_dataset(name, shape=(n,), dtype=dtype, external=[(str(src), 0, h5py.h5f.UNLIMITED)])


def e_external_storage_ids(f, tmp, ds, ids):
    _external(f, tmp, "triplet_ids", f"S{len(SECRET) + 1}", len(ids))


def e_external_storage_scores(f, tmp, ds, ids):
    _external(f, tmp, "scores", "f8", len(ids))


def e_external_storage_offsets(f, tmp, ds, ids):
    _external(f, tmp, "offsets", "i8", len(ids) + 1)


def _virtual(f, name):
    d = f[name]
    layout = h5py.VirtualLayout(shape=d.shape, dtype=d.dtype)
    layout[...] = h5py.VirtualSource(".", name + "_src", shape=d.shape)
    f.create_dataset(name + "_src", data=d[()])
    del f[name]
    f.create_virtual_dataset(name, layout)


def e_virtual_scores(f, tmp, ds, ids):
    _virtual(f, "scores")


def e_virtual_transforms(f, tmp, ds, ids):
    _virtual(f, "transforms")


def e_virtual_ids(f, tmp, ds, ids):
    _virtual(f, "triplet_ids")


def e_virtual_elsewhere(f, tmp, ds, ids):  # a virtual dataset mapping another file
    other = _other_valid(tmp, ds, ids)
    n = len(ids)
    layout = h5py.VirtualLayout(shape=(n,), dtype="f8")
    layout[...] = h5py.VirtualSource(str(other), "scores", shape=(n,))
    del f["scores"]
    f.create_virtual_dataset("scores", layout)


def _unregistered_filter(f, name, code=32015):
    d = f[name]
    data = d[()]
    del f[name]
    space = h5py.h5s.create_simple(data.shape)
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_chunk(data.shape if data.ndim else (1,))
    dcpl.set_filter(code, h5py.h5z.FLAG_OPTIONAL)
    tid = h5py.h5t.py_create(data.dtype)
    dsid = h5py.h5d.create(f.id, name.encode(), tid, space, dcpl=dcpl)
    dsid.write(h5py.h5s.ALL, h5py.h5s.ALL, np.ascontiguousarray(data))


def e_filter_unregistered_scores(f, tmp, ds, ids):
    _unregistered_filter(f, "scores")


def e_filter_unregistered_offsets(f, tmp, ds, ids):
    _unregistered_filter(f, "offsets", 307)


def _unwritten(f, name, shape, dtype, **kw):
    if name in f:
        del f[name]
    f.create_dataset(name, shape=shape, dtype=dtype, **kw)


N_BIG = 2**27  # 2**27 x 4 x 4 float32 = 8 GiB declared; 2**27 float64 scores = 1 GiB


def e_declared_2gib_chunked(f, tmp, ds, ids):
    n = 2**25  # (n, 4, 4) float32 = 2 GiB declared, nothing written
    _unwritten(f, "transforms", (n, 4, 4), "f4", chunks=(4096, 4, 4))
    _unwritten(f, "scores", (n,), "f8", chunks=(65536,))
    f["offsets"][-1] = n


def e_declared_2gib_contiguous(f, tmp, ds, ids):
    n = 2**25
    _unwritten(f, "transforms", (n, 4, 4), "f4")
    _unwritten(f, "scores", (n,), "f8")
    f["offsets"][-1] = n


def e_declared_2gib_gzip(f, tmp, ds, ids):
    n = 2**25
    _unwritten(f, "transforms", (n, 4, 4), "f4", chunks=(4096, 4, 4), compression="gzip")
    _unwritten(f, "scores", (n,), "f8", chunks=(65536,), compression="gzip")


def e_declared_many_ids(f, tmp, ds, ids):
    _unwritten(f, "triplet_ids", (N_BIG,), "S24", chunks=(65536,))
    _unwritten(f, "offsets", (N_BIG + 1,), "i8", chunks=(65536,))


def e_declared_many_widths(f, tmp, ds, ids):
    _unwritten(f, "widths", (N_BIG,), "f8", chunks=(65536,))


def e_zero_rows_bomb(f, tmp, ds, ids):  # zeros that compress 1000x, more rows than the split allows
    n = 2_000_000
    _set(f, "scores", np.zeros(n), chunks=(65536,), compression="gzip", compression_opts=9)


def e_format_array(f, tmp, ds, ids):
    f.attrs["format"] = np.array([b"sixdtg-predictions", b"x"])


def e_version_array(f, tmp, ds, ids):
    f.attrs["format_version"] = np.array([1, 1])


def e_split_array(f, tmp, ds, ids):
    f.attrs["split"] = np.array([b"test", b"train"])


def e_hash_array(f, tmp, ds, ids):
    f.attrs["dataset_hash"] = np.zeros(4)


def e_split_non_utf8(f, tmp, ds, ids):
    f.attrs["split"] = np.bytes_(b"\xff\xfetest")


def e_method_non_utf8(f, tmp, ds, ids):
    f.attrs["method"] = np.bytes_(b"\xc3\x28")


def e_method_vlen_non_utf8(f, tmp, ds, ids):
    f.attrs.create("method", b"\xff\xff\xff", dtype=h5py.string_dtype("utf-8"))


def e_split_int(f, tmp, ds, ids):
    f.attrs["split"] = 3


def e_format_float(f, tmp, ds, ids):
    f.attrs["format"] = 1.5


def e_method_fixed_5k(f, tmp, ds, ids):
    f.attrs["method"] = np.bytes_(SECRET.encode() * 200)


def e_no_split_foreign_ids(f, tmp, ds, ids):
    del f.attrs["split"]
    _set(f, "triplet_ids", np.array([b"s999999-v0-o0-cut"] + list(f["triplet_ids"][1:])))


def e_no_split_no_method(f, tmp, ds, ids):
    del f.attrs["split"], f.attrs["method"]
    _set(f, "triplet_ids", np.array([b"s999998-v1-o2-cut"] + list(f["triplet_ids"][1:])))


def e_id_too_long(f, tmp, ds, ids):
    _set(f, "triplet_ids", np.array([(t.decode() + "-" * 300).encode() for t in f["triplet_ids"][()]]))


def e_more_ids_than_split(f, tmp, ds, ids):
    extra = [f"s{900000 + i:06d}-v0-o0-cut".encode() for i in range(len(ids) + 1)]
    _set(f, "triplet_ids", np.array(list(f["triplet_ids"][()]) + extra))
    _set(f, "offsets", np.concatenate([f["offsets"][()], np.full(len(extra), f["offsets"][-1])]))


def e_many_root_members(f, tmp, ds, ids):
    for i in range(100):
        f.create_dataset(f"junk{i}", data=np.zeros(1))


def e_group_instead(f, tmp, ds, ids):
    del f["scores"]
    f.create_group("scores")


def e_compound_scores(f, tmp, ds, ids):
    _set(f, "scores", np.zeros(len(ids), dtype=[("a", "f8"), ("b", "f8")]))


def e_vlen_ids(f, tmp, ds, ids):
    _set(f, "triplet_ids", np.array([t.decode() for t in f["triplet_ids"][()]], dtype=h5py.string_dtype()))


def e_float_offsets(f, tmp, ds, ids):
    _set(f, "offsets", f["offsets"][()].astype(np.float64))


def e_scores_2d(f, tmp, ds, ids):
    _set(f, "scores", f["scores"][()][:, None])


def e_nan_transforms(f, tmp, ds, ids):
    T = f["transforms"][()]
    T[0, 0, 0] = np.nan
    _set(f, "transforms", T)


def e_wrong_hash(f, tmp, ds, ids):
    f.attrs["dataset_hash"] = "f" * 64


def e_bad_split_name(f, tmp, ds, ids):
    f.attrs["split"] = "validation"


def e_reversed_offsets(f, tmp, ds, ids):
    _set(f, "offsets", f["offsets"][()][::-1].copy())


def e_non_rigid(f, tmp, ds, ids):
    _set(f, "transforms", f["transforms"][()] * 2)


def e_format_other(f, tmp, ds, ids):
    f.attrs["format"] = "sixdtg-dataset"


# (edit, expected code); the edit runs on an open valid file, or builds the path itself (PATH_CASES)
EDITS = {
    "external_link_ids": (e_external_link_ids, "E005"),
    "external_link_all": (e_external_link_all, "E005"),
    "external_link_dangling": (e_external_link_dangling, "E005"),
    "soft_link": (e_soft_link, "E006"),
    "soft_link_dangling": (e_soft_link_dangling, "E006"),
    "soft_link_self": (e_soft_link_self, "E006"),
    "external_storage_ids": (e_external_storage_ids, "E007"),
    "external_storage_scores": (e_external_storage_scores, "E007"),
    "external_storage_offsets": (e_external_storage_offsets, "E007"),
    "virtual_scores": (e_virtual_scores, "E008"),
    "virtual_transforms": (e_virtual_transforms, "E008"),
    "virtual_ids": (e_virtual_ids, "E008"),
    "virtual_elsewhere": (e_virtual_elsewhere, "E008"),
    "filter_unregistered_scores": (e_filter_unregistered_scores, "E009"),
    "filter_unregistered_offsets": (e_filter_unregistered_offsets, "E009"),
    "declared_2gib_chunked": (e_declared_2gib_chunked, "E051"),
    "declared_2gib_contiguous": (e_declared_2gib_contiguous, "E051"),
    "declared_2gib_gzip": (e_declared_2gib_gzip, "E051"),
    "declared_many_ids": (e_declared_many_ids, "E051"),
    "declared_many_widths": (e_declared_many_widths, "E020"),  # refused on its shape, unread
    "zero_rows_bomb": (e_zero_rows_bomb, "E051"),
    "format_array": (e_format_array, "E002"),
    "version_array": (e_version_array, "E002"),
    "split_array": (e_split_array, "E002"),
    "hash_array": (e_hash_array, "E002"),
    "split_non_utf8": (e_split_non_utf8, "E002"),
    "method_non_utf8": (e_method_non_utf8, "E002"),
    "method_vlen_non_utf8": (e_method_vlen_non_utf8, "E002"),
    "split_int": (e_split_int, "E002"),
    "format_float": (e_format_float, "E002"),
    "method_fixed_5k": (e_method_fixed_5k, "E025"),
    "no_split_foreign_ids": (e_no_split_foreign_ids, "E011"),
    "no_split_no_method": (e_no_split_no_method, "E011"),
    "id_too_long": (e_id_too_long, "E013"),
    "more_ids_than_split": (e_more_ids_than_split, "E051"),
    "many_root_members": (e_many_root_members, "E020"),
    "group_instead": (e_group_instead, "E020"),
    "compound_scores": (e_compound_scores, "E021"),
    "vlen_ids": (e_vlen_ids, "E021"),
    "float_offsets": (e_float_offsets, "E021"),
    "scores_2d": (e_scores_2d, "E020"),
    "nan_transforms": (e_nan_transforms, "E030"),
    "wrong_hash": (e_wrong_hash, "E060"),
    "bad_split_name": (e_bad_split_name, "E061"),
    "reversed_offsets": (e_reversed_offsets, "E040"),
    "non_rigid": (e_non_rigid, "E031"),
    "format_other": (e_format_other, "E002"),
}


def _refuse(path, ds, code, tmp):
    """Validate ``path``: it must be refused with ``code``; returns (error, seconds, peak bytes)."""
    me = str(Path(path).relative_to(tmp)) if Path(path).is_relative_to(tmp) else None
    before_ds, before_tmp = snapshot(ds.path, False), {k: v for k, v in snapshot(tmp, False).items() if k != me}
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(ValidationError) as e:
            validate(path, ds)
    finally:
        dt = time.perf_counter() - t0
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    codes = {p.code for p in e.value.problems}
    assert code in codes, str(e.value)[:2000]
    msg = str(e.value)
    assert str(path) in msg
    assert SECRET not in msg, "a line of a file outside the submission was printed"
    assert len(msg) < 20_000, "the error echoes what the file holds"
    assert "Traceback" not in msg
    assert peak < 200 * 1024**2, f"refusing took {peak / 2**20:.0f} MB of Python memory"
    assert snapshot(ds.path, False) == before_ds, "the dataset changed"
    assert {k: v for k, v in snapshot(tmp, False).items() if k != me} == before_tmp, (
        "a file beside the submission changed"
    )
    return e.value, dt, peak


@pytest.mark.parametrize("name", sorted(EDITS))
def test_hostile_predictions_file_is_refused_with_its_code(tmp_path, ds, test_ids, name):
    """Each hostile edit of a valid predictions file is refused with its own error code, in bounded time and memory,
    echoing nothing and changing nothing beside the file."""
    edit, code = EDITS[name]
    p = _valid(tmp_path / f"{name}.h5", ds, test_ids)
    with h5py.File(p, "a", libver="latest") as f:
        edit(f, tmp_path, ds, test_ids)
    _, dt, peak = _refuse(p, ds, code, tmp_path)
    TIMINGS[name] = (dt, peak)


def test_declared_but_unwritten_2gib_is_refused_without_reading(tmp_path, ds, test_ids, monkeypatch):
    """The 2 GiB-declared file is refused on its declared shapes: no dataset is read at all."""
    p = _valid(tmp_path / "big.h5", ds, test_ids)
    with h5py.File(p, "a") as f:
        e_declared_2gib_chunked(f, tmp_path, ds, test_ids)
    assert p.stat().st_size < 1_000_000
    reads = []
    real = h5py.Dataset.__getitem__

    def spy(self, key):
        reads.append(self.name)
        return real(self, key)

    monkeypatch.setattr(h5py.Dataset, "__getitem__", spy)
    err, _, peak = _refuse(p, ds, "E051", tmp_path)
    assert reads == [], f"datasets were read: {reads}"
    assert "E031" not in str(err) and "E040" not in str(err)


def test_method_attribute_of_50_mb_is_refused_and_never_echoed(tmp_path, ds, test_ids):
    """A 50 MB method attribute is refused (E025) by validate and by `sixdtg score`, and never printed."""
    p = _valid(tmp_path / "m.h5", ds, test_ids)
    with h5py.File(p, "a", libver="latest") as f:
        f.attrs["method"] = SECRET * (50_000_000 // len(SECRET))
    err, dt, peak = _refuse(p, ds, "E025", tmp_path)
    TIMINGS["method_50mb"] = (dt, peak)
    r = CliRunner().invoke(main, ["score", str(p), "--dataset", str(ds.path)])
    assert r.exit_code == 2 and "E025" in r.output and SECRET not in r.output and len(r.output) < 20_000


def _corrupt_chunk(path: Path, name: str):
    with h5py.File(path, "r") as f:
        info = f[name].id.get_chunk_info(0)
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset + 2)
        fh.write(b"\x00garbage\xff" * max(1, info.size // 10 - 1))


@pytest.mark.parametrize("name", ["scores", "transforms", "offsets"])
def test_corrupt_gzip_chunk_is_a_clean_error(tmp_path, ds, test_ids, name):
    """A gzip chunk with garbage bytes in any dataset is a clean E022 refusal, not a decoder crash."""
    p = _valid(tmp_path / f"gz-{name}.h5", ds, test_ids)
    with h5py.File(p, "a") as f:
        data = f[name][()]
        _set(f, name, data, chunks=data.shape, compression="gzip")
    _corrupt_chunk(p, name)
    _refuse(p, ds, "E022", tmp_path)


def _path_case(tmp, kind, ds, ids) -> Path:
    if kind == "fifo":
        p = tmp / "fifo.h5"
        os.mkfifo(p)
        return p
    if kind == "folder":
        p = tmp / "folder.h5"
        p.mkdir()
        return p
    if kind == "device":
        return Path("/dev/null")
    if kind == "missing":
        return tmp / "missing.h5"
    if kind == "empty":
        p = tmp / "empty.h5"
        p.write_bytes(b"")
        return p
    if kind == "random":
        p = tmp / "random.h5"
        p.write_bytes(np.random.default_rng(0).bytes(4096))
        return p
    if kind == "truncated":
        p = _valid(tmp / "trunc.h5", ds, ids)
        b = p.read_bytes()
        p.write_bytes(b[: len(b) // 3])
        return p
    if kind == "hdf5_signature_only":
        p = tmp / "sig.h5"
        p.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\x00" * 100)
        return p
    raise AssertionError(kind)


PATH_CASES = {
    "fifo": "E004",
    "folder": "E004",
    "device": "E004",
    "missing": "E001",
    "empty": "E001",
    "random": "E001",
    "truncated": "E001",
    "hdf5_signature_only": "E001",
}


@pytest.mark.parametrize("kind", sorted(PATH_CASES))
def test_unreadable_paths_are_refused_without_hanging(tmp_path, ds, test_ids, kind):
    """A FIFO, a folder, a device, a missing, empty, random, truncated or signature-only file is refused with its
    code within a minute (never a hang)."""
    p = _path_case(tmp_path, kind, ds, test_ids)
    box: dict = {}

    def run():
        try:
            validate(p, ds)
        except ValidationError as exc:
            box["err"] = exc
        except Exception as exc:  # noqa: BLE001 - recorded and failed below
            box["other"] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(60)
    if t.is_alive():  # unblock the reader so the test process can end, then fail
        fd = os.open(p, os.O_WRONLY | os.O_NONBLOCK) if kind == "fifo" else None
        if fd is not None:
            os.close(fd)
        pytest.fail(f"validating a {kind} hangs")
    assert "other" not in box, repr(box.get("other"))
    codes = {pr.code for pr in box["err"].problems}
    assert PATH_CASES[kind] in codes, str(box["err"])


def test_cli_refuses_a_fifo_with_one_error_line(tmp_path, ds):
    """`sixdtg validate` and `sixdtg score` refuse a FIFO with E004 in one error, without a traceback."""
    p = tmp_path / "f.h5"
    os.mkfifo(p)
    for cmd in (["validate", str(p), "--dataset", str(ds.path)], ["score", str(p), "--dataset", str(ds.path)]):
        r = CliRunner().invoke(main, cmd)
        assert r.exit_code == 2 and "E004" in r.output and "Traceback" not in r.output, r.output


def test_external_link_to_a_valid_file_is_not_scored(tmp_path, ds, test_ids):
    """The file that used to be scored as valid through links to another file."""
    p = _valid(tmp_path / "x.h5", ds, test_ids)
    with h5py.File(p, "a") as f:
        e_external_link_all(f, tmp_path, ds, test_ids)
    with pytest.raises(ValidationError, match="E005"):
        score(p, ds, bootstrap=0)


# --- the two-stage reader goes through the same checks ------------------------------------------------


def _valid_two_stage(path, ds):
    from sixdtg.benchmark.truth import GroundTruth

    idx = ds.split_indices("test")
    masks = ts.candidate_masks(GroundTruth(ds), idx)
    return two_stage_file.write_two_stage(
        path,
        triplet_ids=[ds.ids[i] for i in idx],
        labels=[np.full(len(m), -1) for m in masks],
        dataset_hash=ds.benchmark_hash,
        split="test",
        method="hostile",
    )


def t_external_link(f, tmp, ds):
    other = _valid_two_stage(tmp / "other2.h5", ds)
    del f["labels"]
    f["labels"] = h5py.ExternalLink(str(other), "/labels")


def t_soft_link(f, tmp, ds):
    f["scores"] = h5py.SoftLink("/labels")


def t_external_storage(f, tmp, ds):
    _external(f, tmp, "labels", "i1", len(f["labels"]))


def t_virtual(f, tmp, ds):
    _virtual(f, "labels")


def t_filter(f, tmp, ds):
    _unregistered_filter(f, "labels")


def t_declared_huge(f, tmp, ds):
    _unwritten(f, "labels", (2**31,), "i1", chunks=(1 << 20,))
    f["offsets"][-1] = 2**31


def t_split_array(f, tmp, ds):
    f.attrs["split"] = np.array([b"test", b"test"])


def t_split_non_utf8(f, tmp, ds):
    f.attrs["split"] = np.bytes_(b"\xfftest")


def t_no_split_foreign_ids(f, tmp, ds):
    del f.attrs["split"]
    _set(f, "triplet_ids", np.array([b"s999999-v0-o0-cut"] + list(f["triplet_ids"][1:])))


def t_method_huge(f, tmp, ds):
    f.attrs["method"] = SECRET * (5_000_000 // len(SECRET))


TWO_STAGE_EDITS = {
    "external_link": (t_external_link, "E005"),
    "soft_link": (t_soft_link, "E006"),
    "external_storage": (t_external_storage, "E007"),
    "virtual": (t_virtual, "E008"),
    "filter": (t_filter, "E009"),
    "declared_huge": (t_declared_huge, "E051"),
    "split_array": (t_split_array, "E002"),
    "split_non_utf8": (t_split_non_utf8, "E002"),
    "no_split_foreign_ids": (t_no_split_foreign_ids, "E011"),
    "method_huge": (t_method_huge, "E025"),
}


@pytest.mark.parametrize("name", sorted(TWO_STAGE_EDITS))
def test_hostile_two_stage_file_is_refused_with_its_code(tmp_path, ds, name):
    """The two-stage file's reader goes through the same checks: each hostile edit is refused with its own code."""
    edit, code = TWO_STAGE_EDITS[name]
    p = _valid_two_stage(tmp_path / f"ts-{name}.h5", ds)
    with h5py.File(p, "a", libver="latest") as f:
        edit(f, tmp_path, ds)
    _, dt, peak = _refuse(p, ds, code, tmp_path)
    TIMINGS[f"two-stage {name}"] = (dt, peak)


def test_valid_files_still_pass(tmp_path, ds, test_ids):
    """Unedited predictions and two-stage files still validate, so the corpus cannot pass by refusing everything."""
    p = _valid(tmp_path / "ok.h5", ds, test_ids)
    assert validate(p, ds).triplet_ids == test_ids
    q = _valid_two_stage(tmp_path / "ok2.h5", ds)
    assert len(validate(q, ds).triplet_ids) == len(test_ids)


def test_zz_report_refusal_times(capsys):
    """Prints the measured refusal time and Python peak memory of each hostile file (not asserted on time)."""
    if not TIMINGS:
        pytest.skip("no hostile file ran in this session")
    with capsys.disabled():
        worst = max(TIMINGS.items(), key=lambda kv: kv[1][0])
        big = max(TIMINGS.items(), key=lambda kv: kv[1][1])
        print(
            f"\n{len(TIMINGS)} hostile files refused; slowest {worst[0]} {worst[1][0]:.3f} s; "
            f"most memory {big[0]} {big[1][1] / 2**20:.1f} MB"
        )
