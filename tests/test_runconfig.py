"""``--config run.toml``, ``--like DATASET`` and ``--print-config`` for ``gcdts render`` and
``gcdts drape`` (gcdts/cli/runconfig.py): TOML ↔ config dataclasses, precedence, errors,
replay."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from gcdts.cli.drape import drape_cmd
from gcdts.cli.render import render_cmd
from gcdts.cli.runconfig import (DRAPE_OPTIONS, RENDER_DERIVED, RENDER_OPTIONS, DrapeConfig,
                                 build_render_config, render_file_table, render_toml)
from gcdts.drape.newton_solver import NewtonConfig
from gcdts.render.config import QUALITY, RenderConfig
from gcdts.render.template import builtin_templates, find_template

# render_cmd options that are runtime knobs or inputs/outputs, not render settings.
RENDER_RUNTIME = {"garments", "out", "config_file", "like", "print_config", "workers", "threads",
                  "items_per_worker", "max_worker_mb", "timeout", "limit", "only", "shard",
                  "retry_failed", "force_config", "executor", "ray_address"}
DRAPE_RUNTIME = {"inputs", "out", "config_file", "like", "print_config", "limit", "workers",
                 "timeout_s", "skip_failed", "shard", "executor", "ray_address"}


def _capture_render(monkeypatch) -> list:
    """Replace the batch renderer with one that only keeps the RenderConfig it is given."""
    seen = []

    def fake(garment_roots, out, config, **kw):
        seen.append(config)
        raise SystemExit(0)
    monkeypatch.setattr("gcdts.render.batch.render_dataset", fake)
    return seen


def _render_config_of(monkeypatch, tmp_path, args) -> RenderConfig:
    seen = _capture_render(monkeypatch)
    garments = tmp_path / "g"
    garments.mkdir(exist_ok=True)
    res = CliRunner().invoke(render_cmd, ["--garments", str(garments), "--out",
                                          str(tmp_path / "ds"), *args])
    assert res.exit_code == 0 and seen, res.output
    return seen[-1]


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _texture_dir(root: Path) -> Path:
    """A folder with one tileable fabric set (ambientCG naming)."""
    from gcdts.io.images import write_png
    d = root / "fabrics"
    d.mkdir(parents=True, exist_ok=True)
    write_png(d / "Fabric001_1K-PNG_Color.png", np.full((8, 8, 3), 128, np.uint8))
    write_png(d / "Fabric001_1K-PNG_Roughness.png", np.full((8, 8, 3), 200, np.uint8))
    return d


def _skin_dir(root: Path) -> Path:
    """A folder of body albedo maps for the Anny layout."""
    from gcdts.io.images import write_png
    d = root / "skins"
    (d / "anny").mkdir(parents=True, exist_ok=True)
    write_png(d / "anny" / "pale_ALB.png", np.full((8, 8, 3), 180, np.uint8))
    return d


# ----------------------------------------------------------------------------- render: mapping

def test_every_render_option_maps_to_a_config_key_and_defaults_agree(monkeypatch):
    """Each render_cmd option is either a runtime knob or mapped onto a RenderConfig key, and
    every option's default means the dataclass default (so for a run without --config, leaving
    options at their defaults out of the config changes nothing)."""
    from gcdts.cli import runconfig
    params = {p.name for p in render_cmd.params}
    assert set(RENDER_OPTIONS) | RENDER_RUNTIME == params, \
        "a render option is neither mapped in RENDER_OPTIONS nor listed as runtime"
    fields = {f.name for f in dataclasses.fields(RenderConfig)}
    for name, target in RENDER_OPTIONS.items():
        assert (target if isinstance(target, str) else target[0]).split(".")[0] in fields, name
    ctx = render_cmd.make_context("render", [])                 # every option at its default
    defaults = {k: v for k, v in ctx.params.items() if v is not None}
    monkeypatch.setattr(runconfig, "explicit", lambda ctx, name: name in defaults)
    as_given = runconfig._render_paths(runconfig.options_table(ctx, ctx.params, RENDER_OPTIONS),
                                       None)
    assert len(as_given) >= 12
    assert build_render_config(as_given) == build_render_config({})


def test_a_toml_with_every_render_key_builds_that_config_and_round_trips(tmp_path):
    fab, skins = _texture_dir(tmp_path), _skin_dir(tmp_path)
    light = builtin_templates("lighting")[1]
    run = _write(tmp_path / "run.toml", f"""
