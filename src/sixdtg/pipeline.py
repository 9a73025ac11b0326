"""The one-shot build: assets -> scenes -> render from one config (``sixdtg build``)."""

from __future__ import annotations

from pathlib import Path

from sixdtg.assets.library import AssetBuildConfig, AssetLibrary, build_library
from sixdtg.assets.sampler import SamplerConfig
from sixdtg.dataset import RenderConfig, build_render
from sixdtg.errors import ConfigError
from sixdtg.scenes import SceneConfig, build_scenes

SECTIONS = ("assets", "scenes", "render")


def build_all(cfg: dict, out, *, workers: int = 1, backend: str = "auto", progress: bool = False) -> dict:
    """Build every stage into ``out``; ``cfg`` has optional sections ``assets``, ``scenes``, ``render``.

    ``assets.library`` names an existing library to use instead of building one into ``out/library``.
    Returns the summaries of the stages.
    """
    unknown = set(cfg) - set(SECTIONS)
    if unknown:
        raise ConfigError(f"unknown build config sections {sorted(unknown)}; valid: {', '.join(SECTIONS)}")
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
    return {"library": str(lib.path), "scenes": scenes, "render": render}
