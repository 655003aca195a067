"""The bad-input corpus: broken garments, bodies, textures, templates and datasets, built at run
time from the real data in ``../shared/data`` (nothing copied into the repository), each run
through every command it applies to.

One definition for ``tests/test_bad_inputs.py`` (one parametrized case per broken input and
command) and ``tools/bench_reliability.py`` (the reliability table). A case passes when the
command

- exits non-zero without a traceback,
- names the broken file (and the sample, where there is one) and says what is wrong,
- processes every other sample of the batch (the command's own record of them: manifest,
  validate's count, the export log, check-dataset's listing),
- changes nothing it was given as input and no sample written before (their hashes).

Layout of a batch: copies of a good GCD sample (:data:`GARMENT_GOOD`) and of one to break
(:data:`BAD`), or a three-sample dataset (the same samples mock-rendered at
:data:`SIZE`² and annotated) with the broken file in sample :data:`BAD`.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

# the three smallest of the five real samples (rand_0AAY3NQH8J has 4x their vertices)
GOOD = ("rand_0YN1FIW5GU", "rand_3MX8P0MTR6")
BAD = "rand_2CU0AIB2VI"
GARMENT_GOOD = GOOD[:1]     # the good sample beside the broken one in garment batches (each
                            # sample costs validate ~1 s: reading its body)
SIZE = 48          # mock-render resolution of the dataset cases (at 32² QA flags rand_2CU0AIB2VI)
REPO = Path(__file__).resolve().parents[2]


def shared_data() -> Path:
    """Where the real data is: ``$GCDTS_SHARED_DATA`` or ``../shared/data`` beside the clone."""
    return Path(os.environ.get("GCDTS_SHARED_DATA", REPO.parent / "shared" / "data"))


# --------------------------------------------------------------------------------- the batch

@dataclass
class Prepared:
    """One case, ready to run: ``argv`` of ``program`` (``gcdts`` or ``reweaver``), the broken
    file and sample, the samples that must still be processed, what the message must say."""
    program: str
    argv: list[str]
    bad_file: Path
    bad_sample: str | None
    good: list[str] | None                  # None: every sample not failing on bad_file
    expect: list[str]                       # lower-case substrings of the message
    out: Path | None = None                 # the dataset / report / export the command writes
    protected: dict[str, str] = field(default_factory=dict)   # path -> sha256 before the run


@dataclass
class Outcome:
    case: str
    ok: bool
    problems: list[str]
    exit_code: int | None
    output: str
    seconds: float


class Workspace:
    """Builds the inputs of the cases under ``root``: the three-sample mock-rendered, annotated
    dataset once (copied per case), the broken copies per case."""

    def __init__(self, root: Path, data: Path | None = None):
        self.root = Path(root)
        self.data = Path(data) if data is not None else shared_data()
        self.samples = self.data / "gcd" / "samples"
        self._base: Path | None = None
        self._n = 0

    def fresh(self, name: str) -> Path:
        self._n += 1
        d = self.root / f"{self._n:03d}_{re.sub(r'[^A-Za-z0-9_.-]', '_', name)}"
        d.mkdir(parents=True)
        return d

    def garments(self, where: Path, good=None) -> tuple[Path, Path]:
        """``where/garments``: copies of the good samples and of the one to break (writable;
        the batch readers do not follow symlinked folders)."""
        g = where / "garments"
        g.mkdir()
        for sid in (*(GARMENT_GOOD if good is None else good), BAD):
            shutil.copytree(self.samples / sid, g / sid)
            for p in [g / sid, *(g / sid).iterdir()]:
                p.chmod(0o755 if p.is_dir() else 0o644)
        return g, g / BAD

    def base_dataset(self) -> Path:
        if self._base is None:
            from gcdts.annotate.batch import Settings, annotate_dataset
            from gcdts.testing.fake_render import fake_rendered_dataset, write_stats
            base = self.root / "_base" / "ds"
            fake_rendered_dataset([self.samples / s for s in (*GOOD, BAD)], base, size=SIZE)
            summary, _ = annotate_dataset(base, Settings(seed=0))
            if summary.failed:
                raise RuntimeError(f"base dataset: annotate failed {summary.failed}")
            write_stats(base)
            self._base = base
        return self._base

    def dataset(self, where: Path) -> Path:
        ds = where / "ds"
        shutil.copytree(self.base_dataset(), ds, symlinks=True)
        return ds


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _snapshot(*roots: Path, skip: Callable[[Path], bool] = lambda p: False) -> dict[str, str]:
    out = {}
    for root in roots:
        for p in sorted(Path(root).rglob("*")):
            if p.is_file() and not skip(p):
                out[str(p)] = _sha(p)
    return out


def _truncate(path: Path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[:max(1, int(len(data) * keep))])


# --------------------------------------------------------------------------- broken inputs
# A breaker takes (workspace, case folder, command) and returns the Prepared case. Each builds
# the batch the command reads, then breaks one file in it.

def _spec_path(bad: Path) -> Path:
    return bad / f"{BAD}_specification.json"


def _edit_spec(bad: Path, edit: Callable[[dict], None]) -> Path:
    p = _spec_path(bad)
    spec = json.loads(p.read_text())
    edit(spec)
    p.write_text(json.dumps(spec))
    return p


def _first_panel(spec: dict) -> tuple[str, dict]:
    name = sorted(spec["pattern"]["panels"])[0]
    return name, spec["pattern"]["panels"][name]


def _garment_case(ws: Workspace, where: Path, command: str, bad_file: Path, expect: list[str],
                  garments: Path) -> Prepared:
    """The argv of ``command`` over the garment batch ``garments``."""
    good = list(GARMENT_GOOD)
    out = where / "out"
    if command == "validate":
        argv = ["validate", str(garments)]
    elif command == "inspect":
        argv, good = ["inspect", str(garments / BAD)], []
    elif command == "annotate":
        argv = ["annotate", "--garments", str(garments), "--out", str(out)]
    elif command == "drape":
        # the broken garment alone (a good one would be simulated: minutes)
        argv, good = ["drape", str(garments / BAD), "--out", str(out), "--timeout", "120"], []
    elif command == "render":
        argv = ["render", "--garments", str(garments), "--out", str(out), "--resolution", "24",
                "--spp", "2", "--garment-texture", "gcd", "--texture-cache",
                str(ws.root / "_texture_cache")]
    else:
        raise ValueError(command)
    return Prepared("gcdts", argv, bad_file, BAD, good, expect, out, _snapshot(garments))


def garment_breaker(mutate: Callable[[Path], tuple[Path, list[str]]]):
    def build(ws: Workspace, where: Path, command: str) -> Prepared:
        garments, bad = ws.garments(where)
        bad_file, expect = mutate(bad)
        return _garment_case(ws, where, command, bad_file, expect, garments)
    return build


def _spec_truncated(bad):
    p = _spec_path(bad)
    _truncate(p)
    return p, ["invalid json"]


def _panel_missing_edge(bad):
    name = {}

    def edit(spec):
        name["p"], panel = _first_panel(spec)
        del panel["edges"][-1]
    p = _edit_spec(bad, edit)
    return p, [name["p"], "edge"]


def _panel_self_crossing(bad):
    name = {}

    def edit(spec):
        panels = spec["pattern"]["panels"]
        # the first panel with 4+ corners: two neighbouring corners swapped make a bow-tie
        name["p"] = next(n for n in sorted(panels) if len(panels[n]["vertices"]) >= 4)
        v = panels[name["p"]]["vertices"]
        v[1], v[2] = v[2], v[1]
    p = _edit_spec(bad, edit)
    return p, [name["p"], "cross"]


def _unknown_stitch_panel(bad):
    def edit(spec):
        spec["pattern"]["stitches"][0][0]["panel"] = "no_such_panel"
    return _edit_spec(bad, edit), ["no_such_panel"]


def _sim_missing(bad):
    p = bad / f"{BAD}_sim.ply"
    p.unlink()
    return p, ["missing"]


def _segmentation_short(bad):
    p = bad / f"{BAD}_sim_segmentation.txt"
    lines = p.read_text().splitlines()
    p.write_text("\n".join(lines[:-100]) + "\n")
    return p, ["vertices"]


def _sim_ply_truncated(bad):
    p = bad / f"{BAD}_sim.ply"
    _truncate(p, 0.6)
    return p, ["_sim.ply"]


def _garment_texture_truncated(bad):
    p = bad / f"{BAD}_texture.png"
    _truncate(p)
    return p, ["_texture.png"]


def _garment_texture_wrong_size(bad):
    from PIL import Image
    p = bad / f"{BAD}_texture.png"
    im = Image.open(p)
    im.resize((im.width, max(8, im.height // 3))).save(p)
    return p, ["_texture.png"]


def _body_path(bad: Path) -> Path:
    return next(bad.glob("*_apart.obj"))


def _body_truncated(bad):
    p = _body_path(bad)
    text = p.read_text()
    first = text.index("\nf ")
    cut = text.index("\nf ", first + (len(text) - first) // 2) + 5   # in a face line half-way
    p.write_text(text[:cut])
    return p, [p.name, "face line"]


def _drape_torn_body(ws: Workspace, where: Path, command: str) -> Prepared:
    """``gcdts drape SPEC --body TORN.obj``: the body OBJ cut in its vertex list."""
    body = where / "torn_body.obj"
    text = (ws.data / "garmentcode" / "bodies" / "mean_all.obj").read_text()
    body.write_text(text[:text.index("\nv ", len(text) // 4) + 9])
    spec = ws.data / "garmentcode" / "specs" / "flare_skirt_specification.json"
    out = where / "out"
    return Prepared("gcdts", ["drape", str(spec), "--body", str(body), "--out", str(out),
                              "--timeout", "120"], body, None, [], ["cut short"], out, {})


def _body_cut_in_vertices(bad):
    p = _body_path(bad)
    text = p.read_text()
    p.write_text(text[:text.index("\nv ", len(text) // 4) + 9])     # inside a vertex line
    return p, [p.name, "cut short"]


def _body_nan(bad):
    p = _body_path(bad)
    lines = p.read_text().splitlines()
    i = next(i for i, ln in enumerate(lines) if ln.startswith("v "))
    lines[i] = "v nan nan nan"
    p.write_text("\n".join(lines) + "\n")
    return p, [p.name, "non-finite"]


def _body_in_cm(bad):
    p = _body_path(bad)
    out = []
    for ln in p.read_text().splitlines():
        if ln.startswith("v "):
            x, y, z = (float(t) * 100.0 for t in ln.split()[1:4])
            ln = f"v {x:.6f} {y:.6f} {z:.6f}"
        out.append(ln)
    p.write_text("\n".join(out) + "\n")
    return p, [p.name, "height", "metres"]


def _measurements_missing(bad):
    p = bad / f"{BAD}_body_measurements.yaml"
    p.unlink()
    return p, ["missing"]


def _measurements_not_yaml(bad):
    p = bad / f"{BAD}_body_measurements.yaml"
    p.write_text("body: [unclosed\n  height: 170\n")
    return p, ["yaml"]


# ------------------------------------------------------------------------------- datasets

def _dataset_case(ws: Workspace, where: Path, command: str, mutate) -> Prepared:
    ds = ws.dataset(where)
    before = _snapshot(ds / "samples")
    bad_file, bad_sample, expect, whole = mutate(ds)
    # what must survive untouched: every good sample's files as they were
    protected = {p: h for p, h in before.items()
                 if not any(f"/samples/{s}/" in p for s in (bad_sample,) if s)}
    good = [] if whole else [s for s in (*GOOD, BAD) if s != bad_sample]
    out = where / "out"
    if command == "annotate":
        argv = ["annotate", str(ds)]
    elif command == "qa":
        argv = ["qa", str(ds), "--workers", "1", "--out", str(out)]
    elif command == "export":
        argv = ["export", str(ds), "--layout", "reweaver-reference", "--out", str(out),
                "--split", "all"]
    elif command == "check-dataset":
        return Prepared("reweaver", ["check-dataset", str(ds), "--preset", "tiny"], bad_file,
                        bad_sample, good, expect, None, protected)
    elif command == "train":
        return Prepared("reweaver", ["-q", "train", "--data", str(ds), "--preset", "tiny",
                                     "--out", str(out), "--steps", "1", "--no-progress",
                                     "--threads", "1", "--train-split", "all", "--val-split",
                                     "all"], bad_file, bad_sample, [], expect, None, protected)
    elif command == "render":
        argv = ["render", "--garments", str(ws.samples / GOOD[0]), "--out", str(ds),
                "--resolution", "64", "--spp", "2"]
        good = []
    else:
        raise ValueError(command)
    return Prepared("gcdts", argv, bad_file, bad_sample, good, expect, out, protected)


def dataset_breaker(mutate):
    def build(ws: Workspace, where: Path, command: str) -> Prepared:
        return _dataset_case(ws, where, command, mutate)
    return build


def _ds_json_truncated(ds):
    p = ds / "dataset.json"
    _truncate(p)
    return p, None, ["invalid json"], True


def _manifest_line_not_json(ds):
    p = ds / "manifest.jsonl"
    lines = p.read_text().splitlines()
    # the bad sample's annotate record becomes garbage (a disk error, a hand edit)
    i = max(i for i, ln in enumerate(lines) if f'"{BAD}"' in ln and '"annotate"' in ln)
    lines[i] = "{this is not json"
    p.write_text("\n".join(lines) + "\n")
    return p, BAD, [f"line {i + 1} is not json"], False


def _sample_id_escapes(ds):
    p = ds / "splits.json"
    splits = json.loads(p.read_text())
    splits["train"] = ["../../outside", *splits.get("train", [])]
    p.write_text(json.dumps(splits))
    return p, None, ["../../outside"], True


def _depth_missing(ds):
    p = ds / "samples" / BAD / "views" / "front_depth.exr"
    p.unlink()
    return p, BAD, ["front_depth.exr"], False


def _splits_truncated(ds):
    p = ds / "splits.json"
    _truncate(p)
    return p, None, ["invalid json"], True


def _view_missing(ds):
    p = ds / "samples" / BAD / "views" / "front.png"
    p.unlink()
    return p, BAD, ["front.png"], False


def _cameras_truncated(ds):
    p = ds / "samples" / BAD / "cameras.json"
    _truncate(p)
    return p, BAD, ["cameras.json"], False


def _annotation_npz_truncated(ds):
    p = ds / "samples" / BAD / "annotation.npz"
    _truncate(p)
    return p, BAD, ["annotation.npz"], False


def _garment_ply_truncated(ds):
    p = ds / "samples" / BAD / "garment.ply"
    _truncate(p, 0.7)
    return p, BAD, ["garment.ply"], False


def _config_mismatch(ds):
    # the dataset was rendered at SIZE²; rendering more into it at 64² without --force-config
    return ds / "dataset.json", None, ["resolution"], True


# ---------------------------------------------------------------------- templates, textures

def _bad_camera_rig(ws: Workspace, where: Path, command: str) -> Prepared:
    src = REPO / "render_templates" / "camera.toml"
    rig = where / "rig.toml"
    rig.write_text(src.read_text() + "\nno_such_key = 3\n")
    garments, _ = ws.garments(where)
    out = where / "out"
    argv = ["render", "--garments", str(garments), "--out", str(out), "--camera-rig", str(rig)]
    return Prepared("gcdts", argv, rig, None, [], ["no_such_key"], out, {})


def _bad_lighting(ws: Workspace, where: Path, command: str) -> Prepared:
    light = where / "broken_light.toml"
    light.write_text("[light\nkind = 'area'\n")            # TOML syntax error
    garments, _ = ws.garments(where)
    out = where / "out"
    argv = ["render", "--garments", str(garments), "--out", str(out), "--lighting", str(light)]
    return Prepared("gcdts", argv, light, None, [], ["broken_light.toml"], out, {})


def _bad_thresholds(ws: Workspace, where: Path, command: str) -> Prepared:
    ds = ws.dataset(where)
    t = where / "thresholds.toml"
    t.write_text("no_such_threshold = 0.5\n")
    return Prepared("gcdts", ["qa", str(ds), "--thresholds", str(t), "--out", str(where / "out")],
                    t, None, [], ["no_such_threshold"], where / "out", _snapshot(ds / "samples"))


def _torn_user_fabric(ws: Workspace, where: Path, command: str) -> Prepared:
    """Two user fabric sets, one of them a truncated PNG: the samples that draw it fail naming
    it, the others render. Which draws which is the dataset seed's choice: with seed 2 one of
    the three samples draws the torn set (seeds 0 and 1 give all three the same one)."""
    import numpy as np
    from PIL import Image
    fabrics = where / "fabrics"
    rgb = (np.random.default_rng(0).random((64, 64, 3)) * 255).astype(np.uint8)
    for name in ("weave", "torn"):
        (fabrics / name).mkdir(parents=True)
        Image.fromarray(rgb).save(fabrics / name / f"{name}_Color.png")
    torn = fabrics / "torn" / "torn_Color.png"
    _truncate(torn)
    garments, _ = ws.garments(where, good=GOOD)
    out = where / "out"
    argv = ["render", "--garments", str(garments), "--out", str(out), "--resolution", "24",
            "--spp", "2", "--seed", "2", "--textures", str(fabrics), "--no-builtin-fabrics",
            "--texture-cache",
            str(ws.root / "_texture_cache")]
    return Prepared("gcdts", argv, torn, None, None, ["fabric albedo map"], out,
                    _snapshot(garments))


# ------------------------------------------------------------------------------- the corpus

@dataclass(frozen=True)
class BadInput:
    name: str                 # kind/what, e.g. "garment/spec_truncated"
    what: str                 # one line: what is broken
    build: Callable[[Workspace, Path, str], Prepared]
    commands: tuple[str, ...]           # the first: the cheapest that runs a whole batch
    blender: tuple[str, ...] = ()       # commands that need bpy for this input
    known: tuple[tuple[str, str], ...] = ()   # (command, why it does not pass yet): xfail


# gcdts/cli/drape.py prints "FAIL <id>: <type>: <message>" without the error's file (render
# appends " [<file>]"); that file belongs to the executor work of issue 17, not to this corpus.

BAD_INPUTS: tuple[BadInput, ...] = (
    BadInput("garment/spec_truncated", "specification JSON cut in half",
             garment_breaker(_spec_truncated),
             ("annotate", "validate", "inspect", "render", "drape"), ("render",)),
    BadInput("garment/panel_missing_edge", "a panel's last edge removed (open loop)",
             garment_breaker(_panel_missing_edge), ("annotate", "validate", "inspect")),
    BadInput("garment/panel_self_crossing", "two corners of a panel swapped (bow-tie)",
             garment_breaker(_panel_self_crossing), ("annotate", "validate")),
    BadInput("garment/unknown_stitch_panel", "a stitch names a panel that does not exist",
             garment_breaker(_unknown_stitch_panel), ("annotate", "validate", "inspect")),
    BadInput("garment/sim_missing", "the draped mesh _sim.ply missing",
             garment_breaker(_sim_missing), ("annotate", "render"), ("render",)),
    BadInput("garment/sim_truncated", "the draped mesh _sim.ply truncated",
             garment_breaker(_sim_ply_truncated), ("annotate", "validate", "inspect")),
    BadInput("garment/segmentation_short", "segmentation 100 lines shorter than the PLY",
             garment_breaker(_segmentation_short), ("annotate", "validate", "inspect")),
    BadInput("texture/garment_texture_truncated", "the sample's _texture.png truncated",
             garment_breaker(_garment_texture_truncated), ("validate", "render"), ("render",)),
    BadInput("texture/garment_texture_wrong_size", "the sample's _texture.png squashed to 1/3",
             garment_breaker(_garment_texture_wrong_size), ("validate", "render"), ("render",)),
    BadInput("texture/user_fabric_truncated", "a --textures fabric set whose PNG is truncated",
             _torn_user_fabric, ("render",), ("render",)),
    BadInput("body/obj_truncated", "the body OBJ cut half-way through its faces",
             garment_breaker(_body_truncated), ("validate", "inspect")),
    BadInput("body/obj_cut_in_vertices", "the body OBJ cut inside its vertex list",
             garment_breaker(_body_cut_in_vertices), ("validate", "inspect")),
    BadInput("body/drape_body_truncated", "gcdts drape --body: an OBJ cut in its vertex list",
             _drape_torn_body, ("drape",), ()),
    BadInput("body/nan_vertex", "a body vertex is NaN",
             garment_breaker(_body_nan), ("validate", "inspect")),
    BadInput("body/wrong_units", "the body OBJ in cm (GCD body meshes are in metres)",
             garment_breaker(_body_in_cm), ("validate", "inspect")),
    BadInput("body/measurements_missing", "the body measurements YAML missing",
             garment_breaker(_measurements_missing), ("validate",)),
    BadInput("body/measurements_not_yaml", "the body measurements file is not YAML",
             garment_breaker(_measurements_not_yaml), ("validate", "inspect")),
    BadInput("template/camera_rig_unknown_key", "a camera rig TOML with an unknown key",
             _bad_camera_rig, ("render",)),
    BadInput("template/lighting_not_toml", "a lighting template that is not TOML",
             _bad_lighting, ("render",)),
    BadInput("template/qa_thresholds_unknown_key", "a QA thresholds TOML with an unknown key",
             _bad_thresholds, ("qa",)),
    BadInput("dataset/dataset_json_truncated", "dataset.json cut in half",
             dataset_breaker(_ds_json_truncated),
             ("annotate", "qa", "export", "check-dataset", "train")),
    BadInput("dataset/manifest_line_not_json", "a manifest line that is not JSON",
             dataset_breaker(_manifest_line_not_json), ("export", "check-dataset")),
    BadInput("dataset/splits_truncated", "splits.json cut in half",
             dataset_breaker(_splits_truncated), ("check-dataset", "train")),
    BadInput("dataset/sample_id_escapes", "splits.json names ../../outside",
             dataset_breaker(_sample_id_escapes), ("check-dataset",)),
    BadInput("dataset/view_missing", "a sample's views/front.png deleted",
             dataset_breaker(_view_missing), ("check-dataset", "qa", "export")),
    BadInput("dataset/depth_missing", "a sample's views/front_depth.exr deleted",
             dataset_breaker(_depth_missing), ("annotate", "qa")),
    BadInput("dataset/cameras_truncated", "a sample's cameras.json cut in half",
             dataset_breaker(_cameras_truncated), ("annotate", "qa", "export")),
    BadInput("dataset/annotation_truncated", "a sample's annotation.npz cut in half",
             dataset_breaker(_annotation_npz_truncated), ("check-dataset", "qa", "export")),
    BadInput("dataset/garment_ply_truncated", "a sample's garment.ply cut at 70 %",
             dataset_breaker(_garment_ply_truncated), ("annotate", "qa", "export")),
    BadInput("dataset/config_mismatch", "render into a dataset made at another resolution",
             dataset_breaker(_config_mismatch), ("render",)),
)


@dataclass(frozen=True)
class Case:
    input: BadInput
    command: str

    @property
    def id(self) -> str:
        return f"{self.input.name}:{self.command}"

    @property
    def needs_blender(self) -> bool:
        return self.command in self.input.blender

    @property
    def known_failure(self) -> str | None:
        return dict(self.input.known).get(self.command)


CASES: tuple[Case, ...] = tuple(Case(b, c) for b in BAD_INPUTS for c in b.commands)


# ---------------------------------------------------------------------------------- running

def _invoke(program: str, argv: list[str]):
    """Run the command in this process; returns (click Result, its output plus the WARNING+
    log lines it emitted: what a user sees on stdout and stderr)."""
    import io
    import logging

    from click.testing import CliRunner
    if program == "gcdts":
        from gcdts.cli import main
    else:
        from reweaver.cli import main
    logs = io.StringIO()
    handler = logging.StreamHandler(logs)
    handler.setLevel(logging.WARNING)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        res = CliRunner().invoke(main, argv, catch_exceptions=True)
    finally:
        root.removeHandler(handler)
    return res, res.output + logs.getvalue()


def _good_processed(prep: Prepared, command: str, output: str) -> list[str]:
    """Which of ``prep.good`` the command did not process (its own record of them)."""
    if prep.good is None and command == "render":
        # the samples that drew the broken file fail naming it; every other one is rendered
        from gcdts.dataset import Manifest
        latest = Manifest(Path(prep.out) / "manifest.jsonl").latest("render")
        hit = [s for s, r in latest.items() if r.get("status") == "failed"
               and prep.bad_file.name in json.dumps(r.get("error"))]
        left = [s for s, r in latest.items() if r.get("status") != "done" and s not in hit]
        return left + ([] if hit else [f"(no sample drew {prep.bad_file.name}: pick another "
                                       "seed)"]) + ([] if len(hit) < len(latest) else
                                                    ["(every sample drew it: pick another seed)"])
    if not prep.good:
        return []
    if command == "validate":
        m = re.search(r"(\d+) checked: (\d+) ok", output)
        ok = int(m.group(2)) if m else 0
        return [] if ok >= len(prep.good) else [f"validate: only {ok} ok"]
    if command in ("annotate", "render"):
        from gcdts.dataset import Manifest
        # annotate DATASET writes in place; annotate --garments and render write --out
        root = Path(prep.argv[1]) if command == "annotate" and "--garments" not in prep.argv \
            else prep.out
        latest = Manifest(Path(root) / "manifest.jsonl").latest(command)
        return [s for s in prep.good if latest.get(s, {}).get("status") != "done"]
    if command == "export":
        log = Path(prep.out) / ".gcdts_export.jsonl"
        done = set()
        if log.is_file():
            for ln in log.read_text().splitlines():
                try:
                    rec = json.loads(ln)
                except json.JSONDecodeError:
                    continue
                if rec.get("status") in ("done", "exported", "skipped"):
                    done.add(rec.get("id"))
        return [s for s in prep.good if s not in done]
    if command == "qa":
        qa = Path(prep.out) / "qa.json"
        if not qa.is_file():
            return ["qa: no qa.json"]
        checked = json.loads(qa.read_text()).get("counts", {}).get("samples_checked", 0)
        want = len(prep.good) + (prep.bad_sample is not None)
        return [] if checked >= want else [f"qa: only {checked} of {want} checked"]
    if command == "check-dataset":
        skipped = set(re.findall(r"skip (\S+):", output))
        return [s for s in prep.good if s in skipped]
    return []


def run_case(case: Case, ws: Workspace) -> Outcome:
    """Build ``case`` under ``ws`` and run it; ``ok`` with no problems when the command behaved."""
    t0 = time.monotonic()
    where = ws.fresh(case.id)
    try:
        prep = case.input.build(ws, where, case.command)
    except Exception:                       # noqa: BLE001 — a corpus bug, reported as such
        return Outcome(case.id, False, ["could not build the case:\n" + traceback.format_exc()],
                       None, "", time.monotonic() - t0)
    res, output = _invoke(prep.program, prep.argv)
    problems = []
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        tb = "".join(traceback.format_exception(res.exception))
        problems.append(f"crashed: {type(res.exception).__name__}: {res.exception}\n{tb}")
    if res.exit_code == 0:
        problems.append("exit status 0")
    low = output.lower()
    if "traceback" in low:
        problems.append("a traceback in the output")
    names = [prep.bad_file.name]
    if not any(n.lower() in low for n in names):
        problems.append(f"the message does not name {prep.bad_file.name}")
    if prep.bad_sample and prep.bad_sample.lower() not in low:
        problems.append(f"the message does not name sample {prep.bad_sample}")
    for e in prep.expect:
        if e.lower() not in low:
            problems.append(f"the message does not say {e!r}")
    problems += [f"good sample not processed: {s}" for s in _good_processed(prep, case.command,
                                                                            output)]
    for path, sha in prep.protected.items():
        p = Path(path)
        if not p.is_file():
            problems.append(f"removed: {path}")
        elif _sha(p) != sha:
            problems.append(f"changed: {path}")
    return Outcome(case.id, not problems, problems, res.exit_code, output,
                   time.monotonic() - t0)