[render]
resolution = 64
seed = 7
quality = "balanced"
filter_width = 2.0
view_transform = "Filmic"
background = [1, 0.5, 0.25]
lighting = ["{light.stem}"]
camera_rig = "camera"
fabric_variants = 3
fabric_size = 128
builtin_fabrics = false
user_texture_dirs = ["fabrics"]
user_fabric_prob = 0.25
body_texture_dirs = ["skins"]
user_body_prob = 0.5
body_map_size = 256
body_dirs = ["bodies"]
usd = true
texture_cache = "cache"
garment_texture = "gcd"

[render.cycles]
samples = 40
denoiser = "NONE"

[render.cycles.bounces]
max = 2
""")
    table = render_file_table(run)
    # every settable field is set in the file, to a value that is not its default
    settable = {f.name for f in dataclasses.fields(RenderConfig)} - set(RENDER_DERIVED)
    assert set(table) == settable
    config = build_render_config(table)
    default = RenderConfig()
    for key in settable:
        assert getattr(config, key) != getattr(default, key), key
    assert config.cycles == {**QUALITY["balanced"], "samples": 40, "denoiser": "NONE",
                             "bounces": {**QUALITY["balanced"]["bounces"], "max": 2}}
    assert config.background == [1.0, 0.5, 0.25] and config.lighting == [str(light.resolve())]
    assert config.user_texture_dirs == [str(fab.resolve())]        # relative to the file
    assert config.body_dirs == [str((tmp_path / "bodies").resolve())]
    assert config.texture_cache == str((tmp_path / "cache").resolve())
    assert [Path(t["albedo"]).parent for t in config.user_textures] == [fab.resolve()]  # scanned
    assert config.body_textures == {"anny": [str((skins / "anny" / "pale_ALB.png").resolve())]}
    # --print-config's TOML reads back to the same RenderConfig
    again = _write(tmp_path / "again.toml", render_toml(config))
    assert build_render_config(render_file_table(again)) == config


def test_toml_and_command_line_options_give_the_same_config(monkeypatch, tmp_path):
    fab, skins = _texture_dir(tmp_path), _skin_dir(tmp_path)
    (tmp_path / "bodies").mkdir()
    light = builtin_templates("lighting")[0]
    args = ["--resolution", "96", "--seed", "3", "--quality", "balanced", "--spp", "20",
            "--lighting", light.stem, "--camera-rig", "camera", "--background", "0.5,0.5,0.5",
            "--textures", str(fab), "--no-builtin-fabrics", "--user-fabric-prob", "0.3",
            "--body-textures", str(skins),
            "--body-dir", str(tmp_path / "bodies"), "--usd", "--garment-texture", "gcd",
            "--texture-cache", str(tmp_path / "cache")]
    from_cli = _render_config_of(monkeypatch, tmp_path, args)
    run = _write(tmp_path / "run.toml", f"""
