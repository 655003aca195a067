"""``gcdts merge OUT DS...``: one dataset from shard datasets written on separate disks.

- ``dataset.json`` must agree: the format's major version, the views, and every stage's
  recorded configuration that two inputs both have (render settings as ``gcdts render``
  compares them: the texture cache folder may differ; any other key, seed included, may not).
  A mismatch is refused before anything is written, naming the key and the two datasets.
- Samples (complete folders under ``samples/``) are hard-linked into OUT when OUT is on the
  same filesystem, else copied; each is assembled under ``OUT/.staging/`` and renamed into
  ``OUT/samples/<id>`` (so OUT only ever holds whole samples). Every stage replaces files by
  writing a new one and renaming it, never in place, so a later write to OUT never changes the
  linked input and the other way round.
- An id in two inputs (or already in OUT) with the same files, byte for byte, is taken once; with
  different content the merge is refused, before anything is written, naming the id and both
  datasets.
- ``manifest.jsonl`` = OUT's own lines (a rerun) + each input's lines for the samples it gave
  (and for ids no input has a folder of: their failures), each line once, in each input's order
  (the last line per id and stage still wins); ``splits.json`` keeps the split the inputs gave
  each sample (the hash rule where none did); ``stats.json`` is recomputed from the manifest's
  per-sample sums over the merged train split (the same numbers as one dataset rendered whole).
- OUT is a new or empty folder, or what an earlier merge wrote: rerunning the same merge after a
  kill finishes it (identical samples are skipped); a dataset of a stage run is never merged
  into.
  No other process may write OUT during a merge (``OUT/.merge.lock``).
"""

from __future__ import annotations

import filecmp
import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from gcdts.dataset.store import (Dataset, DatasetError, Manifest, _locked,
                                 atomic_write_bytes, atomic_write_json, open_dataset,
                                 read_dataset_json)


@dataclass
class MergeSummary:
    out: Path
    copied: int = 0                     # samples written into OUT now
    linked_files: int = 0
    copied_files: int = 0
    already: int = 0                    # identical sample already in OUT (a rerun)
    duplicates: int = 0                 # identical sample in more than one input, taken once
    manifest_lines: int = 0
    per_input: dict[str, int] = field(default_factory=dict)


