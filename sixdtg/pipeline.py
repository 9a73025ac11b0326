"""The one-shot build: assets -> scenes -> render from one config (``sixdtg build``)."""

from __future__ import annotations

from pathlib import Path

from sixdtg import identity, store
from sixdtg.assets.library import AssetBuildConfig, AssetLibrary, build_library
from sixdtg.config_check import check_keys
from sixdtg.errors import ConfigError
from sixdtg.parallel import check_workers
from sixdtg.render.config import RenderConfig
from sixdtg.render.views import build_render
from sixdtg.scenes import SceneConfig, build_scenes

SECTIONS = ("assets", "scenes", "render", "reference")
"""Sections of a build config. ``reference`` is not built: it names the reference build that the
config must give, ``{"benchmark_hash": "<64 hex>", "details": "NAME.reference.json"}`` (the details
file, beside the config, holds the per-scene digests and versions; :mod:`sixdtg.identity`)."""


def load_config_reference(cfg: dict, config_path=None) -> dict | None:
    """The reference-build record named by a config's ``reference`` section (None without one).

    The details file is resolved against the config's folder and must carry the same benchmark hash
    as the config."""
    ref = cfg.get("reference")
    if ref is None:
        return None
    where = f"{config_path}: " if config_path else ""
    if (
        not isinstance(ref, dict)
        or not isinstance(ref.get("benchmark_hash"), str)
        or not isinstance(ref.get("details"), str)
    ):
        raise ConfigError(f'{where}section \'reference\' must be {{"benchmark_hash": str, "details": file name}}')
    base = Path(config_path).parent if config_path else Path(".")
    rec = identity.load_reference(base / ref["details"])
    if rec["benchmark_hash"] != ref["benchmark_hash"]:
        raise ConfigError(
            f"{where}reference.benchmark_hash {ref['benchmark_hash'][:12]} differs from the one in "
            f"{ref['details']} ({rec['benchmark_hash'][:12]})"
        )
    rec = dict(rec)
    rec["name"] = Path(config_path).name if config_path else ref["details"]
    return rec


def _section(cfg: dict, name: str) -> dict:
    v = cfg.get(name)
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise ConfigError(f"build config section {name!r} must be a JSON object, got {v!r:.80}")
    return dict(v)


def build_all(
    cfg: dict, out, *, workers: int = 1, backend: str = "auto", progress: bool = False, config_path=None
) -> dict:
    """Build every stage into ``out``; ``cfg`` has optional sections ``assets``, ``scenes``, ``render``
    and ``reference``.

    ``assets.library`` names an existing library to use instead of building one into ``out/library``.
    Returns the summaries of the stages and, when the config names a reference build, ``reference``:
    how the build compares with it (:func:`sixdtg.identity.compare_reference`); the reference is also
    recorded in the store, for ``sixdtg info``.
    """
    if not isinstance(cfg, dict):
        raise ConfigError(f"{config_path or 'build config'}: must be a JSON object with sections {', '.join(SECTIONS)}")
    unknown = set(cfg) - set(SECTIONS)
    if unknown:
        raise ConfigError(f"unknown build config sections {sorted(unknown)}; valid: {', '.join(SECTIONS)}")
    ref = load_config_reference(cfg, config_path)
    out = Path(out)
    # every section is checked before any stage starts, so that a wrong config writes nothing
    a = _section(cfg, "assets")
    lib_path = a.pop("library", None)
    if lib_path is not None and not isinstance(lib_path, str):
        raise ConfigError(f"assets.library must be a folder name (a string), got {lib_path!r:.80}")
    check_keys(AssetBuildConfig, a, "assets")
    asset_cfg = AssetBuildConfig.from_dict(a) if lib_path is None else None
    scene_cfg = SceneConfig.from_dict(_section(cfg, "scenes"))
    render_cfg = RenderConfig.from_dict(_section(cfg, "render"))
    workers = check_workers(workers)
    if lib_path is None:
        lib_path = out.parent / f"{out.name}.library"
        build_library(lib_path, asset_cfg, workers=workers, progress=progress)
    lib = AssetLibrary(lib_path)
    scenes = build_scenes(lib.path, out, scene_cfg, workers=workers, progress=progress)
    render = build_render(out, render_cfg, backend=backend, workers=workers, progress=progress)
    result = {"library": str(lib.path), "scenes": scenes, "render": render}
    if ref is not None:
        store.update_root_attrs(out, reference=ref)
        result["reference"] = identity.compare_stored(out, ref)
    return result
