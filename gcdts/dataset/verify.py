"""``gcdts verify``: is a dataset complete and are its files the ones its manifest recorded?

What a dataset promises (docs/format.md, docs/cluster.md):

- every sample whose manifest has a ``done`` line has a folder ``samples/<id>/`` holding every
  file its stages promise: the files a ``done`` line lists under ``files`` (with their sha256),
  and the files of the layout for that stage (rendered views, ``cameras.json``, … for
  ``render``; ``annotation.npz`` / ``annotation.json`` for ``annotate``). A line of a stage that
  builds the whole folder (``render``, ``drape``, ``synth``) replaces what earlier lines
  promised; ``annotate`` adds to it (it writes in place);
- every folder under ``samples/`` has a ``done`` line, and, where the lines list every file
  (``files``), every file in it is listed;
- recorded hashes hold: the manifest's ``files``, ``annotation.json``'s ``npz_sha256`` and the
  sha256 of the annotation's inputs that lie in the sample (views, cameras, mesh, spec);
  every ``.json`` file of a sample, and ``stats.json``, parses;
- ``splits.json`` (when written) lists every complete sample exactly once and nothing else.

Samples whose last line of a stage is ``failed`` are counted, not gaps: a failure is a
recorded result (``gcdts qa`` reports them). Torn manifest lines (a writer killed mid-line) and
leftovers in ``.staging/`` are notes.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from gcdts.dataset.store import (DatasetError, check_sample_id, read_dataset_json, select_shard,
                                 sha256_file)

FOLDER_STAGES = ("render", "drape", "synth")     # a done line of these replaces the folder
ANNOTATION_FILES = ("annotation.npz", "annotation.json")
RENDER_FILES = ("cameras.json", "scene.json", "garment.ply", "specification.json")
VIEW_SUFFIXES = (".png", "_panels.png", "_depth.exr")
# Written by a stage without being listed in its ``files``: the spec copy of ``gcdts annotate
# --garments`` (the annotation's inputs record the original's sha256).
UNLISTED = {"annotate": ("specification.json",)}


@dataclass
class Problem:
    kind: str            # missing | hash | stray | invalid | manifest | splits
    sample: str | None
    file: str
    message: str

    def __str__(self) -> str:
        who = f" {self.sample}" if self.sample else ""
        return f"{self.kind.upper()}{who}: {self.message} [{self.file}]"

    def to_dict(self) -> dict:
        return {"kind": self.kind, "sample": self.sample, "file": self.file,
                "message": self.message}


@dataclass
class VerifyReport:
    root: Path
    samples: int = 0                 # sample folders checked
    files: int = 0                   # files checked
    hashed: int = 0                  # files whose sha256 was recomputed
    failed: dict[str, str] = field(default_factory=dict)     # id -> "stage: message"
    problems: list[Problem] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    _sha_cache: dict = field(default_factory=dict, repr=False)

    @property
    def ok(self) -> bool:
        return not self.problems

    def add(self, kind, sample, file, message) -> None:
        self.problems.append(Problem(kind, sample, str(file), message))


def _required(stage: str, views) -> list[str]:
    if stage == "render":
        return [f"views/{v}{s}" for v in views for s in VIEW_SUFFIXES] + list(RENDER_FILES)
    if stage == "annotate":
        return list(ANNOTATION_FILES)
    return []


@dataclass
class _Promise:
    """What the ``done`` lines of one sample promise, folded in manifest order."""
    files: dict[str, str | None] = field(default_factory=dict)     # rel path -> sha256 | None
    allowed: set[str] = field(default_factory=set)                 # present or not, both fine
    listed: bool = True          # every line that built the folder listed its files
    done: bool = False


def _fold(records: list[dict], views) -> _Promise:
    p = _Promise()
    for rec in records:
        if rec.get("status") != "done":
            continue
        stage = str(rec.get("stage", ""))
        files = rec.get("files") if isinstance(rec.get("files"), dict) else None
        if stage in FOLDER_STAGES or not p.done:
            p.files, p.allowed, p.listed = {}, set(), files is not None
        elif files is None:
            p.listed = False
        p.done = True
        for name, sha in (files or {}).items():
            p.files[str(name)] = sha if isinstance(sha, str) else None
        for name in _required(stage, views):
            p.files.setdefault(name, None)
        p.allowed.update(UNLISTED.get(stage, ()))
    return p


def _read_manifest(path: Path, report: VerifyReport) -> dict[str, list[dict]]:
    """Records per id, in file order; torn lines are notes, lines that parse but are no record
    are problems."""
    out: dict[str, list[dict]] = {}
    if not path.exists():
        return out
    with open(path, "rb") as fh:
        for n, raw in enumerate(fh, 1):
            if not raw.strip():
                continue
            try:
                rec = json.loads(raw)
            except json.JSONDecodeError:
                report.notes.append(f"{path}:{n}: torn line (a writer killed mid-line), skipped")
                continue
            if not isinstance(rec, dict) or not isinstance(rec.get("id"), str):
                report.add("manifest", None, f"{path}:{n}", "line is not a record with an id")
                continue
            out.setdefault(rec["id"], []).append(rec)
    return out


def _files_in(folder: Path) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def _check_json(path: Path, sid: str, report: VerifyReport) -> object | None:
    try:
        return json.loads(path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        report.add("invalid", sid, path, f"invalid JSON ({exc})")
    except OSError as exc:
        report.add("invalid", sid, path, f"unreadable ({exc.strerror})")
    return None


def _sha(path: Path, report: VerifyReport) -> str | None:
    """sha256 of a file, each file read once per run (a depth map is checked against both the
    manifest and annotation.json)."""
    if path not in report._sha_cache:
        try:
            report._sha_cache[path] = sha256_file(path)
            report.hashed += 1
        except OSError:
            report._sha_cache[path] = None
    return report._sha_cache[path]


def verify_dataset(root: str | os.PathLike, *, hashes: bool = True,
                   shard: tuple[int, int] | None = None) -> VerifyReport:
    """Check dataset ``root`` (of ``shard`` i/N only, when given); raises DatasetError when it is
    not a readable dataset at all, otherwise every gap is a :class:`Problem` of the report."""
    root = Path(root)
    info = read_dataset_json(root)
    views = [str(v) for v in info.get("views") or ()]
    report = VerifyReport(root=root)
    by_id = _read_manifest(root / "manifest.jsonl", report)
    samples_dir = root / "samples"
    on_disk: list[str] = []
    if samples_dir.is_dir():
        for p in sorted(samples_dir.iterdir()):
            if p.is_dir():
                on_disk.append(p.name)
            else:
                report.add("stray", None, p, "a file directly under samples/ (samples are folders)")
    on_disk = select_shard(on_disk, shard)
    ids = sorted(set(on_disk) | set(select_shard(by_id, shard)))
    disk = set(on_disk)
    complete: list[str] = []
    for sid in ids:
        try:
            check_sample_id(sid)
        except DatasetError as exc:
            if sid in disk:
                report.add("stray", sid, samples_dir / sid, f"not a sample folder: {exc}")
            else:
                report.add("manifest", sid, root / "manifest.jsonl", str(exc))
            continue
        records = by_id.get(sid, [])
        last: dict[str, dict] = {}
        for rec in records:
            last[str(rec.get("stage", ""))] = rec
        for stage, rec in last.items():
            if rec.get("status") == "failed":
                err = rec.get("error") or {}
                report.failed[sid] = f"{stage}: {err.get('type', 'Error')}: {err.get('message', '')}"
        promise = _fold(records, views)
        folder = samples_dir / sid
        if not promise.done:
            if sid in disk:
                report.add("stray", sid, folder, "sample folder with no `done` line in "
                           "manifest.jsonl (a run killed before it recorded the sample, or "
                           "not written by gcdts: rerun the stage)")
            continue
        if sid not in disk:
            report.add("missing", sid, folder, "the manifest says done but the sample folder "
                       "is missing")
            continue
        complete.append(sid)
        report.samples += 1
        present = _files_in(folder)
        report.files += len(present)
        present_set = set(present)
        for rel, sha in sorted(promise.files.items()):
            path = folder / rel
            if rel not in present_set:
                report.add("missing", sid, path, "file missing (promised by the manifest / the "
                           "stage's layout)")
            elif hashes and sha is not None and _sha(path, report) != sha:
                report.add("hash", sid, path, "sha256 differs from the one manifest.jsonl records")
        if promise.listed:
            for rel in present:
                if rel not in promise.files and rel not in promise.allowed:
                    report.add("stray", sid, folder / rel, "file no manifest line lists")
        for rel in present:
            if rel.endswith(".json") and rel != "annotation.json":
                _check_json(folder / rel, sid, report)
        if "annotation.json" in present_set:
            _check_annotation(folder, sid, present_set, hashes, report)
    _check_splits(root, complete, shard, report)
    if (root / "stats.json").exists() and shard is None:
        _check_json(root / "stats.json", None, report)
    staging = root / ".staging"
    if staging.is_dir():
        left = sorted(p.name for p in staging.iterdir())
        if left:
            report.notes.append(f"{staging}: {len(left)} leftover(s) of runs in progress or "
                                f"killed (e.g. {left[0]}); not part of the dataset")
    return report


def _check_annotation(folder: Path, sid: str, present: set[str], hashes: bool,
                      report: VerifyReport) -> None:
    meta = _check_json(folder / "annotation.json", sid, report)
    if meta is None:
        return
    if not isinstance(meta, dict):
        report.add("invalid", sid, folder / "annotation.json", "not a JSON object")
        return
    if meta.get("sample") not in (None, sid):
        report.add("invalid", sid, folder / "annotation.json",
                   f"annotation of sample {meta.get('sample')!r}, not of {sid!r}")
    if not hashes:
        return
    want = meta.get("npz_sha256")
    if "annotation.npz" in present and isinstance(want, str):
        if _sha(folder / "annotation.npz", report) != want:
            report.add("hash", sid, folder / "annotation.npz",
                       "sha256 differs from annotation.json's npz_sha256")
    for name, inp in sorted((meta.get("inputs") or {}).items()):
        if not isinstance(inp, dict) or not isinstance(inp.get("sha256"), str):
            continue
        rel = str(inp.get("file", ""))
        if not rel or os.path.isabs(rel) or rel not in present:
            continue       # an input outside the sample (annotate --garments) or reported missing
        if _sha(folder / rel, report) != inp["sha256"]:
            report.add("hash", sid, folder / rel, f"sha256 differs from the one annotation.json "
                       f"records for its input {name!r} (annotation out of date or file changed)")


def _check_splits(root: Path, complete: list[str], shard, report: VerifyReport) -> None:
    path = root / "splits.json"
    if not path.exists():
        return
    splits = _check_json(path, None, report)
    if splits is None:
        return
    if not isinstance(splits, dict) or not all(isinstance(v, list) for v in splits.values()):
        report.add("splits", None, path, "not an object of lists of sample ids")
        return
    seen: dict[str, str] = {}
    have = set(complete)
    for name, ids in splits.items():
        for sid in ids:
            if sid in seen:
                report.add("splits", sid, path, f"listed in both {seen[sid]!r} and {name!r}")
                continue
            seen[sid] = name
            if sid not in have and select_shard([sid], shard):
                report.add("splits", sid, path, f"split {name!r} lists a sample that is not "
                           "complete in samples/")
    for sid in complete:
        if sid not in seen:
            report.add("splits", sid, path, "complete sample listed in no split")


__all__ = ["Problem", "VerifyReport", "verify_dataset"]
