"""The one reader of gcdts datasets (format 1.x, ``docs/format.md``).

``index_dataset`` decides which samples of a split training may read, from the dataset-level
files only (``dataset.json``, ``splits.json``, ``stats.json``, ``manifest.jsonl``) plus each
sample's small ``annotation.json``; ``read_sample`` reads one sample's views and arrays on
demand. Nothing is held for the whole dataset but the index, so a 100k-sample dataset opens in
seconds and is never loaded at once.

A sample is used only when

- its last ``render`` and ``annotate`` manifest lines are ``done``;
- its ``annotation.json`` is the one the last annotate line wrote (``inputs_digest`` and
  ``npz_sha256`` agree with that line) and is *current*: every input it records (spec, mesh,
  cameras, depth maps) has the sha256 the last render line recorded for that file, so a sample
  re-rendered after it was annotated is stale;
- its view images and arrays exist;
- the preset can hold it (panels ≤ patch queries, curves ≤ curve queries, edges per panel ≤
  the 2D module's maximum).

Any other sample is skipped with a one-line reason (``Index.skipped``), logged and counted,
never silently. ``read_sample`` checks the npz against its recorded sha256 (a torn or corrupted
file raises ``DatasetFormatError`` naming the sample) and never unpickles.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from reweaver.errors import DatasetFormatError

log = logging.getLogger(__name__)

SUPPORTED_MAJOR = "1"
VIEWS = ("front", "back", "left", "right")
# Azimuth of each view's nominal camera (degrees about +y; 0 = in front, 90 = wearer's left):
# render_templates/camera.toml.
VIEW_AZIMUTH = {"front": 0, "left": 90, "back": 180, "right": 270}
ARRAYS = ("patch_points", "curve_points", "adjacency", "edge_points", "edge_panel", "edge_curve",
          "edge_reversed", "panel_loop", "panel_loop_offsets", "panel_center", "panel_scale",
          "norm_center", "norm_scale")


@dataclass(frozen=True)
class Limits:
    """What the model can hold: queries and edges per panel (0 = no limit)."""
    patches: int = 0
    curves: int = 0
    edges_per_panel: int = 0


@dataclass
class Entry:
    id: str
    folder: Path
    patches: int
    curves: int
    edges: int
    max_panel_edges: int
    npz_sha256: str


@dataclass
class Index:
    root: Path
    split: str
    entries: list[Entry]
    skipped: dict[str, str] = field(default_factory=dict)      # id → reason
    stats: dict = field(default_factory=dict)                  # stats.json
    info: dict = field(default_factory=dict)                   # dataset.json

    @property
    def ids(self) -> list[str]:
        return [e.id for e in self.entries]

    def summary(self) -> str:
        reasons: dict[str, int] = {}
        for r in self.skipped.values():
            key = r.split(":")[0]
            reasons[key] = reasons.get(key, 0) + 1
        extra = "; ".join(f"{n} {k}" for k, n in sorted(reasons.items()))
        return (f"{self.root} [{self.split}]: {len(self.entries)} samples"
                + (f", {len(self.skipped)} skipped ({extra})" if self.skipped else ""))


def read_json(path: Path, what: str):
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetFormatError(f"no {what}", file=path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DatasetFormatError(f"invalid JSON in {what}: {exc}", file=path) from None


def check_version(root: Path) -> dict:
    info = read_json(root / "dataset.json", "dataset.json (not a GCD-TS dataset?)")
    version = str(info.get("format_version", ""))
    if version.split(".")[0] != SUPPORTED_MAJOR:
        raise DatasetFormatError(f"dataset format version {version or '(none)'} is not supported: "
                                 f"this reweaver reads format {SUPPORTED_MAJOR}.x",
                                 file=root / "dataset.json")
    return info


def latest_records(manifest: Path) -> dict[tuple[str, str], dict]:
    """The last manifest line per (id, stage). A line that is not JSON (a writer killed
    mid-line, a damaged file) is skipped with a warning naming it, as gcdts does."""
    out: dict[tuple[str, str], dict] = {}
    if not manifest.is_file():
        raise DatasetFormatError("no manifest.jsonl", file=manifest)
    with open(manifest, "rb") as fh:
        for n, line in enumerate(fh, 1):
            try:
                rec = json.loads(line)
            except (json.JSONDecodeError, UnicodeDecodeError):
                if line.strip():
                    log.warning("%s: line %d is not JSON (skipped: its sample counts as not "
                                "done)", manifest, n)
                continue
            if isinstance(rec, dict) and "id" in rec and "stage" in rec:
                out[(rec["id"], rec["stage"])] = rec
    return out


def split_ids(root: Path, split: str) -> list[str]:
    splits = read_json(root / "splits.json", "splits.json")
    if split == "all":
        return sorted({i for ids in splits.values() for i in ids})
    if split not in splits:
        raise DatasetFormatError(f"no split {split!r} (has {', '.join(splits)})",
                                 file=root / "splits.json")
    return list(splits[split])


def read_stats(root: Path) -> dict:
    stats = read_json(root / "stats.json", "stats.json (image statistics: gcdts render writes it)")
    for k in ("mean", "std"):
        v = stats.get(k)
        if not (isinstance(v, list) and len(v) == 3 and all(isinstance(x, (int, float)) for x in v)):
            raise DatasetFormatError(f"stats.json: {k} must be three numbers", file=root / "stats.json")
    if min(stats["std"]) <= 0:
        raise DatasetFormatError("stats.json: std must be positive", file=root / "stats.json")
    return stats


def _check_sample(root: Path, sid: str, records: dict, limits: Limits) -> Entry | str:
    """An Entry, or the reason the sample is skipped."""
    if "/" in sid or "\\" in sid or sid.startswith(".") or not sid:
        return f"invalid id in splits.json: {sid!r} would leave samples/"
    folder = root / "samples" / sid
    render = records.get((sid, "render"))
    ann = records.get((sid, "annotate"))
    if render is None:
        return "not rendered: no render line in the manifest"
    if render.get("status") != "done":
        return f"render failed: {(render.get('error') or {}).get('message', render.get('status'))}"
    if ann is None:
        return "not annotated: no annotate line in the manifest"
    if ann.get("status") != "done":
        return f"annotation failed: {(ann.get('error') or {}).get('message', ann.get('status'))}"
    try:
        meta = json.loads((folder / "annotation.json").read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        return f"torn sample: annotation.json unreadable ({type(exc).__name__})"
    if meta.get("inputs_digest") != ann.get("inputs_digest") or \
            meta.get("npz_sha256") != (ann.get("files") or {}).get("annotation.npz"):
        return "stale annotation: annotation.json is not the one the last annotate run wrote"
    rendered = render.get("files") or {}
    for name, item in (meta.get("inputs") or {}).items():
        f = item.get("file")
        if f in rendered and rendered[f] != item.get("sha256"):
            return (f"stale annotation: {f} changed since the sample was annotated "
                    "(run gcdts annotate on the dataset)")
    views = meta.get("views") or []
    if tuple(views) != VIEWS:
        return f"not a 4-view sample: views {views}"
    missing = [p for p in [f"views/{v}.png" for v in VIEWS] + ["annotation.npz"]
               if not (folder / p).is_file()]
    if missing:
        return f"torn sample: missing {', '.join(missing)}"
    counts = meta.get("counts") or {}
    P, C, E = int(counts.get("patches", 0)), int(counts.get("curves", 0)), int(counts.get("edges", 0))
    per_panel = [int(b) - int(a) for a, b in (p.get("edges", (0, 0)) for p in meta.get("panels", []))]
    max_edges = max(per_panel, default=0)
    if P == 0 or C == 0:
        return "empty annotation: no panels or curves"
    if limits.patches and P > limits.patches:
        return f"too many panels: {P} > {limits.patches} patch queries"
    if limits.curves and C > limits.curves:
        return f"too many curves: {C} > {limits.curves} curve queries"
    if limits.edges_per_panel and max_edges > limits.edges_per_panel:
        return f"too many edges in a panel: {max_edges} > {limits.edges_per_panel}"
    return Entry(sid, folder, P, C, E, max_edges, meta["npz_sha256"])


def index_dataset(root: str | Path, split: str = "train", limits: Limits = Limits(),
                  need_stats: bool = True) -> Index:
    """Open ``root``, refuse an unknown major version, and list the usable samples of ``split``
    ("train", "val", "test" or "all")."""
    root = Path(root)
    info = check_version(root)
    ids = split_ids(root, split)
    stats = read_stats(root) if need_stats else {}
    records = latest_records(root / "manifest.jsonl")
    entries, skipped = [], {}
    for sid in ids:
        got = _check_sample(root, sid, records, limits)
        if isinstance(got, Entry):
            entries.append(got)
        else:
            skipped[sid] = got
            log.info("skip %s: %s", sid, got)
    index = Index(root, split, entries, skipped, stats, info)
    if skipped:
        log.warning("%s", index.summary())
    return index


def load_npz(entry: Entry) -> dict[str, np.ndarray]:
    """The arrays training reads, after checking the file's sha256 (never unpickles)."""
    path = entry.folder / "annotation.npz"
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise DatasetFormatError(f"cannot read annotation.npz ({exc.strerror})", file=path,
                                 sample=entry.id) from None
    if hashlib.sha256(data).hexdigest() != entry.npz_sha256:
        raise DatasetFormatError("annotation.npz does not match its recorded sha256 (torn or "
                                 "modified file: re-run gcdts annotate)", file=path, sample=entry.id)
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            missing = [k for k in ARRAYS if k not in z.files]
            if missing:
                raise DatasetFormatError(f"annotation.npz lacks {', '.join(missing)}", file=path,
                                         sample=entry.id)
            return {k: z[k] for k in ARRAYS}
    except DatasetFormatError:
        raise
    except Exception as exc:                                   # noqa: BLE001
        raise DatasetFormatError(f"annotation.npz unreadable ({type(exc).__name__}: {exc})",
                                 file=path, sample=entry.id) from None


