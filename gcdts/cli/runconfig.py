"""Run configurations as TOML (``--config run.toml``, ``--like DATASET``, ``--print-config``).

The tables of a ``run.toml`` are the fields of the config dataclasses: ``[render]`` is
:class:`gcdts.render.config.RenderConfig` (``[render.cycles]`` its Cycles settings), ``[drape]``
is :class:`DrapeConfig` (``[drape.solver]`` the :class:`gcdts.drape.newton_solver.NewtonConfig`
fields applied to every recipe). One file may hold both; each command reads its own table.

Precedence, for every key: an option given on the command line > the config file (or the config
a dataset records, with ``--like``) > the dataclass default. Relative paths in a file are relative
to that file's folder. Runtime knobs that do not change any output (workers, timeouts, limits,
shards) stay on the command line and are not part of a config.

The mapping is generic: :func:`check_table` validates a TOML table against a dataclass (unknown
keys name the nearest valid key, wrong types name the expected type; nested dataclasses and
dict-valued fields with a known shape are checked one level down), :func:`to_table` and
:func:`dumps` write one back. The per-command part is a table of which command-line option sets
which key (:data:`RENDER_OPTIONS`, :data:`DRAPE_OPTIONS`).
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import json
import math
import os
import re
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

from gcdts.dataset.store import DatasetError
from gcdts.errors import ConfigError

# The sections a run.toml may hold (one per stage that reads a config).
SECTIONS = ("render", "drape")


# ----------------------------------------------------------------------------- generic part

def load_toml(path: str | os.PathLike) -> dict:
    """A TOML file → dict; ConfigError naming the file (and line) when it cannot be read."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read config file: {exc.strerror or exc}", file=path) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", file=path) from None
    unknown = [k for k in data if k not in SECTIONS]
    if unknown:
        raise ConfigError(_unknown(unknown[0], SECTIONS, "table"), file=path, location=unknown[0])
    return data


def section(data: dict, name: str, file) -> dict:
    """The ``[name]`` table of a loaded run.toml; ConfigError when it is missing or not a table."""
    if name not in data:
        raise ConfigError(f"no [{name}] table (the file has: "
                          f"{', '.join(f'[{k}]' for k in data) or 'nothing'})", file=file)
    if not isinstance(data[name], dict):
        raise ConfigError(f"expected a table [{name}], got {_tname(data[name])}", file=file,
                          location=name)
    return data[name]


def _unknown(key: str, valid, what: str = "key") -> str:
    valid = sorted(valid)
    near = difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
    hint = f"did you mean {near[0]!r}? " if near else ""
    return f"unknown {what} {key!r}; {hint}valid: {', '.join(valid)}"


def _tname(value) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, dict):
        return "a table"
    return {int: "an integer", float: "a float", str: "a string", list: "an array"}.get(
        type(value), type(value).__name__)


def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def _check_value(value, kind, *, where: str, file, choices=None, shape=None):
    """``value`` as the type ``kind`` (a field annotation) → the checked value (ints widened to
    float for float fields, arrays to lists); ConfigError naming ``where``, the expected type and
    the file otherwise."""
    def bad(expected):
        raise ConfigError(f"expected {expected}, got {_tname(value)} {value!r}", file=file,
                          location=where)

    origin = typing.get_origin(kind)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(kind) if a is not type(None)]
        if value is None:
            return None
        if len(args) != 1:                                       # pragma: no cover
            raise TypeError(f"{where}: no TOML mapping for the union {kind!r}")
        return _check_value(value, args[0], where=where, file=file, choices=choices,
                            shape=shape)
    if dataclasses.is_dataclass(kind):
        if not isinstance(value, dict):
            bad(f"a table of {kind.__name__} fields")
        return check_table(kind, value, file=file, where=where, partial=True)
    if kind is bool:
        if not isinstance(value, bool):
            bad("a boolean (true/false)")
        out = value
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            bad("an integer")
        out = value
    elif kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            bad("a number")
        out = float(value)
    elif kind is str:
        if not isinstance(value, str):
            bad("a string")
        out = value
    elif kind in (list, tuple) or origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            bad("an array")
        args = typing.get_args(kind)
        if len(args) == 2 and args[1] is Ellipsis:
            args = args[:1]                                       # tuple[X, ...]
        elif (origin or kind) is tuple and len(args) > 1 and len(value) != len(args):
            bad(f"an array of {len(args)} values")
        items = args if len(args) > 1 else args * len(value)
        out = [_check_value(v, t, where=f"{where}[{i}]", file=file, choices=choices)
               for i, (v, t) in enumerate(zip(value, items))] if args else list(value)
        if args:
            choices = None                                        # checked per item
        if (origin or kind) is tuple:
            out = tuple(out)
    elif kind is dict or origin is dict:
        if not isinstance(value, dict):
            bad("a table")
        out = _check_shape(value, shape, where=where, file=file) if shape is not None \
            else dict(value)
    else:                                                        # pragma: no cover - new type
        raise TypeError(f"{where}: no TOML mapping for the type {kind!r}")
    if choices is not None and out not in choices:
        raise ConfigError(f"{out!r} is not one of {', '.join(map(str, choices))}", file=file,
                          location=where)
    return out


