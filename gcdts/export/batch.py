"""``gcdts export``: a dataset → the ReWeaver reference code's layout, one sample at a time.

Conventions of the other stages: a sample is the unit of work and any error fails only that
sample (one line, recorded in ``ROOT/.gcdts_export.jsonl`` with its reason) while the rest go
on; each sample is built in ``ROOT/.staging/`` and renamed into ``ROOT/<id>`` only when
complete; a sample already exported from the same inputs (its marker records the inputs digest
and the sha256 of every file written) is skipped; list files and ``reweaver_reference.json`` are
written to temporary names and renamed. The source dataset is only read.

A sample is exported only when it is complete and current: its folder exists, the last render
and annotate lines of ``manifest.jsonl`` are ``done``, ``annotation.npz`` matches the
``npz_sha256`` of ``annotation.json``, which records the current annotator version and the
sha256 of input files that are still on disk unchanged, and its views are the ones rendered.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import secrets
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from gcdts import __version__
from gcdts.annotate.build import ANNOTATOR_VERSION, AnnotationParams, inputs_digest
from gcdts.annotate.store import JSON as ANN_JSON
from gcdts.annotate.store import NPZ as ANN_NPZ
from gcdts.annotate.store import read_annotation
from gcdts.dataset.locks import error_record, exclusive_lock, process_alive
from gcdts.dataset.store import (VIEWS, DatasetError, Manifest, atomic_write_bytes,
                                 atomic_write_json, check_sample_id, open_dataset, sha256_file,
                                 staging_host)
from gcdts.export import reweaver_reference as rr

STAGE = "export"
SPLITS = ("train", "val", "test")
INFO = "reweaver_reference.json"
MANIFEST = ".gcdts_export.jsonl"
LOCK = ".gcdts_export.lock"
STAGING = ".staging"


def list_file(split: str) -> str:
    return f"{split}.txt"


RESERVED = {INFO, MANIFEST, LOCK, STAGING, *(list_file(s) for s in (*SPLITS, "all"))}


@dataclass
class ExportSummary:
    exported: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: list[dict] = field(default_factory=list)       # {"id", "error": {...}}
    lists: dict[str, list[str]] = field(default_factory=dict)
    stats: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.exported) + len(self.skipped) + len(self.failed)


def check_export_name(sample_id: str) -> None:
    """Sample ids become folder names under ROOT and lines of the list files."""
    check_sample_id(sample_id)          # no separators, no dot-dot, no hidden names
    if any(ord(c) < 32 or ord(c) == 127 for c in sample_id):
        raise rr.ExportError(f"sample id {sample_id!r} holds a control character (ids are "
                             "lines of the list files)")
    if sample_id in RESERVED:
        raise rr.ExportError(f"sample id {sample_id!r} is a file name the export root uses")


# ------------------------------------------------------------------------- what may be exported

def _hash_digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()


def check_sample(folder: Path, sid: str, render_rec: dict | None, ann_rec: dict | None) -> dict:
    """Raise ExportError (the reason) unless the sample is complete and its annotation current;
    returns {"meta", "scene", "sets": [(our views folder, their folder)], "inputs": {rel: sha}}."""
    if not folder.is_dir():
        raise rr.ExportError("no sample folder (listed in splits.json only)", file=folder)
    if render_rec is None:
        raise rr.ExportError("not rendered (no render line in manifest.jsonl)")
    if render_rec.get("status") != "done":
        raise rr.ExportError(f"last render line in manifest.jsonl is {render_rec.get('status')!r}")
    if ann_rec is None:
        raise rr.ExportError("not annotated (no annotate line in manifest.jsonl): run "
                             "`gcdts annotate DATASET`")
    if ann_rec.get("status") != "done":
        raise rr.ExportError(f"last annotate line in manifest.jsonl is {ann_rec.get('status')!r}")
    missing = [n for n in (ANN_NPZ, ANN_JSON, "scene.json") if not (folder / n).is_file()]
    if missing:
        raise rr.ExportError(f"missing {', '.join(missing)}", file=folder)
    try:
        meta = json.loads((folder / ANN_JSON).read_text())
        scene = json.loads((folder / "scene.json").read_text())
    except json.JSONDecodeError as exc:
        raise rr.ExportError(f"invalid JSON: {exc.msg}", file=folder) from exc
    npz_sha = sha256_file(folder / ANN_NPZ)
    if meta.get("npz_sha256") != npz_sha:
        raise rr.ExportError("annotation.npz does not match annotation.json (torn annotation): "
                             "rerun `gcdts annotate DATASET`", file=folder / ANN_NPZ)
    params = dict(meta.get("params") or {})
    if params.get("annotator") != ANNOTATOR_VERSION:
        raise rr.ExportError(f"annotated by annotator version {params.get('annotator')}, this "
                             f"gcdts has {ANNOTATOR_VERSION}: rerun `gcdts annotate DATASET`")
    recorded = meta.get("inputs") or {}
    files = {}
    for name, ent in recorded.items():
        p = folder / ent.get("file", "")
        if not p.is_file():
            raise rr.ExportError(f"annotation input {ent.get('file')} is gone: rerun "
                                 "`gcdts annotate DATASET`", file=folder)
        files[name] = p
    if "mesh" not in files or "cameras" not in files:
        raise rr.ExportError("annotation.json records no garment.ply / cameras.json input "
                             "(not annotated from the render)", file=folder / ANN_JSON)
    try:
        ap = AnnotationParams(**{k: params[k] for k in ("seed", "n_patch", "n_curve", "n_edge",
                                                        "depth_tol")})
    except KeyError as exc:
        raise rr.ExportError(f"annotation.json params lack {exc}", file=folder / ANN_JSON) from None
    digest, shas = inputs_digest(files, ap)
    if digest != meta.get("inputs_digest"):
        changed = sorted(n for n, s in shas.items() if recorded[n].get("sha256") != s)
        raise rr.ExportError("annotation is out of date (" + (", ".join(
            recorded[n]["file"] for n in changed) or "digest") + " changed since): rerun "
                             "`gcdts annotate DATASET`")
    if ann_rec.get("inputs_digest") not in (None, digest):
        raise rr.ExportError("annotation.json is not the one the last annotate line records")
    if list(meta.get("views") or []) != list(VIEWS):
        raise rr.ExportError(f"annotation.json views {meta.get('views')} are not {list(VIEWS)}")
    sets = rr.view_sets(folder, scene)
    inputs = {ANN_NPZ: npz_sha, ANN_JSON: sha256_file(folder / ANN_JSON)}
    for ours, _theirs in sets:
        inputs.update(_view_hashes(folder, ours, render_rec.get("files") or {}))
    return {"meta": meta, "scene": scene, "sets": sets, "inputs": inputs,
            "mesh_sha": shas["mesh"], "cameras_sha": shas["cameras"]}


def _view_hashes(folder: Path, views_dir: str, rendered: dict, prefix: str = "") -> dict[str, str]:
    """{prefix + "views_dir/<view>.png": sha256} of a sample's four views, each present and the
    image its last render line records."""
    out = {}
    for v in VIEWS:
        rel = f"{views_dir}/{v}.png"
        p = folder / rel
        if not p.is_file():
            raise rr.ExportError(f"missing {rel}", file=folder)
        sha = sha256_file(p)
        if rel in rendered and rendered[rel] != sha:
            raise rr.ExportError(f"{rel} is not the image the last render line records", file=p)
        out[prefix + rel] = sha
    return out


PAIRED = "paired"          # label of the --paired dataset's views in sets and inputs


def check_paired(pfolder: Path, prec: dict | None, folder: Path, check: dict) -> None:
    """Add the --paired dataset's renders of this sample to ``check`` (sets and inputs), or
    raise ExportError: the sample must be rendered there (last render line done, views as
    recorded), in the *other* garment texture mode, with byte-identical ``cameras.json`` and
    ``garment.ply`` (the same garment seen by the same cameras, so our annotation describes
    those images too)."""
    if not pfolder.is_dir():
        raise rr.ExportError("not rendered in the --paired dataset", file=pfolder)
    if prec is None or prec.get("status") != "done":
        raise rr.ExportError("last render line of the --paired dataset is "
                             f"{(prec or {}).get('status')!r}", file=pfolder)
    try:
        pscene = json.loads((pfolder / "scene.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise rr.ExportError(f"cannot read scene.json: {exc}", file=pfolder / "scene.json") from None
    mode, pmode = rr.texture_mode(check["scene"]), rr.texture_mode(pscene)
    if mode == pmode:
        raise rr.ExportError(f"both datasets rendered this sample with the {mode!r} garment "
                             "texture: --paired needs the other mode", file=pfolder)
    for name, ours in (("cameras.json", check["cameras_sha"]), ("garment.ply", check["mesh_sha"])):
        b = pfolder / name
        if not b.is_file():
            raise rr.ExportError(f"missing {name}", file=pfolder)
        if sha256_file(b) != ours:
            raise rr.ExportError(f"{name} differs from the dataset's: not the same garment and "
                                 "cameras (render both datasets from the same garments with the "
                                 "same --seed and camera and body settings)", file=b)
    check["inputs"].update(_view_hashes(pfolder, "views", prec.get("files") or {}, f"{PAIRED}/"))
    check["sets"].append((PAIRED, rr.VIEW_FOLDERS[pmode]))
    check["paired_folder"] = pfolder


def export_digest(check: dict) -> str:
    return _hash_digest({"exporter": rr.EXPORTER_VERSION, "layout": rr.LAYOUT,
                         "sets": [list(s) for s in check["sets"]], "inputs": check["inputs"]})


# ------------------------------------------------------------------------------ one sample

def _marker(path: Path) -> dict | None:
    try:
        m = json.loads((path / rr.MARKER).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return m if isinstance(m, dict) else None


def is_current(path: Path, digest: str) -> bool:
    """An exported folder made from inputs with this digest, every file it wrote intact."""
    m = _marker(path)
    if not m or m.get("inputs_digest") != digest or not isinstance(m.get("files"), dict):
        return False
    try:
        return all(sha256_file(path / rel) == sha for rel, sha in m["files"].items())
    except OSError:
        return False


def _write_sample(tmp: Path, sid: str, folder: Path, check: dict) -> dict[str, str]:
    arrays, meta = read_annotation(folder)
    geo, panels = rr.convert(arrays, meta)
    out: dict[str, bytes | Path] = {rr.geo_name(sid): rr.geo_bytes(geo),
                                    rr.panel_name(sid): rr.panel_bytes(panels)}
    for ours, theirs in check["sets"]:
        src = check["paired_folder"] / "views" if ours == PAIRED else folder / ours
        for v, fname in zip(VIEWS, rr.view_file_names(VIEWS)):
            out[f"{theirs}/{rr.RGB_SUBFOLDER}/{fname}"] = src / f"{v}.png"
    hashes = {}
    for rel, src in out.items():
        dst = tmp / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(src, Path):
            shutil.copyfile(src, dst)              # byte for byte
            hashes[rel] = sha256_file(dst)
        else:
            dst.write_bytes(src)
            hashes[rel] = hashlib.sha256(src).hexdigest()
    return hashes


def _rename_into_place(tmp: Path, final: Path, staging: Path) -> None:
    if final.exists():
        old = staging / f"{final.name}.old.{secrets.token_hex(4)}"
        os.rename(final, old)
        os.rename(tmp, final)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(tmp, final)


def export_sample(dataset_root: Path, out: Path, sid: str, render_rec, ann_rec,
                  force: bool = False, paired: tuple[Path, dict | None] | None = None) -> dict:
    """Export sample ``sid``; returns its record (status "done", "skipped" or "failed").
    ``paired``: (the --paired dataset's root, its last render line for ``sid``)."""
    t0 = time.perf_counter()
    rec = {"id": sid, "stage": STAGE, "source": str(dataset_root / "samples" / sid)}
    try:
        check_export_name(sid)
        folder = dataset_root / "samples" / sid
        check = check_sample(folder, sid, render_rec, ann_rec)
        if paired is not None:
            check_paired(paired[0] / "samples" / sid, paired[1], folder, check)
        digest = export_digest(check)
        final = out / sid
        if final.exists() and _marker(final) is None:
            raise rr.ExportError(f"{final} exists and was not written by gcdts export: move it "
                                 "away to export this sample", file=final)
        if not force and is_current(final, digest):
            return {**rec, "status": "skipped"}
        t1 = time.perf_counter()
        staging = out / STAGING
        staging.mkdir(parents=True, exist_ok=True)
        tmp = staging / f"{sid}.{os.getpid()}.{staging_host()}-{secrets.token_hex(4)}"
        tmp.mkdir()
        try:
            hashes = _write_sample(tmp, sid, folder, check)
            marker = {"exporter": rr.EXPORTER_VERSION, "layout": rr.LAYOUT,
                      "generator": f"gcdts {__version__}", "id": sid, "source": str(folder),
                      **({"paired_source": str(check["paired_folder"])} if paired else {}),
                      "inputs": check["inputs"], "inputs_digest": digest, "files": hashes}
            (tmp / rr.MARKER).write_text(json.dumps(marker, indent=1) + "\n")
            t2 = time.perf_counter()
            _rename_into_place(tmp, final, staging)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        t3 = time.perf_counter()
        return {**rec, "status": "done", "files": hashes, "inputs_digest": digest,
                "seconds": {"check": round(t1 - t0, 4), "convert": round(t2 - t1, 4),
                            "write": round(t3 - t2, 4)}}
    except Exception as exc:      # noqa: BLE001 — one bad sample must never stop the batch
        return {**rec, "status": "failed", "error": error_record(exc),
                "seconds": {"total": round(time.perf_counter() - t0, 4)}}


# ------------------------------------------------------------------------------------ batch

def _clean_staging(out: Path) -> None:
    """Leftovers of killed runs on this machine (runs are one at a time per ROOT: the lock)."""
    stage = out / STAGING
    if not stage.is_dir():
        return
    host = staging_host()
    for p in stage.iterdir():
        parts = p.name.rsplit(".", 2)
        if len(parts) == 3 and "-" in parts[2] and parts[2].rsplit("-", 1)[0] != host:
            continue
        pid = int(parts[1]) if len(parts) == 3 and parts[1].isdigit() else None
        if pid is None or pid == os.getpid() or not process_alive(pid):
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)


