"""The one-shot build: assets -> scenes -> render from one config (``sixdtg build``)."""

from __future__ import annotations

from pathlib import Path

from sixdtg import identity, store
from sixdtg.assets.library import AssetBuildConfig, AssetLibrary, build_library
from sixdtg.assets.sampler import SamplerConfig
from sixdtg.dataset import RenderConfig, build_render
from sixdtg.errors import ConfigError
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
    if not isinstance(ref, dict) or not isinstance(ref.get("benchmark_hash"), str) or not isinstance(ref.get("details"), str):
        raise ConfigError(f"{where}section 'reference' must be {{\"benchmark_hash\": str, \"details\": file name}}")
    base = Path(config_path).parent if config_path else Path(".")
    rec = identity.load_reference(base / ref["details"])
    if rec["benchmark_hash"] != ref["benchmark_hash"]:
        raise ConfigError(f"{where}reference.benchmark_hash {ref['benchmark_hash'][:12]} differs from the one in "
                          f"{ref['details']} ({rec['benchmark_hash'][:12]})")
    rec = dict(rec)
    rec["name"] = Path(config_path).name if config_path else ref["details"]
    return rec


def build_all(cfg: dict, out, *, workers: int = 1, backend: str = "auto", progress: bool = False,
              config_path=None) -> dict:
    """Build every stage into ``out``; ``cfg`` has optional sections ``assets``, ``scenes``, ``render``
    and ``reference``.

    ``assets.library`` names an existing library to use instead of building one into ``out/library``.
    Returns the summaries of the stages and, when the config names a reference build, ``reference``:
    how the build compares with it (:func:`sixdtg.identity.compare_reference`); the reference is also
    recorded in the store, for ``sixdtg info``.
    """
    unknown = set(cfg) - set(SECTIONS)
    if unknown:
        raise ConfigError(f"unknown build config sections {sorted(unknown)}; valid: {', '.join(SECTIONS)}")
    ref = load_config_reference(cfg, config_path)
    out = Path(out)
    a = dict(cfg.get("assets", {}))
    lib_path = a.pop("library", None)
    if lib_path is None:
        lib_path = out.parent / f"{out.name}.library"
        if "sampler" in a:
            a["sampler"] = SamplerConfig(**a["sampler"])
        if "categories" in a and a["categories"] is not None:
            a["categories"] = tuple(a["categories"])
        build_library(lib_path, AssetBuildConfig(**a), workers=workers, progress=progress)
    lib = AssetLibrary(lib_path)
    scenes = build_scenes(lib.path, out, SceneConfig.from_dict(cfg.get("scenes", {})), workers=workers, progress=progress)
    render = build_render(out, RenderConfig.from_dict(cfg.get("render", {})), backend=backend, workers=workers,
                          progress=progress)
    result = {"library": str(lib.path), "scenes": scenes, "render": render}
    if ref is not None:
        store.update_root_attrs(out, reference=ref)
        result["reference"] = identity.compare_stored(out, ref)
    return result