[render]
resolution = 96
seed = 3
quality = "balanced"
lighting = ["{light.stem}"]
camera_rig = "camera"
background = [0.5, 0.5, 0.5]
user_texture_dirs = ["{fab}"]
builtin_fabrics = false
user_fabric_prob = 0.3
body_texture_dirs = ["skins"]
body_dirs = ["bodies"]
usd = true
garment_texture = "gcd"
texture_cache = "cache"
[render.cycles]
samples = 20
""")
    from_file = _render_config_of(monkeypatch, tmp_path, ["--config", str(run)])
    assert from_file == from_cli
    assert from_cli.cycles["samples"] == 20 and from_cli.cycles["denoising_quality"] == "BALANCED"
    # no option, no file: the defaults, as before the config file existed
    plain = _render_config_of(monkeypatch, tmp_path, [])
    assert plain.resolution == 518 and plain.cycles == QUALITY["fast"]
    assert plain.lighting == [str(p) for p in builtin_templates("lighting")]
    assert plain.camera_rig == str(find_template("camera", "camera").resolve())


def test_command_line_options_override_the_config_file(monkeypatch, tmp_path):
    run = _write(tmp_path / "run.toml", """
[render]
resolution = 64
seed = 5
quality = "balanced"
[render.cycles]
samples = 99
""")
    config = _render_config_of(monkeypatch, tmp_path,
                               ["--config", str(run), "--resolution", "128", "--quality", "fast"])
    assert config.resolution == 128 and config.seed == 5            # option > file > default
    assert config.quality == "fast"
    # key by key: the option's preset, with the file's samples over it
    assert config.cycles == {**QUALITY["fast"], "samples": 99}
    config = _render_config_of(monkeypatch, tmp_path, ["--config", str(run), "--spp", "8"])
    assert config.cycles == {**QUALITY["balanced"], "samples": 8}


# ----------------------------------------------------------------------------- render: errors

@pytest.mark.parametrize("body, key, words", [
    ("[render]\nresolutoin = 64\n", "render.resolutoin",
     ["unknown key", "did you mean 'resolution'"]),
    ("[render]\nresolution = \"big\"\n", "render.resolution", ["expected an integer", "'big'"]),
    ("[render]\nusd = 1\n", "render.usd", ["expected a boolean"]),
    ("[render]\nuser_fabric_prob = \"x\"\n", "render.user_fabric_prob", ["expected a number"]),
    ("[render]\nlighting = \"studio\"\n", "render.lighting", ["expected an array"]),
    ("[render]\nbody_dirs = [1]\n", "render.body_dirs[0]", ["expected a string"]),
    ("[render]\ncycles = 5\n", "render.cycles", ["expected a table"]),
    ("[render.cycles]\nsampels = 5\n", "render.cycles.sampels", ["did you mean 'samples'"]),
    ("[render.cycles.bounces]\nmax = \"x\"\n", "render.cycles.bounces.max",
     ["expected an integer"]),
    ("[render.cycles.bounces]\nmaximum = 3\n", "render.cycles.bounces.maximum", ["unknown key"]),
    ("[render]\nquality = \"ultra\"\n", "render.quality", ["not one of", "balanced"]),
    ("[render]\ngarment_texture = \"pbr\"\n", "render.garment_texture", ["not one of"]),
    ("[render]\nuser_textures = []\n", "render.user_textures", ["user_texture_dirs"]),
    ("[rendr]\nresolution = 64\n", "rendr", ["unknown table", "did you mean 'render'"]),
    ("render = 3\n", "render", ["expected a table"]),
    ("[drape]\nspacing = 2.0\n", None, ["no [render] table"]),
    ("[render\nresolution = 64\n", None, ["not valid TOML", "line 1"]),
])
def test_bad_render_config_names_key_and_file(tmp_path, body, key, words):
    run = _write(tmp_path / "bad_run.toml", body)
    res = CliRunner().invoke(render_cmd, ["--config", str(run), "--print-config"])
    assert res.exit_code != 0
    assert str(run) in res.output
    if key:
        assert f": {key}:" in res.output, res.output
    for w in words:
        assert w in res.output, res.output


def test_config_and_like_are_exclusive(tmp_path):
    run = _write(tmp_path / "run.toml", "[render]\n")
    res = CliRunner().invoke(render_cmd, ["--config", str(run), "--like", str(tmp_path),
                                          "--print-config"])
    assert res.exit_code != 0 and "exclusive" in res.output


def test_print_config_needs_no_inputs_and_others_do(tmp_path):
    res = CliRunner().invoke(render_cmd, ["--print-config", "--resolution", "32"])
    assert res.exit_code == 0
    assert tomllib.loads(res.output)["render"]["resolution"] == 32
    res = CliRunner().invoke(render_cmd, ["--resolution", "32"])
    assert res.exit_code == 2 and "--garments and --out are required" in res.output


# ----------------------------------------------------------------------------- render: --like

class _InProcessPool:
    """Stands in for the WorkerPool in render_dataset: runs the mock renderer in this process."""

    def __init__(self, *args, **kw):
        pass

    def run(self, items):
        from gcdts.dataset.executor import TaskResult
        for item in items:
            t0 = time.perf_counter()
            try:
                value = _mock_render_task(item.payload)
                yield TaskResult(item.id, True, value, seconds=time.perf_counter() - t0)
            except Exception as exc:      # noqa: BLE001 - recorded like a worker's failure
                yield TaskResult(item.id, False, error={"type": type(exc).__name__,
                                                        "message": str(exc)})


def _mock_render_task(payload: dict) -> dict:
    """The mock renderer (gcdts.testing.fake_render) driven by the settings a worker gets: image
    size = resolution, colour and camera turn drawn from the seed and the sample id."""
    from gcdts.dataset import open_dataset
    from gcdts.render.job import file_hashes, image_stats
    from gcdts.testing.fake_render import fake_render
    config = RenderConfig.from_dict(payload["config"])
    folder = Path(payload["garment_dir"])
    digest = hashlib.sha256(f"{config.seed}/{folder.name}".encode()).digest()
    rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
    ds = open_dataset(payload["dataset"])
    with ds.staging(folder.name, replace=True) as tmp:
        fake_render(folder, tmp / "s", config.resolution, colour=tuple(rng.uniform(0.2, 0.8, 3)),
                    azimuth_offset_deg=float(rng.uniform(-20, 20)))
        for p in (tmp / "s").iterdir():
            p.rename(tmp / p.name)
        (tmp / "s").rmdir()
    out = ds.sample_dir(folder.name)
    return {"source": str(folder), "seconds": {}, "files": file_hashes(out),
            "image_stats": image_stats(out / "views"), "garment_texture": config.garment_texture}


def _hashes(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted((root / "samples").rglob("*")) if p.is_file()}


def _render(garments: Path, out: Path, args) -> None:
    res = CliRunner().invoke(render_cmd, ["--garments", str(garments), "--out", str(out), *args])
    assert res.exit_code == 0, res.output


@pytest.fixture()
def garments(tmp_path, gcd_sample_dirs) -> Path:
    g = tmp_path / "garments"
    g.mkdir()
    for d in gcd_sample_dirs[:2]:
        (g / d.name).symlink_to(d)
    return g


def test_like_replays_the_recorded_config_byte_for_byte(monkeypatch, tmp_path, garments):
    monkeypatch.setattr("gcdts.render.batch.make_pool", _InProcessPool)
    run = _write(tmp_path / "run.toml", "[render]\nresolution = 24\nseed = 11\n"
                                        "lighting = [\"studio\"]\n[render.cycles]\nsamples = 3\n")
    first, replay, other = tmp_path / "first", tmp_path / "replay", tmp_path / "other"
    _render(garments, first, ["--config", str(run)])
    _render(garments, replay, ["--like", str(first)])
    def rec(root):
        return json.loads((root / "dataset.json").read_text())["config"]["render"]
    assert rec(replay) == rec(first)
    assert rec(first)["settings"]["resolution"] == 24 and rec(first)["settings"]["seed"] == 11
    h = _hashes(first)
    assert len(h) == 2 * 17 and _hashes(replay) == h                # every file, byte-identical
    # the comparison has teeth: an option over --like changes the config and the bytes
    _render(garments, other, ["--like", str(first), "--seed", "12"])
    assert rec(other)["settings"]["seed"] == 12
    assert rec(other)["settings"]["resolution"] == 24               # the rest still replayed
    assert _hashes(other) != h
    # --print-config of a dataset: a run.toml that builds the recorded config again
    res = CliRunner().invoke(render_cmd, ["--like", str(first), "--print-config"])
    assert res.exit_code == 0
    again = _write(tmp_path / "again.toml", res.output)
    assert build_render_config(render_file_table(again)).to_dict() == rec(first)["settings"]


def test_like_refuses_datasets_without_a_usable_record(monkeypatch, tmp_path, garments,
                                                        gcd_sample_dirs):
    from gcdts.dataset import open_dataset
    from gcdts.testing.fake_render import fake_rendered_dataset
    def like(ds):
        return CliRunner().invoke(render_cmd, ["--like", str(ds), "--print-config"])

    empty = tmp_path / "empty"
    empty.mkdir()
    res = like(empty)
    assert res.exit_code != 0 and "not a GCD-TS dataset" in res.output and str(empty) in res.output

    never = tmp_path / "never"
    open_dataset(never, create=True)
    res = like(never)
    assert res.exit_code != 0 and "records no render config" in res.output
    assert str(never / "dataset.json") in res.output

    fake = fake_rendered_dataset(gcd_sample_dirs[:1], tmp_path / "fake", size=16)
    res = like(fake)                                     # {"renderer": "fake", ...}: other format
    assert res.exit_code != 0 and "older or other format" in res.output

    monkeypatch.setattr("gcdts.render.batch.make_pool", _InProcessPool)
    good = tmp_path / "good"
    _render(garments, good, ["--resolution", "16", "--lighting", "studio"])
    info = json.loads((good / "dataset.json").read_text())
    info["config"]["render"]["settings"]["shadow_catcher"] = True
    (good / "dataset.json").write_text(json.dumps(info))
    res = like(good)
    assert res.exit_code != 0 and "shadow_catcher" in res.output and "another gcdts" in res.output


def test_like_finds_a_moved_builtin_template_by_its_content(monkeypatch, tmp_path, garments):
    """A dataset rendered from another clone records template paths that do not exist here:
    --like takes the template of the same name when it holds the recorded content."""
    monkeypatch.setattr("gcdts.render.batch.make_pool", _InProcessPool)
    first = tmp_path / "first"
    _render(garments, first, ["--resolution", "16", "--lighting", "studio"])
    studio = str(find_template("studio", "lighting").resolve())
    info = json.loads((first / "dataset.json").read_text())
    rec = info["config"]["render"]
    moved = "/elsewhere/clone/render_templates/studio.toml"
    assert rec["settings"]["lighting"] == [studio]
    rec["settings"]["lighting"] = [moved]
    rec["templates"][moved] = {**rec["templates"].pop(studio), "path": moved}
    (first / "dataset.json").write_text(json.dumps(info))
    res = CliRunner().invoke(render_cmd, ["--like", str(first), "--print-config"])
    assert res.exit_code == 0, res.output
    assert tomllib.loads(res.output)["render"]["lighting"] == [studio]
    # not when the content differs: then the moved template is an error naming it
    rec["templates"][moved]["data"]["name"] = "studio (edited)"
    (first / "dataset.json").write_text(json.dumps(info))
    res = CliRunner().invoke(render_cmd, ["--like", str(first), "--print-config"])
    assert res.exit_code != 0 and moved in res.output and "not the one" in res.output


def test_like_refuses_a_template_changed_since(monkeypatch, tmp_path, garments):
    monkeypatch.setattr("gcdts.render.batch.make_pool", _InProcessPool)
    light = tmp_path / "mylight.toml"
    shutil.copyfile(find_template("studio", "lighting"), light)
    first = tmp_path / "first"
    _render(garments, first, ["--resolution", "16", "--lighting", str(light)])
    assert CliRunner().invoke(render_cmd, ["--like", str(first), "--print-config"]).exit_code == 0
    light.write_text(light.read_text().replace("studio", "studio2", 1) + "\n# edited\n")
    res = CliRunner().invoke(render_cmd, ["--like", str(first), "--print-config"])
    assert res.exit_code != 0 and str(light.resolve()) in res.output
    assert "not the one" in res.output


# ----------------------------------------------------------------------------- drape

def _drape_toml(args) -> dict:
    res = CliRunner().invoke(drape_cmd, [*args, "--print-config"])
    assert res.exit_code == 0, res.output
    return tomllib.loads(res.output)["drape"]


def test_every_drape_option_maps_to_a_config_key():
    params = {p.name for p in drape_cmd.params}
    assert set(DRAPE_OPTIONS) | DRAPE_RUNTIME == params
    fields = {f.name for f in dataclasses.fields(DrapeConfig)}
    assert {(t if isinstance(t, str) else t[0]).split(".")[0] for t in DRAPE_OPTIONS.values()} \
        == fields


def test_drape_config_file_equals_the_same_options(tmp_path):
    (tmp_path / "bodies").mkdir()
    args = ["--body-dir", str((tmp_path / "bodies").resolve()), "--spacing", "2.0",
            "--rebuild-boxmesh", "--keep-failed", "--no-fallback", "--recipes", "staged,snap",
            "--max-frames", "90", "--solver-set", "damping=0.1", "--solver-set", "settle_rule=gcd",
            "--solver-set", "floor=true"]
    from_cli = _drape_toml(args)
    run = _write(tmp_path / "run.toml", """
