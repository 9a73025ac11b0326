"""Hostile configs: every wrong field is refused before any work starts, with its name, and leaves
nothing behind; valid configs keep exactly their stored form."""

from __future__ import annotations

import json
import math

import pytest
from click.testing import CliRunner

from sixdtg.assets.library import AssetBuildConfig
from sixdtg.cli import main
from sixdtg.errors import ConfigError
from sixdtg.parallel import available_cores, check_workers
from sixdtg.pipeline import build_all
from sixdtg.render.config import RenderConfig
from sixdtg.scenes import SceneConfig

# (section, config dict, words the error must hold)
CASES = {
    "scene_seed_string": ("scenes", {"seed": "x"}, "scenes.seed"),
    "scene_seed_negative": ("scenes", {"seed": -1}, "scenes.seed"),
    "scene_n_scenes_1e20": ("scenes", {"n_scenes": 1e20}, "scenes.n_scenes"),
    "scene_n_scenes_huge_int": ("scenes", {"n_scenes": 10**20}, "scenes.n_scenes"),
    "scene_n_scenes_bool": ("scenes", {"n_scenes": True}, "scenes.n_scenes"),
    "scene_sigma_nan": ("scenes", {"sigma": math.nan}, "scenes.sigma"),
    "scene_sigma_inf": ("scenes", {"sigma": math.inf}, "scenes.sigma"),
    "scene_clearance_negative": ("scenes", {"clearance": -1}, "scenes.clearance"),
    "scene_support_gap_string": ("scenes", {"support_gap": "0.1"}, "scenes.support_gap"),
    "scene_lift_height_zero": ("scenes", {"lift_height": 0}, "scenes.lift_height"),
    "scene_stable_threshold_one": ("scenes", {"stable_threshold": 1.0}, "scenes.stable_threshold"),
    "scene_max_objects_list": ("scenes", {"max_objects": [6]}, "scenes.max_objects"),
    "scene_unknown_key": ("scenes", {"n_scene": 4}, "known keys: n_scenes"),
    "scene_table_int": ("scenes", {"table": 5}, "scenes.table"),
    "scene_table_unknown_key": ("scenes", {"table": {"height": 1}}, "known keys: size"),
    "scene_table_size_two": ("scenes", {"table": {"size": [1, 1]}}, "scenes.table.size must be 3"),
    "scene_table_size_nan": ("scenes", {"table": {"size": [1, math.nan, 1]}}, "scenes.table.size[1]"),
    "scene_table_size_string": ("scenes", {"table": {"size": "1x1x1"}}, "scenes.table.size"),
    "scene_table_margin_string": ("scenes", {"table": {"margin": "a"}}, "scenes.table.margin"),
    "scene_table_mesh_scale_zero": ("scenes", {"table": {"mesh_scale": 0}}, "scenes.table.mesh_scale"),
    "render_n_points_1e12": ("render", {"n_points": 1e12}, "render.n_points"),
    "render_n_points_huge_int": ("render", {"n_points": 10**12}, "render.n_points"),
    "render_depth_noise_int": ("render", {"depth_noise": 1}, "render.depth_noise"),
    "render_noise_sigma_nan": ("render", {"noise_sigma": math.nan}, "render.noise_sigma"),
    "render_unknown_key": ("render", {"n_point": 5}, "known keys: camera"),
    "render_camera_int": ("render", {"camera": 3}, "render.camera"),
    "render_camera_unknown": ("render", {"camera": {"fov": 60}}, "known keys: distance"),
    "render_camera_jitter_string": ("render", {"camera": {"lookat_jitter": "0.1"}}, "render.camera.lookat_jitter"),
    "render_camera_width_float": ("render", {"camera": {"width": 640.5}}, "render.camera.width"),
    "render_encoding_int": ("render", {"point_encoding": 16}, "render.point_encoding"),
    "assets_per_category_string": ("assets", {"per_category": "2"}, "assets.per_category"),
    "assets_seed_negative": ("assets", {"seed": -5}, "assets.seed"),
    "assets_unknown_key": ("assets", {"per_categry": 2}, "known keys: source"),
    "assets_sampler_unknown": ("assets", {"sampler": {"points": 3}}, "known keys: n_points"),
    "assets_sampler_nan": ("assets", {"sampler": {"friction_coef": math.nan}}, "assets.sampler.friction_coef"),
    "assets_sampler_int_as_float": ("assets", {"sampler": {"max_grasps": 10.0}}, "assets.sampler.max_grasps"),
    "assets_labels_radius_negative": ("assets", {"labels": {"contact_radius": -1}}, "assets.labels.contact_radius"),
    "assets_categories_string": ("assets", {"categories": "mug"}, "assets.categories"),
    "assets_library_int": ("assets", {"library": 3}, "assets.library"),
    "section_not_object": ("scenes", "fast", "section 'scenes'"),
}