def load_views(entry: Entry, size: int) -> np.ndarray:
    """[4, size, size, 3] float32 in [0, 1], views in VIEWS order, resized (antialiased) when
    the render has another size; a non-square render is centre-cropped to a square first."""
    from PIL import Image
    out = np.empty((len(VIEWS), size, size, 3), np.float32)
    for i, v in enumerate(VIEWS):
        path = entry.folder / "views" / f"{v}.png"
        try:
            with Image.open(path) as im:
                im = im.convert("RGB")
                out[i] = to_square(im, size)
        except (OSError, ValueError) as exc:
            raise DatasetFormatError(f"unreadable view image ({exc})", file=path,
                                     sample=entry.id) from None
    return out


def to_square(im, size: int) -> np.ndarray:
    """A PIL RGB image → [size, size, 3] float32 in [0, 1]: centre-cropped to a square, then
    resized with an antialiasing filter."""
    from PIL import Image
    w, h = im.size
    if w != h:
        s = min(w, h)
        left, top = (w - s) // 2, (h - s) // 2
        im = im.crop((left, top, left + s, top + s))
    if im.size != (size, size):
        im = im.resize((size, size), Image.Resampling.BICUBIC, reducing_gap=3.0)
    return np.asarray(im, dtype=np.float32) / 255.0