def _diff(a, b, path: str) -> list[str]:
    """Dotted key paths where two JSON values differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            if k not in a or k not in b:
                out.append(f"{path}.{k}")
            else:
                out.extend(_diff(a[k], b[k], f"{path}.{k}"))
        return out
    return [] if a == b else [path]


def config_mismatches(a: dict, b: dict) -> list[str]:
    """Keys of two ``dataset.json`` that must agree for their samples to be one dataset."""
    out = []
    if str(a.get("format_version", "")).split(".")[0] != str(b.get("format_version", "")).split(".")[0]:
        out.append("format_version")
    if list(a.get("views") or []) != list(b.get("views") or []):
        out.append("views")
    ca, cb = a.get("config") or {}, b.get("config") or {}
    for stage in sorted(set(ca) & set(cb)):
        if stage == "render" and isinstance(ca[stage], dict) and "settings" in ca[stage]:
            from gcdts.render.batch import config_differences
            out.extend(f"config.render.settings.{k}" if "(" not in k else f"config.render.{k}"
                       for k in config_differences(ca[stage], cb[stage]))
        else:
            out.extend(_diff(ca[stage], cb[stage], f"config.{stage}"))
    return out


def _same_files(a: Path, b: Path) -> str | None:
    """None when the two sample folders hold the same files byte for byte, else what differs."""
    fa = sorted(p.relative_to(a).as_posix() for p in a.rglob("*") if p.is_file())
    fb = sorted(p.relative_to(b).as_posix() for p in b.rglob("*") if p.is_file())
    if fa != fb:
        only = sorted(set(fa) ^ set(fb))
        return f"different files ({only[0]} is in one only)"
    for rel in fa:
        if not filecmp.cmp(a / rel, b / rel, shallow=False):
            return f"{rel} differs"
    return None


def _complete_ids(root: Path) -> list[str]:
    d = root / "samples"
    return sorted(p.name for p in d.iterdir() if p.is_dir()) if d.is_dir() else []


def _place(src: Path, dst: Path, link: bool, summary: MergeSummary) -> None:
    for p in sorted(src.rglob("*")):
        target = dst / p.relative_to(src)
        if p.is_dir():
            target.mkdir(parents=True, exist_ok=True)
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        if link:
            try:
                os.link(p, target)
                summary.linked_files += 1
                continue
            except OSError:
                pass                       # another filesystem, or links not allowed: copy
        shutil.copyfile(p, target)
        summary.copied_files += 1


def merge_datasets(out: str | os.PathLike, inputs, *, link: bool = True,
                   on_sample=None) -> MergeSummary:
    """Merge the datasets ``inputs`` into ``out`` (created, or a previous merge to finish)."""
    out = Path(out)
    roots = [Path(p) for p in inputs]
    if not roots:
        raise DatasetError("merge needs at least one input dataset")
    seen: dict[Path, Path] = {}
    for r in roots:
        rr = r.resolve()
        if rr in seen:
            raise DatasetError(f"named twice: {seen[rr]} and {r}", file=r)
        seen[rr] = r
        if rr == out.resolve() or out.resolve().is_relative_to(rr / "samples"):
            raise DatasetError("OUT is (inside) an input dataset", file=out)
    infos = [(r, read_dataset_json(r)) for r in roots]
    out_info = read_dataset_json(out) if (out / "dataset.json").exists() else None
    if out_info is None and out.exists() and any(p.name != ".merge.lock" for p in out.iterdir()):
        raise DatasetError("OUT exists, is not empty and is not a dataset", file=out)
    if out_info is not None and "merged_from" not in out_info:
        raise DatasetError("OUT is a dataset `gcdts merge` did not write: merge into a new "
                           "folder (name this dataset as an input to include its samples)",
                           file=out)
    named = ([(out, out_info)] if out_info is not None else []) + infos
    for i, (ra, ia) in enumerate(named):
        for rb, ib in named[i + 1:]:
            bad = config_mismatches(ia, ib)
            if bad:
                raise DatasetError(f"{ra} and {rb} disagree on {', '.join(bad[:5])}"
                                   + (f" (+{len(bad) - 5} more)" if len(bad) > 5 else "")
                                   + ": their samples were made with other settings; refusing "
                                   "to merge", file=rb / "dataset.json")

    # Plan everything before writing anything: which input gives each id, conflicts refused.
    owner: dict[str, Path] = {}
    summary = MergeSummary(out=out)
    for r in roots:
        for sid in _complete_ids(r):
            if sid in owner:
                why = _same_files(owner[sid] / "samples" / sid, r / "samples" / sid)
                if why is not None:
                    raise DatasetError(f"sample {sid} is in {owner[sid]} and {r} with different "
                                       f"content ({why}); refusing to merge", file=r / "samples" / sid)
                summary.duplicates += 1
                continue
            owner[sid] = r
    in_out = set(_complete_ids(out)) if out_info is not None else set()
    for sid in sorted(in_out & set(owner)):
        why = _same_files(out / "samples" / sid, owner[sid] / "samples" / sid)
        if why is not None:
            raise DatasetError(f"sample {sid} is in OUT and in {owner[sid]} with different content "
                               f"({why}); refusing to merge", file=out / "samples" / sid)

    out.mkdir(parents=True, exist_ok=True)
    with _locked(out / ".merge.lock"):
        if out_info is None:
            base = dict(infos[0][1])
            config: dict = {}
            for _, info in infos:
                for stage, c in (info.get("config") or {}).items():
                    config.setdefault(stage, c)
            base.update(config=config, merged_from=[str(r.resolve()) for r in roots])
            atomic_write_json(out / "dataset.json", base)
        ds = open_dataset(out)
        out_dev = os.stat(out).st_dev
        for r in roots:
            summary.per_input[str(r)] = 0
        for sid in sorted(owner):
            src = owner[sid]
            if sid in in_out:
                summary.already += 1
                continue
            with ds.staging(sid) as tmp:
                _place(src / "samples" / sid, Path(tmp),
                       link and os.stat(src).st_dev == out_dev, summary)
            summary.copied += 1
            summary.per_input[str(src)] += 1
            if on_sample:
                on_sample(sid, src)
        summary.manifest_lines = _merge_manifests(ds, roots, owner)
        _merge_splits(ds, roots, owner)
        if any((r / "stats.json").exists() for r in roots):
            from gcdts.render.batch import write_stats
            write_stats(ds, json.loads((out / "splits.json").read_text()))
    return summary


def _merge_manifests(ds: Dataset, roots: list[Path], owner: dict[str, Path]) -> int:
    lines: list[bytes] = []
    seen: set[bytes] = set()

    def take(rec: dict) -> None:
        line = json.dumps(rec, sort_keys=False).encode() + b"\n"
        key = json.dumps(rec, sort_keys=True).encode()
        if key not in seen:
            seen.add(key)
            lines.append(line)

    for rec in ds.manifest.records():
        take(rec)
    for r in roots:
        for rec in Manifest(r / "manifest.jsonl").records():
            src = owner.get(rec["id"])
            if src is None or src == r:      # its sample's lines, or a failure no input has
                take(rec)
    atomic_write_bytes(ds.manifest.path, b"".join(lines))
    return len(lines)


def _merge_splits(ds: Dataset, roots: list[Path], owner: dict[str, Path]) -> None:
    have = [r for r in [*roots, ds.root] if (r / "splits.json").exists()]
    if not have:
        return
    given: dict[Path, dict[str, str]] = {}
    for r in have:           # OUT's own splits (a rerun) last: the lowest priority
        try:
            splits = json.loads((r / "splits.json").read_text())
        except json.JSONDecodeError as exc:
            raise DatasetError(f"invalid JSON: {exc.msg}", file=r / "splits.json") from exc
        given[r] = {sid: name for name, ids in splits.items() for sid in ids}
    lookup: dict[str, str] = {}
    for sid in ds.sample_ids():
        name = given.get(owner.get(sid), {}).get(sid)
        if name is None:
            name = next((g[sid] for g in given.values() if sid in g), None)
        if name is not None:
            lookup[sid] = name
    official: dict[str, list[str]] = {}
    for sid, name in lookup.items():
        official.setdefault(name, []).append(sid)
    ds.write_splits(official)


__all__ = ["MergeSummary", "config_mismatches", "merge_datasets"]