[drape]
body_dirs = ["bodies"]
spacing = 2
use_sample_boxmesh = false
keep_failed = true
fallback = false
recipes = ["staged", "snap"]
[drape.solver]
max_frames = 90
damping = 0.1
settle_rule = "gcd"
floor = true
""")
    from_file = _drape_toml(["--config", str(run)])
    assert from_file == from_cli
    # the same NewtonConfig and recipe list reach the drape
    assert NewtonConfig(**from_file["solver"]) == NewtonConfig(**from_cli["solver"]) == \
        dataclasses.replace(NewtonConfig(), max_frames=90, damping=0.1, settle_rule="gcd",
                            floor=True)
    assert from_file["recipes"] == ["staged", "snap"]
    # options over the file, key by key inside [drape.solver]
    over = _drape_toml(["--config", str(run), "--solver-set", "damping=0.2", "--spacing", "1.5"])
    assert over["solver"] == {**from_file["solver"], "damping": 0.2} and over["spacing"] == 1.5
    assert over["recipes"] == ["staged", "snap"]
    # defaults: what the command used before the config file existed
    assert _drape_toml([]) == DrapeConfig().to_dict()


@pytest.mark.parametrize("body, key, words", [
    ("[drape]\nspaceing = 2\n", "drape.spaceing", ["did you mean 'spacing'"]),
    ("[drape]\nrecipes = [\"fast\"]\n", "drape.recipes[0]", ["not one of", "coarse-vbd"]),
    ("[drape]\nrecipes = []\n", "drape.recipes", ["empty"]),
    ("[drape.solver]\ndampng = 0.1\n", "drape.solver.dampng", ["did you mean 'damping'"]),
    ("[drape.solver]\nmax_frames = 1.5\n", "drape.solver.max_frames", ["expected an integer"]),
    ("[drape.solver]\nsettle_rule = \"fast\"\n", "drape.solver.settle_rule", ["not one of", "p95"]),
    ("[drape]\nsolver = \"vbd\"\n", "drape.solver", ["expected a table"]),
])
def test_bad_drape_config_names_key_and_file(tmp_path, body, key, words):
    run = _write(tmp_path / "run.toml", body)
    res = CliRunner().invoke(drape_cmd, ["--config", str(run), "--print-config"])
    assert res.exit_code != 0 and str(run) in res.output and f": {key}:" in res.output, res.output
    for w in words:
        assert w in res.output, res.output


def test_drape_like_replays_a_run_and_refuses_others(tmp_path):
    from gcdts.dataset import open_dataset
    recorded = DrapeConfig(spacing=2.0, recipes=["soft-vbd"], solver={"friction": 0.2})
    run = tmp_path / "run"
    open_dataset(run, create=True, config=recorded.to_dict(), stage="drape")
    assert _drape_toml(["--like", str(run)]) == recorded.to_dict()
    assert _drape_toml(["--like", str(run), "--max-frames", "50"])["solver"] == \
        {"friction": 0.2, "max_frames": 50}
    other = tmp_path / "other"
    open_dataset(other, create=True, config={**recorded.to_dict(), "mesh": "x"}, stage="drape")
    res = CliRunner().invoke(drape_cmd, ["--like", str(other), "--print-config"])
    assert res.exit_code != 0 and "'mesh'" in res.output and "another gcdts" in res.output
    none = tmp_path / "none"
    open_dataset(none, create=True, config={"resolution": 1}, stage="render")
    res = CliRunner().invoke(drape_cmd, ["--like", str(none), "--print-config"])
    assert res.exit_code != 0 and "records no drape config" in res.output


# ----------------------------------------------------------------------------- generic mapping

@dataclasses.dataclass
class _Camera:
    fov_deg: float = 30.0
    jitter: tuple[float, float] = (0.0, 1.0)


@dataclasses.dataclass
class _Job:
    name: str = "a"
    sizes: tuple[int, ...] = (1, 2)
    scale: float | None = None
    camera: _Camera = dataclasses.field(default_factory=_Camera)


def test_generic_mapping_nested_dataclasses_tuples_and_optionals(tmp_path):
    from gcdts.cli.runconfig import check_table, dumps, from_table, to_table
    from gcdts.errors import ConfigError
    job = _Job(name="b", sizes=(3, 4, 5), scale=2.0, camera=_Camera(fov_deg=40, jitter=(1, 2)))
    text = dumps({"job": to_table(job)})
    assert "[job.camera]" in text
    table = check_table(_Job, tomllib.loads(text)["job"], file="x.toml", where="job")
    assert from_table(_Job, table) == job                      # floats widened, tuples kept
    partial = check_table(_Job, {"camera": {"fov_deg": 50}}, file="x.toml", where="job")
    assert from_table(_Job, partial) == _Job(camera=_Camera(fov_deg=50.0))
    # None is left out of the TOML and reads back as the default
    assert "scale" not in dumps({"job": to_table(_Job())})
    for bad, where, words in [({"camera": {"fov": 1}}, "job.camera.fov", "did you mean 'fov_deg'"),
                              ({"camera": {"jitter": [1, 2, 3]}}, "job.camera.jitter",
                               "an array of 2 values"),
                              ({"sizes": [1, "2"]}, "job.sizes[1]", "expected an integer"),
                              ({"camera": 3}, "job.camera", "a table of _Camera fields"),
                              ({"scale": True}, "job.scale", "expected a number")]:
        with pytest.raises(ConfigError) as err:
            check_table(_Job, bad, file="x.toml", where="job")
        assert str(err.value).startswith(f"x.toml: {where}: ") and words in str(err.value), \
            str(err.value)
    with pytest.raises(ConfigError, match="missing key"):
        check_table(_Job, {"name": "a"}, file="x.toml", where="job", partial=False)


@pytest.mark.blender
def test_like_replays_a_blender_render_byte_for_byte(tmp_path, gcd_sample_dirs):
    """The real renderer: one GCD sample at 32², 1 sample per pixel (about 15 s in all). (Its
    render worker once failed to import bpy in full runs, after tests that imported bpy in the
    pytest process: test_executor.py's test_a_worker_imports_bpy_after_its_parent_did.)"""
    g = tmp_path / "g"
    g.mkdir()
    src = next(d for d in gcd_sample_dirs if d.name == "rand_0YN1FIW5GU")
    (g / src.name).symlink_to(src)
    cache = ["--texture-cache", str(tmp_path / "cache")]
    first, replay, other = tmp_path / "first", tmp_path / "replay", tmp_path / "other"
    _render(g, first, ["--resolution", "32", "--spp", "1", "--lighting", "studio", *cache])
    _render(g, replay, ["--like", str(first)])
    assert len(_hashes(first)) == 17 and _hashes(replay) == _hashes(first)
    _render(g, other, ["--like", str(first), "--seed", "1"])
    assert _hashes(other) != _hashes(first)


def test_no_builtin_fabrics_without_a_fabric_set_is_a_usage_error(tmp_path):
    g = tmp_path / "g"
    g.mkdir()
    run = _write(tmp_path / "run.toml", "[render]\nbuiltin_fabrics = false\n")
    for args in (["--no-builtin-fabrics"], ["--config", str(run)]):
        res = CliRunner().invoke(render_cmd, ["--garments", str(g), "--out", str(tmp_path / "d"),
                                              *args])
        assert res.exit_code == 2 and "needs --textures (user_texture_dirs)" in res.output


def test_drape_records_what_like_replays(tmp_path):
    """A real `gcdts drape` run (--limit 0: it records its config, drapes nothing) records the
    DrapeConfig it ran with; --like reads it back to the same settings."""
    from conftest import EXAMPLES
    spec = EXAMPLES / "skirt_2panel_specification.json"
    args = ["--spacing", "2.0", "--recipes", "staged", "--solver-set", "friction=0.2",
            "--keep-failed"]
    run = tmp_path / "run"
    res = CliRunner().invoke(drape_cmd, [str(spec), "--out", str(run), "--limit", "0", *args])
    assert res.exit_code == 0, res.output
    recorded = json.loads((run / "dataset.json").read_text())["config"]["drape"]
    assert recorded == _drape_toml(args) == {**DrapeConfig().to_dict(), "spacing": 2.0,
                                             "recipes": ["staged"], "solver": {"friction": 0.2},
                                             "keep_failed": True}
    assert _drape_toml(["--like", str(run)]) == recorded


def test_drape_device_is_warps_and_a_missing_gpu_is_a_usage_error(tmp_path):
    """``--device`` picks the Warp device the cloth solver runs on (recorded, replayed by
    --like); a device this machine lacks is refused before anything runs, naming what Warp sees."""
    from conftest import EXAMPLES
    from gcdts.drape.newton_solver import _warp
    spec = EXAMPLES / "skirt_2panel_specification.json"
    run = tmp_path / "run"
    res = CliRunner().invoke(drape_cmd, [str(spec), "--out", str(run), "--limit", "0",
                                         "--device", "cpu"])
    assert res.exit_code == 0, res.output
    assert json.loads((run / "dataset.json").read_text())["config"]["drape"]["solver"] == \
        {"device": "cpu"}
    res = CliRunner().invoke(drape_cmd, [str(spec), "--out", str(run), "--device", "tpu"])
    assert res.exit_code == 2 and "cpu, cuda or cuda:N" in res.output
    if any(str(d).startswith("cuda") for d in _warp().get_devices()):
        pytest.skip("this machine has a CUDA device")
    res = CliRunner().invoke(drape_cmd, [str(spec), "--out", str(tmp_path / "gpu"),
                                         "--device", "cuda"])
    assert res.exit_code == 2 and "no Warp device 'cuda'" in res.output \
        and "Warp sees: cpu" in res.output, res.output
    assert not (tmp_path / "gpu").exists()