def read_image_stats(root: Path) -> dict:
    path = root / "stats.json"
    try:
        stats = json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetError("no stats.json (written by `gcdts render`): the reference reader "
                           "needs the image mean/std", file=path) from None
    except json.JSONDecodeError as exc:
        raise DatasetError(f"invalid JSON: {exc.msg}", file=path) from exc
    ok = all(isinstance(stats.get(k), list) and len(stats[k]) == 3
             and all(isinstance(x, (int, float)) for x in stats[k]) for k in ("mean", "std"))
    if not ok:
        raise DatasetError("stats.json has no per-channel image mean/std", file=path)
    return stats


def _read_splits(root: Path) -> dict[str, list[str]]:
    path = root / "splits.json"
    try:
        splits = json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetError("no splits.json", file=path) from None
    except json.JSONDecodeError as exc:
        raise DatasetError(f"invalid JSON: {exc.msg}", file=path) from exc
    if not isinstance(splits, dict) or not all(isinstance(splits.get(s, []), list) for s in SPLITS):
        raise DatasetError("splits.json is not {split: [ids]}", file=path)
    return {s: [str(i) for i in splits.get(s, [])] for s in SPLITS}


def export_dataset(dataset, out, split: str | None = None, force: bool = False,
                   on_result=lambda rec: None, paired=None) -> ExportSummary:
    """Export the dataset at ``dataset`` into ``out`` in the reference layout.

    ``paired``: a second dataset with the same samples rendered in the other garment texture
    mode (same garments, seed, cameras); each sample then gets both view folders
    (``render_output/`` for tileable, ``render_output_ori_texture/`` for gcd), and a sample the
    paired dataset lacks (or renders differently) fails with the reason. Splits, annotations and
    image statistics come from ``dataset``.

    ``split``: "train", "val" or "test" exports that split and writes its list file; "all"
    exports every split and writes the three list files and ``all.txt``; None (the default)
    is every split and the three list files."""
    if split not in (None, "all", *SPLITS):
        raise DatasetError(f"unknown split {split!r}")
    ds = open_dataset(dataset)
    src, out = ds.root.resolve(), Path(out).resolve()
    if out == src or src / "samples" in (out, *out.parents):
        raise DatasetError("the export root must not be the dataset itself or inside its "
                           "samples/", file=out)
    pds = None
    if paired is not None:
        pds = open_dataset(paired)
        psrc = pds.root.resolve()
        if psrc == src:
            raise DatasetError("--paired names the dataset itself", file=psrc)
        if out == psrc or psrc / "samples" in (out, *out.parents):
            raise DatasetError("the export root must not be the --paired dataset or inside "
                               "its samples/", file=out)
    stats = read_image_stats(ds.root)
    splits = _read_splits(ds.root)
    wanted = SPLITS if split in (None, "all") else (split,)
    out.mkdir(parents=True, exist_ok=True)
    summary = ExportSummary(stats=stats)
    with exclusive_lock(out / LOCK, "another `gcdts export` is writing this folder"):
        _clean_staging(out)
        manifest = Manifest(out / MANIFEST)
        render = ds.manifest.latest(stage="render")
        annot = ds.manifest.latest(stage="annotate")
        prender = pds.manifest.latest(stage="render") if pds is not None else {}
        ids: list[str] = []
        seen = set()
        for s in wanted:
            for i in splits[s]:
                if i not in seen:
                    seen.add(i)
                    ids.append(i)
        unsplit = []
        if split in (None, "all"):
            listed = {i for s in SPLITS for i in splits[s]}
            unsplit = [i for i in ds.sample_ids() if i not in listed]
        ok = set()

        def take(rec):
            status = rec["status"]
            if status == "skipped":
                summary.skipped.append(rec["id"])
                ok.add(rec["id"])
            else:
                manifest.append(rec)
                if status == "done":
                    summary.exported.append(rec["id"])
                    ok.add(rec["id"])
                else:
                    summary.failed.append({"id": rec["id"], "error": rec["error"]})
            on_result(rec)

        for sid in ids:
            take(export_sample(src, out, sid, render.get(sid), annot.get(sid), force,
                               None if pds is None else (pds.root.resolve(), prender.get(sid))))
        for sid in unsplit:
            take({"id": sid, "stage": STAGE, "source": str(src / "samples" / sid),
                  "status": "failed", "error": {"type": "ExportError", "message":
                  "not in splits.json (rerun `gcdts annotate DATASET` to refresh it)"}})

        lists = {s: [i for i in splits[s] if i in ok] for s in wanted}
        if split == "all":
            lists["all"] = [i for s in SPLITS for i in lists[s]]
        for name, members in lists.items():
            atomic_write_bytes(out / list_file(name), "".join(f"{i}\n" for i in members).encode())
        summary.lists = lists
        info_path = out / INFO
        old = {}
        with contextlib.suppress(OSError, json.JSONDecodeError):
            old = json.loads(info_path.read_text())
        same_source = isinstance(old, dict) and old.get("source", {}).get("dataset") == str(src)
        counts = dict(old.get("lists", {})) if same_source else {}
        counts.update({name: {"file": list_file(name), "samples": len(m)}
                       for name, m in lists.items()})
        info = {
            "layout": rr.LAYOUT, "exporter": rr.EXPORTER_VERSION,
            "generator": f"gcdts {__version__}",
            "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "source": {"dataset": str(src), "format_version": ds.info.get("format_version"),
                       **({"paired": str(pds.root.resolve())} if pds is not None else {})},
            "image_stats": {"mean": stats["mean"], "std": stats["std"],
                            "computed_over": stats.get("computed_over"),
                            "values": "RGB, 8-bit / 255 (in [0, 1])"},
            "views": {"order": list(VIEWS), "files": rr.view_file_names(VIEWS),
                      "folders": rr.VIEW_FOLDERS},
            "lists": counts,
            "last_run": {"split": split or "train+val+test", "exported": len(summary.exported),
                         "already_current": len(summary.skipped),
                         "failed": [{"id": f["id"], "reason": f["error"]["message"]}
                                    for f in summary.failed]},
        }
        atomic_write_json(info_path, info)
        with contextlib.suppress(OSError):
            (out / STAGING).rmdir()              # only when empty
    return summary


__all__ = ["ExportSummary", "check_export_name", "check_paired", "check_sample", "export_dataset",
           "export_sample", "read_image_stats"]