def _check_shape(value: dict, shape: dict, *, where: str, file) -> dict:
    """A dict-valued field whose keys and value types are those of ``shape`` (an example dict,
    e.g. a Cycles preset): unknown keys and wrong types are errors; missing keys are allowed."""
    out = {}
    for k, v in value.items():
        if k not in shape:
            raise ConfigError(_unknown(k, shape), file=file, location=f"{where}.{k}")
        ref = shape[k]
        if isinstance(ref, dict):
            out[k] = _check_shape(v, ref, where=f"{where}.{k}", file=file) \
                if isinstance(v, dict) else _check_value(v, dict, where=f"{where}.{k}", file=file)
        else:
            out[k] = _check_value(v, type(ref), where=f"{where}.{k}", file=file)
    return out


def check_table(cls, table: dict, *, file, where: str, partial: bool = True,
                choices: dict | None = None, shapes: dict | None = None,
                refused: dict | None = None) -> dict:
    """Validate a TOML table against the fields of dataclass ``cls`` → {field: checked value}.

    ``partial``: keys may be missing (they keep their defaults); otherwise every field must be
    there (a recorded config). ``choices``: {field: allowed values}; ``shapes``: {field: example
    dict} for dict-valued fields; ``refused``: {field: why} for fields a file may not set (they
    are derived from others)."""
    if not isinstance(table, dict):
        raise ConfigError(f"expected a table, got {_tname(table)}", file=file, location=where)
    hints = _hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    refused = refused or {}
    out = {}
    for key, value in table.items():
        loc = f"{where}.{key}" if where else key
        if key in refused:
            raise ConfigError(refused[key], file=file, location=loc)
        if key not in hints or key not in names:
            raise ConfigError(_unknown(key, [n for n in names if n not in refused]), file=file,
                              location=loc)
        out[key] = _check_value(value, hints[key], where=loc, file=file,
                                choices=(choices or {}).get(key), shape=(shapes or {}).get(key))
    if not partial:
        missing = [n for n in names if n not in out and n not in refused]
        if missing:
            raise ConfigError(f"missing key(s) {', '.join(missing)}", file=file, location=where)
    return out


def from_table(cls, table: dict):
    """A checked table → an instance of dataclass ``cls``, nested dataclass fields built from
    their sub-tables; missing keys take the defaults."""
    hints = _hints(cls)
    kwargs = {}
    for key, value in table.items():
        kind = hints[key]
        if typing.get_origin(kind) in (typing.Union, types.UnionType):
            kind = next(a for a in typing.get_args(kind) if a is not type(None))
        kwargs[key] = from_table(kind, value) if dataclasses.is_dataclass(kind) and \
            isinstance(value, dict) else value
    return cls(**kwargs)


def to_table(obj) -> dict:
    """A dataclass (or dict) → a TOML-ready dict: ``None`` values left out (TOML has no null;
    an absent key reads back as the default)."""
    d = dataclasses.asdict(obj) if dataclasses.is_dataclass(obj) else dict(obj)

    def clean(v):
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items() if x is not None}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v
    return clean(d)


_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k)