def _build_config(section, value):
    return {section: value}


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_config_is_refused_naming_the_field_and_writes_nothing(tmp_path, name):
    """Each hostile config value is refused by build_all before any work, naming its field, and leaves no file
    behind."""
    section, value, words = CASES[name]
    out = tmp_path / "run" / "data"
    with pytest.raises(ConfigError) as e:
        build_all(_build_config(section, value), out)
    assert words in str(e.value), str(e.value)
    assert list(tmp_path.iterdir()) == [], "a rejected config left files behind"


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_config_through_the_cli_is_one_error_line(tmp_path, name):
    """Each hostile config given to `sixdtg build` is one `Error:` line naming its field, exit status 2, and nothing
    written."""
    section, value, words = CASES[name]
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps(_build_config(section, value), allow_nan=True))
    out = tmp_path / "data"
    r = CliRunner().invoke(main, ["build", "--config", str(cfg), "--out", str(out), "--no-progress"])
    assert r.exit_code == 2, r.output
    assert r.output.startswith("Error: ") and "Traceback" not in r.output and words in r.output, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.json"]


def test_valid_configs_keep_their_stored_form():
    """The checks never convert a value: the stored config (part of the dataset identity) is unchanged."""
    assert SceneConfig.from_dict({}).to_dict() == SceneConfig().to_dict()
    assert json.dumps(SceneConfig().to_dict()) == json.dumps(SceneConfig.from_dict(SceneConfig().to_dict()).to_dict())
    assert RenderConfig.from_dict(RenderConfig().to_dict()).to_dict() == RenderConfig().to_dict()
    assert AssetBuildConfig.from_dict(AssetBuildConfig().to_dict()).to_dict() == AssetBuildConfig().to_dict()
    d = SceneConfig.from_dict({"sigma": 1, "table": {"size": [1, 1, 1]}}).to_dict()
    assert d["sigma"] == 1 and isinstance(d["sigma"], int) and d["table"]["size"] == [1, 1, 1]


@pytest.mark.parametrize(
    "args",
    [["--seed", "-1"], ["--n-scenes", "0"], ["--scenes-per-shard", "-3"], ["--workers", "0"], ["--workers", "-2"]],
)
def test_build_scenes_refuses_bad_options_before_writing(tmp_path, proc_library, args):
    """`build-scenes` refuses a negative seed, zero scenes, a negative shard size and bad worker counts before
    creating the output."""
    out = tmp_path / "data"
    r = CliRunner().invoke(
        main, ["build-scenes", "--assets", str(proc_library), "--out", str(out), "--no-progress", *args]
    )
    assert r.exit_code == 2 and r.output.startswith("Error: ") and "Traceback" not in r.output, r.output
    assert not out.exists()


def test_workers_above_the_cores_are_capped_with_a_notice(capsys):
    """More workers than cores are capped with a notice, and non-integer or non-positive worker counts are refused."""
    n = available_cores()
    assert check_workers(n + 10) == n
    assert "available cores" in capsys.readouterr().err
    assert check_workers(1) == 1
    for bad in (0, -1, 1.5, "2", True):
        with pytest.raises(ConfigError, match="workers"):
            check_workers(bad)