def targets_from_arrays(a: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Annotation arrays (metres, world) → ReWeaver's targets.

    - ``curve_points`` [C, 50, 3], ``patch_points`` [P, 400, 3]: unit-ball frame,
      ``(X − norm_center) / norm_scale``;
    - ``edge_points`` [E, 50, 2]: each edge in its panel's normalised frame,
      ``(e − panel_center) / panel_scale`` ∈ [−1, 1]²;
    - ``panel_scale`` [P] (metres), ``adjacency`` [P, C];
    - topology: ``edge_panel``, ``edge_curve``, ``edge_reversed`` [E]; ``panel_edges`` [P, K]
      (each panel's edges in loop order, −1 padding) and ``panel_edge_occurrence`` [P, K]
      (0 for a curve's first edge in the panel, 1 for the second edge of a dart).
    """
    c = a["norm_center"].astype(np.float32)
    s = float(np.asarray(a["norm_scale"]).reshape(-1)[0])
    ep = a["edge_panel"].astype(np.int64)
    edges = (a["edge_points"] - a["panel_center"][ep][:, None]) / a["panel_scale"][ep][:, None, None]
    offsets = a["panel_loop_offsets"].astype(np.int64)
    loop = a["panel_loop"].astype(np.int64)
    P = len(offsets) - 1
    K = int(np.diff(offsets).max()) if P else 0
    panel_edges = np.full((P, K), -1, np.int64)
    occurrence = np.zeros((P, K), np.int64)
    curve = a["edge_curve"].astype(np.int64)
    for k in range(P):
        ids = loop[offsets[k]:offsets[k + 1]]
        panel_edges[k, :len(ids)] = ids
        seen: dict[int, int] = {}
        for slot, e in enumerate(ids):
            occurrence[k, slot] = seen.get(int(curve[e]), 0)
            seen[int(curve[e])] = occurrence[k, slot] + 1
    return {"curve_points": ((a["curve_points"] - c) / s).astype(np.float32),
            "patch_points": ((a["patch_points"] - c) / s).astype(np.float32),
            "edge_points": edges.astype(np.float32),
            "panel_scale": a["panel_scale"].astype(np.float32),
            "adjacency": a["adjacency"].astype(np.float32),
            "edge_panel": ep, "edge_curve": curve,
            "edge_reversed": a["edge_reversed"].astype(bool),
            "panel_edges": panel_edges, "panel_edge_occurrence": occurrence,
            "norm_center": c, "norm_scale": np.float32(s),
            "panel_center": a["panel_center"].astype(np.float32)}


def rotate_views(views: np.ndarray, targets: dict, k: int) -> tuple[np.ndarray, dict]:
    """View-ring augmentation: treat the camera at azimuth 90°·k as the front one. The views are
    re-slotted (the view at azimuth a + 90k goes to the slot of azimuth a) and every 3D target is
    turned by −90°·k about the vertical axis of the unit-ball frame, so images and targets stay
    consistent. 2D panels are unchanged."""
    k %= 4
    if k == 0:
        return views, targets
    by_az = {VIEW_AZIMUTH[v]: i for i, v in enumerate(VIEWS)}
    order = [by_az[(VIEW_AZIMUTH[v] + 90 * k) % 360] for v in VIEWS]
    th = np.radians(-90.0 * k)
    c, s = np.cos(th), np.sin(th)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], np.float32)    # x' = x c + z s, z' = −x s + z c
    out = dict(targets)
    for key in ("curve_points", "patch_points"):
        out[key] = (targets[key] @ R.T).astype(np.float32)
    return views[order], out


def photometric(views: np.ndarray, rng: np.random.Generator, strength: float) -> np.ndarray:
    """Per-view brightness, contrast and saturation jitter of ±strength (images in [0, 1])."""
    if strength <= 0:
        return views
    out = np.empty_like(views)
    for i, im in enumerate(views):
        b, c, s = 1.0 + rng.uniform(-strength, strength, 3)
        gray = im.mean(-1, keepdims=True)
        x = gray + (im - gray) * s
        x = (x - x.mean()) * c + x.mean()
        out[i] = np.clip(x * b, 0.0, 1.0)
    return out