def _scalar(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_scalar(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_scalar(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def dumps(tables: dict, comments: dict | None = None) -> str:
    """{table name: dict} → TOML text; nested dicts become sub-tables (``[render.cycles]``).
    ``comments``: {table name: lines} written (as ``# ...``) at the end of that table."""
    lines: list[str] = []
    comments = comments or {}

    def emit(name: str, table: dict):
        lines.append(f"[{name}]")
        subs = [(k, v) for k, v in table.items() if isinstance(v, dict)]
        lines.extend(f"{_key(k)} = {_scalar(v)}" for k, v in table.items()
                     if not isinstance(v, dict))
        lines.extend(f"# {c}" if c else "#" for c in comments.get(name, ()))
        for k, v in subs:
            lines.append("")
            emit(f"{name}.{_key(k)}", v)

    for i, (name, table) in enumerate(tables.items()):
        if i:
            lines.append("")
        emit(name, table)
    return "\n".join(lines) + "\n"


def explicit(ctx, name: str) -> bool:
    """Whether option ``name`` was given on the command line (or through its environment
    variable), not left at its default."""
    import click
    src = ctx.get_parameter_source(name)
    return src in (click.core.ParameterSource.COMMANDLINE, click.core.ParameterSource.ENVIRONMENT,
                   click.core.ParameterSource.PROMPT)


def set_path(table: dict, dotted: str, value) -> None:
    """``table["a"]["b"] = value`` for ``dotted`` = ``"a.b"``."""
    *head, last = dotted.split(".")
    for k in head:
        table = table.setdefault(k, {})
    table[last] = value


def merge(base: dict, top: dict, resets: dict | None = None) -> dict:
    """``top`` over ``base``, nested tables merged key by key. ``resets``: {key: [keys]} — when
    ``top`` sets ``key`` (and not the dependent key), the dependent keys of ``base`` are dropped
    (they were derived from the value ``top`` replaces)."""
    out = copy.deepcopy(base)
    for key, deps in (resets or {}).items():
        if key in top:
            for dep in deps:
                if dep not in top:
                    out.pop(dep, None)
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def options_table(ctx, params: dict, options: dict) -> dict:
    """The config keys set by the options given explicitly: ``options`` maps an option's name to
    a dotted key, or to (dotted key, function of the value)."""
    table: dict = {}
    for name, target in options.items():
        if not explicit(ctx, name):
            continue
        key, fn = (target, None) if isinstance(target, str) else target
        value = params[name]
        if isinstance(value, tuple):
            value = list(value)
        set_path(table, key, fn(value) if fn else value)
    return table


def recorded_config(dataset, stage: str) -> tuple[dict, Path]:
    """The ``config[stage]`` a dataset's dataset.json records → (config, dataset.json path);
    DatasetError when there is none."""
    from gcdts.dataset.store import open_dataset
    ds = open_dataset(dataset)
    path = Path(dataset) / "dataset.json"
    rec = ds.info.get("config", {}).get(stage)
    if not rec:
        raise DatasetError(f"records no {stage} config (nothing to replay with --like)", file=path)
    return rec, path


# ----------------------------------------------------------------------------- render

def _render_choices() -> dict:
    from gcdts.render.config import GARMENT_TEXTURES, QUALITY
    return {"quality": tuple(QUALITY), "garment_texture": GARMENT_TEXTURES}


def _render_shapes() -> dict:
    from gcdts.render.config import QUALITY
    return {"cycles": QUALITY["fast"]}


# Derived from other settings when the config is built, so a file does not set them.
RENDER_DERIVED = {
    "user_textures": "user_textures is scanned from user_texture_dirs; set that instead",
    "body_textures": "body_textures is scanned from body_texture_dirs; set that instead",
}
# A layer that sets the key resets what lower layers derived from it.
RENDER_RESETS = {"user_texture_dirs": ["user_textures"], "body_texture_dirs": ["body_textures"]}
# Keys holding folders/files; relative ones are taken from the layer's base folder.
RENDER_DIRS = ("user_texture_dirs", "body_texture_dirs", "body_dirs")


def _rgb(text):
    parts = [float(x) for x in text.split(",")]
    if len(parts) != 3:
        import click
        raise click.BadParameter("expected R,G,B (linear, e.g. 1,1,1)", param_hint="--background")
    return parts


# ``gcdts render`` option → RenderConfig key (dotted into [render.cycles] for --spp).
RENDER_OPTIONS = {
    "resolution": "resolution", "seed": "seed", "quality": "quality", "spp": "cycles.samples",
    "lighting": "lighting", "camera_rig": "camera_rig", "background": ("background", _rgb),
    "textures": "user_texture_dirs", "no_builtin_fabrics": ("builtin_fabrics", lambda v: not v),
    "user_fabric_prob": "user_fabric_prob", "body_textures": "body_texture_dirs",
    "body_dirs": "body_dirs", "usd": "usd", "garment_texture": "garment_texture",
    "texture_cache": "texture_cache",
}


def _resolve_template(name: str, kind: str, base: Path | None) -> str:
    from gcdts.render.template import find_template
    p = Path(name)
    if base is not None and (p.suffix == ".toml" or os.sep in name) and not p.is_absolute():
        name = str(base / p)
    return str(find_template(name, kind).resolve())


def _render_paths(table: dict, base: Path | None) -> dict:
    """Template names → absolute template files, relative folders → absolute (against ``base``,
    the config file's folder; the working directory for options)."""
    out = dict(table)

    def absolute(p: str) -> str:
        q = Path(p).expanduser()
        return str((q if q.is_absolute() or base is None else base / q).resolve())

    if "lighting" in out:
        out["lighting"] = [_resolve_template(t, "lighting", base) for t in out["lighting"]]
    if out.get("camera_rig"):
        out["camera_rig"] = _resolve_template(out["camera_rig"], "camera", base)
    for k in RENDER_DIRS:
        if k in out:
            out[k] = [absolute(p) for p in out[k]]
    if out.get("texture_cache"):
        out["texture_cache"] = absolute(out["texture_cache"])
    return out


def render_file_table(path) -> dict:
    """The checked ``[render]`` table of a run.toml, paths resolved against its folder."""
    from gcdts.render.config import RenderConfig
    path = Path(path)
    table = section(load_toml(path), "render", path)
    checked = check_table(RenderConfig, table, file=path, where="render",
                          choices=_render_choices(), shapes=_render_shapes(),
                          refused=RENDER_DERIVED)
    return _render_paths(checked, path.resolve().parent)


def render_recorded_table(dataset) -> tuple[dict, dict, Path]:
    """The render settings a dataset records, checked as a complete RenderConfig → (table,
    recorded templates, dataset.json path)."""
    from gcdts.render.batch import ADDED_DEFAULTS
    from gcdts.render.config import QUALITY, RenderConfig
    rec, path = recorded_config(dataset, "render")
    settings = rec.get("settings") if isinstance(rec, dict) else None
    if not isinstance(settings, dict):
        raise DatasetError("records a render config in an older or other format (no "
                           "config.render.settings; keys: "
                           f"{', '.join(rec) if isinstance(rec, dict) else type(rec).__name__}); "
                           "--like needs a dataset rendered by this gcdts", file=path)
    settings = {**{k: v for k, v in ADDED_DEFAULTS.items() if k not in settings}, **settings}
    try:
        table = check_table(RenderConfig, settings, file=path, where="config.render.settings",
                            partial=False, choices=_render_choices(), shapes=_render_shapes())
    except ConfigError as exc:
        raise DatasetError(f"{exc.message} (recorded by another gcdts version?)", file=path,
                           location=exc.location) from None
    # Kept as what differs from the preset, so a --quality given with --like works as it does
    # alone (the preset, with the recorded changes to it).
    table["cycles"] = _changed(QUALITY[table["quality"]], table["cycles"])
    return table, rec.get("templates", {}), path


def build_render_config(table: dict, *, file=None):
    """A checked, path-resolved render table → RenderConfig: Cycles settings from the quality
    preset with ``cycles`` over it, every built-in lighting template when none is named, the
    texture folders scanned."""
    from gcdts.render.config import QUALITY, RenderConfig
    from gcdts.render.template import builtin_templates, find_template
    from gcdts.textures.library import scan_user_dir
    from gcdts.textures.skin import scan_body_maps

    t = copy.deepcopy(table)
    quality = t.get("quality", "fast")
    t["cycles"] = merge(QUALITY[quality], t.get("cycles", {}))
    if not t.get("lighting"):
        t["lighting"] = [str(p) for p in builtin_templates("lighting")]
    if not t.get("camera_rig"):
        t["camera_rig"] = str(find_template("camera", "camera").resolve())
    if "user_textures" not in t:
        t["user_textures"] = [s.to_dict() for d in t.get("user_texture_dirs", [])
                              for s in scan_user_dir(d)]
    if "body_textures" not in t:
        maps: dict[str, list[str]] = {}
        for d in t.get("body_texture_dirs", []):
            for layout, found in scan_body_maps(d).items():
                maps.setdefault(layout, []).extend(found)
        t["body_textures"] = maps
    return from_table(RenderConfig, t)


def render_config(ctx, params: dict, *, config_file=None, like=None):
    """The RenderConfig of one ``gcdts render`` call: the options given explicitly over the
    config file (or the config dataset ``like`` records) over the defaults. With ``like``, the
    lighting and camera templates must still hold what the dataset recorded."""
    if config_file and like:
        raise ConfigError("--config and --like are exclusive (one config source)")
    base: dict = {}
    templates = None
    if config_file:
        base = render_file_table(config_file)
    elif like:
        base, templates, like_file = render_recorded_table(like)
    cli = _render_paths(options_table(ctx, params, RENDER_OPTIONS), None)
    if templates is not None:
        # Recorded template files that moved (another clone or machine): the template of the
        # same file name in the template folders, when it holds what the dataset records.
        if "lighting" not in cli:
            base["lighting"] = [_relocate(p, templates, like_file) for p in base["lighting"]]
        if "camera_rig" not in cli:
            base["camera_rig"] = _relocate(base["camera_rig"], templates, like_file)
    return build_render_config(merge(base, cli, RENDER_RESETS))


def _template_content(path) -> dict | None:
    from gcdts.render.template import TemplateError, load_template
    try:
        return {k: v for k, v in load_template(path).to_config().items() if k != "path"}
    except TemplateError:
        return None


def _relocate(path: str, recorded: dict, like_file: Path) -> str:
    """``path``, or the template of the same file name in the template folders, whichever holds
    the content ``recorded`` (dataset.json's ``templates``) has for it; ConfigError if neither."""
    from gcdts.render.template import template_dirs
    want = recorded.get(path)
    if want is None:
        raise ConfigError(f"records no content for template {path}; --like cannot check it is "
                          "the same", file=like_file)
    if "error" in want:
        return path                # invalid when recorded: its samples failed, and will again
    want = {k: v for k, v in want.items() if k != "path"}
    if _template_content(path) == want:
        return path
    for d in template_dirs():
        cand = d / Path(path).name
        if cand.is_file() and _template_content(cand) == want:
            return str(cand.resolve())
    raise ConfigError(f"template {path} is not the one {like_file} records (changed or missing "
                      "since that dataset was rendered, and no template of that name in "
                      f"{', '.join(map(str, template_dirs()))} holds it); --like replays only the "
                      "same settings", file=path)


def _changed(base: dict, new: dict) -> dict:
    """The keys of ``new`` whose values differ from ``base`` (nested dicts compared key by key)."""
    out = {}
    for k, v in new.items():
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            sub = _changed(base[k], v)
            if sub:
                out[k] = sub
        elif k not in base or base[k] != v:
            out[k] = v
    return out


def render_toml(config) -> str:
    """A RenderConfig as a run.toml ``[render]`` table (the derived, scanned keys left out)."""
    from gcdts.render.config import QUALITY
    table = {k: v for k, v in to_table(config).items() if k not in RENDER_DERIVED}
    # Only what differs from the quality preset, so editing ``quality`` keeps its meaning.
    table["cycles"] = _changed(QUALITY[config.quality], table["cycles"])
    notes = ["Precedence: command-line options > this file > defaults (docs/render.md).",
             f"[render.cycles]: the keys that differ from the {config.quality!r} preset; any "
             f"of {', '.join(QUALITY[config.quality])}."]
    if config.background is None:
        notes.append("background = [R, G, B] (linear) overrides the templates' background.")
    return dumps({"render": table}, comments={"render": notes})


# ----------------------------------------------------------------------------- drape

def _default_recipes() -> list:
    from gcdts.drape.pipeline import DEFAULT_RECIPES
    return list(DEFAULT_RECIPES)


@dataclass
class DrapeConfig:
    """What ``gcdts drape`` drapes with (recorded whole in ``dataset.json``, ``config.drape``).
    ``solver``: NewtonConfig fields applied to every recipe (a recipe's own fields win)."""

    body: str = "auto"                   # a body mesh for every garment, or "auto"
    body_dirs: list[str] = field(default_factory=list)
    spacing: float = 1.0                 # box-mesh edge length, cm
    use_sample_boxmesh: bool = True      # a GCD sample folder's own _boxmesh.ply when it has one
    solver: dict = field(default_factory=dict)
    keep_failed: bool = False
    fallback: bool = True
    recipes: list[str] = field(default_factory=_default_recipes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _check_drape(table: dict, *, file, where: str, partial: bool) -> dict:
    from gcdts.drape.newton_solver import SETTLE_RULES, NewtonConfig
    from gcdts.drape.pipeline import RECIPES
    out = check_table(DrapeConfig, table, file=file, where=where, partial=partial,
                      choices={"recipes": tuple(RECIPES)})
    if "recipes" in out and not out["recipes"]:
        raise ConfigError("recipes is empty; name at least one of " + ", ".join(RECIPES),
                          file=file, location=f"{where}.recipes")
    if "solver" in out:
        out["solver"] = check_table(NewtonConfig, out["solver"], file=file,
                                    where=f"{where}.solver",
                                    choices={"settle_rule": SETTLE_RULES,
                                             "solver": ("style3d", "vbd")})
    return out


def _drape_paths(table: dict, base: Path) -> dict:
    out = dict(table)
    if out.get("body") not in (None, "auto") and not Path(out["body"]).expanduser().is_absolute():
        out["body"] = str((base / out["body"]).resolve())
    if "body_dirs" in out:
        out["body_dirs"] = [p if Path(p).expanduser().is_absolute() else str((base / p).resolve())
                            for p in out["body_dirs"]]
    return out


def drape_file_table(path) -> dict:
    """The checked ``[drape]`` table of a run.toml, paths resolved against its folder."""
    path = Path(path)
    table = section(load_toml(path), "drape", path)
    return _drape_paths(_check_drape(table, file=path, where="drape", partial=True),
                        path.resolve().parent)


def drape_recorded_table(dataset) -> dict:
    rec, path = recorded_config(dataset, "drape")
    try:
        return _check_drape(rec, file=path, where="config.drape", partial=False)
    except ConfigError as exc:
        raise DatasetError(f"{exc.message} (recorded by another gcdts version?)", file=path,
                           location=exc.location) from None


def _solver_items(items) -> dict:
    from gcdts.cli.drape import parse_solver_set
    return parse_solver_set(items)


# ``gcdts drape`` option → DrapeConfig key.
DRAPE_OPTIONS = {
    "body": "body", "body_dirs": "body_dirs", "spacing": "spacing",
    "rebuild_boxmesh": ("use_sample_boxmesh", lambda v: not v), "keep_failed": "keep_failed",
    "fallback": "fallback", "recipes": "recipes", "solver_set": ("solver", _solver_items),
    "max_frames": "solver.max_frames", "device": "solver.device",
}


def drape_config(ctx, params: dict, *, config_file=None, like=None) -> DrapeConfig:
    """The DrapeConfig of one ``gcdts drape`` call: explicit options > file / ``like`` >
    defaults. ``--solver-set`` keys and ``--max-frames`` go over the file's ``[drape.solver]``
    key by key."""
    if config_file and like:
        raise ConfigError("--config and --like are exclusive (one config source)")
    base = drape_file_table(config_file) if config_file else \
        drape_recorded_table(like) if like else {}
    cli = options_table(ctx, params, DRAPE_OPTIONS)
    if cli.get("solver", {}).get("max_frames") == 0:
        cli["solver"].pop("max_frames")             # --max-frames 0: the default, as before
    return from_table(DrapeConfig, merge(base, cli))


def drape_toml(config: DrapeConfig) -> str:
    from gcdts.drape.newton_solver import NewtonConfig
    defaults = to_table(NewtonConfig())
    return dumps({"drape": to_table(config)}, comments={"drape": [
        "Precedence: command-line options > this file > defaults (docs/draping.md)."],
        "drape.solver": [
        "Any NewtonConfig field may be set here (a recipe's own settings win); defaults:",
        *(f"{k} = {_scalar(v)}" for k, v in defaults.items())]})
