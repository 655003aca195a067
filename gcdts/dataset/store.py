"""The on-disk GCD-TS dataset: layout, ``dataset.json``, the manifest, atomic sample writes, splits.

Layout (DATASET.md; the full format is in ``docs/format.md``)::

    <dataset>/dataset.json  manifest.jsonl  splits.json  stats.json  samples/<id>/...  .staging/

Rules that keep a run from ever being lost:

- a sample is built in ``.staging/<id>.<pid>.<random>/`` and renamed to ``samples/<id>/`` only
  when complete (``rename`` is atomic on one filesystem), so ``samples/`` holds only whole samples;
- single files that change in place (annotations of a rendered sample, JSON indexes) are written to
  a temporary name and ``os.replace``-d;
- the manifest is append-only JSON lines (one per attempt, last line per id wins), written with
  ``O_APPEND`` under an exclusive ``flock`` so concurrent workers never interleave lines; a torn
  last line (killed mid-write) is skipped when read.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import logging
import os
import re
import secrets
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from gcdts import __version__
from gcdts.errors import GcdtsError

log = logging.getLogger(__name__)

FORMAT_VERSION = "1.0"
VIEWS = ("front", "back", "left", "right")
SPLIT_RATIOS = (("train", 8), ("val", 1), ("test", 1))


class DatasetError(GcdtsError):
    """A dataset folder is missing, of an unknown version, or inconsistent."""


# ----------------------------------------------------------------------------- small file helpers

def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(3)}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def atomic_write_json(path: str | os.PathLike, obj, indent: int | None = 1) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=indent, sort_keys=False) + "\n").encode())


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            b = fh.read(chunk)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def derive_seed(dataset_seed: int, sample_id: str, purpose: str) -> int:
    """``seed(sample) = hash(dataset_seed, sample_id, purpose)`` as a 63-bit integer."""
    h = hashlib.blake2b(f"{int(dataset_seed)}/{sample_id}/{purpose}".encode(), digest_size=8)
    return int.from_bytes(h.digest(), "little") >> 1


def shard_of(sample_id: str, n_shards: int) -> int:
    """Which of ``n_shards`` job-array shards a sample belongs to (stable hash of the id)."""
    h = hashlib.blake2b(f"gcdts-shard/{sample_id}".encode(), digest_size=8).digest()
    return int.from_bytes(h, "little") % int(n_shards)


def parse_shard(text: str | None) -> tuple[int, int] | None:
    """``"i/N"`` (0 ≤ i < N) → (i, N); None → None."""
    if text is None:
        return None
    try:
        i, n = (int(x) for x in str(text).split("/"))
    except ValueError:
        raise DatasetError(f"--shard must look like i/N (e.g. 3/16), got {text!r}") from None
    if not (n >= 1 and 0 <= i < n):
        raise DatasetError(f"--shard {text}: need 0 <= i < N")
    return i, n


def select_shard(items, shard: tuple[int, int] | None, key=None) -> list:
    """The items of shard ``(i, N)`` (all of them when ``shard`` is None), in their order.
    ``key(item)`` gives an item's sample id (default: the item is the id). Every stage's
    ``--shard i/N`` goes through here, so the N shards of any list of ids are disjoint, cover it
    and never depend on the list's order, size or the machine (a stable hash of the id)."""
    items = list(items)
    if shard is None:
        return items
    i, n = shard
    key = key or (lambda item: item)
    return [item for item in items if shard_of(key(item), n) == i]


def staging_host() -> str:
    """This machine's name as used in staging folder names (letters, digits, '-')."""
    import socket
    return re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname()) or "host"


def split_of(sample_id: str, salt: str = "gcdts-split") -> str:
    """8:1:1 train/val/test from a hash of the id: stable when samples are added or removed."""
    h = int.from_bytes(hashlib.blake2b(f"{salt}/{sample_id}".encode(), digest_size=8).digest(), "little")
    r = h % sum(w for _, w in SPLIT_RATIOS)
    for name, w in SPLIT_RATIOS:
        if r < w:
            return name
        r -= w
    raise AssertionError


# ------------------------------------------------------------------------------------- manifest

class Manifest:
    """``manifest.jsonl``: one JSON object per line, ``{"id", "status", ...}``."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._warned: set[int] = set()      # bad line numbers already logged

    def append(self, record: dict) -> None:
        record = {"time": round(time.time(), 3), **record}
        line = (json.dumps(record, sort_keys=False) + "\n").encode()
        fd = os.open(self.path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            size = os.fstat(fd).st_size
            if size and os.pread(fd, 1, size - 1) != b"\n":
                line = b"\n" + line        # a writer was killed mid-line: never glue onto it
            os.write(fd, line)
            os.fsync(fd)
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    def records(self) -> Iterator[dict]:
        if not self.path.exists():
            return
        with open(self.path, "rb") as fh:
            for n, raw in enumerate(fh, 1):
                try:
                    rec = json.loads(raw)
                except (json.JSONDecodeError, UnicodeDecodeError):
                    # a torn line from a killed writer (append() starts the next record on a
                    # new line), or a damaged file: skipped, its sample counts as not done
                    if raw.strip() and n not in self._warned:
                        self._warned.add(n)
                        log.warning("%s: line %d is not JSON (skipped: a writer killed "
                                    "mid-line, or a damaged file)", self.path, n)
                    continue
                if isinstance(rec, dict) and "id" in rec:
                    yield rec

    def latest(self, stage: str | None = None) -> dict[str, dict]:
        """Last record per sample id (optionally only records of one ``stage``)."""
        out: dict[str, dict] = {}
        for rec in self.records():
            if stage is None or rec.get("stage") == stage:
                out[rec["id"]] = rec
        return out


# --------------------------------------------------------------------------------------- dataset

@dataclass
class Dataset:
    root: Path

    @property
    def samples_dir(self) -> Path:
        return self.root / "samples"

    @property
    def manifest(self) -> Manifest:
        return Manifest(self.root / "manifest.jsonl")

    def sample_dir(self, sample_id: str) -> Path:
        check_sample_id(sample_id)
        return self.samples_dir / sample_id

    def sample_ids(self) -> list[str]:
        """Ids of complete samples (folders under ``samples/``), sorted."""
        if not self.samples_dir.is_dir():
            return []
        return sorted(p.name for p in self.samples_dir.iterdir() if p.is_dir())

    @property
    def info(self) -> dict:
        return read_dataset_json(self.root)

    @contextlib.contextmanager
    def staging(self, sample_id: str, replace: bool = False):
        """Build a sample in a private temporary folder; on success it is renamed into
        ``samples/<id>``; on any exception it is removed and nothing under ``samples/`` changes.
        With ``replace`` an existing sample is swapped out (old one removed after the rename)."""
        final = self.sample_dir(sample_id)
        stage_root = self.root / ".staging"
        stage_root.mkdir(parents=True, exist_ok=True)
        # <id>.<pid>.<host>-<random>: a cleaner only removes folders of dead processes of its
        # own machine (job-array shards may share the dataset over a network filesystem).
        tmp = stage_root / f"{sample_id}.{os.getpid()}.{staging_host()}-{secrets.token_hex(4)}"
        tmp.mkdir()
        try:
            yield tmp
            self.samples_dir.mkdir(parents=True, exist_ok=True)
            if final.exists():
                if not replace:
                    raise DatasetError(f"sample {sample_id} already exists", file=final)
                old = stage_root / f"{sample_id}.old.{secrets.token_hex(4)}"
                os.rename(final, old)
                os.rename(tmp, final)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.rename(tmp, final)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)

    def clean_staging(self) -> int:
        """Remove leftovers of killed runs (call when no other process writes this dataset)."""
        stage_root = self.root / ".staging"
        if not stage_root.is_dir():
            return 0
        n = 0
        for p in stage_root.iterdir():
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
            n += 1
        return n

    def write_splits(self, official: dict[str, list[str]] | None = None) -> dict[str, list[str]]:
        """``splits.json`` over the complete samples: hash-based 8:1:1, or a given official split
        (samples it does not list fall back to the hash rule)."""
        lookup = {}
        for name, ids in (official or {}).items():
            for i in ids:
                lookup[i] = name
        splits: dict[str, list[str]] = {name: [] for name, _ in SPLIT_RATIOS}
        for sid in self.sample_ids():
            splits.setdefault(lookup.get(sid, split_of(sid)), []).append(sid)
        atomic_write_json(self.root / "splits.json", splits)
        return splits


@contextlib.contextmanager
def _locked(path: Path):
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


DEFAULT_GARMENT_TEXTURE = "tileable"     # what scenes from before the option were rendered with


def scene_garment_texture(scene: dict) -> str:
    """The garment texture mode a ``scene.json`` records (``render.garment_texture``; tileable
    for scenes written before the option)."""
    mode = (scene.get("render") or {}).get("garment_texture") if isinstance(scene, dict) else None
    return str(mode or DEFAULT_GARMENT_TEXTURE)


def sample_garment_texture(sample_dir: str | os.PathLike) -> str:
    """:func:`scene_garment_texture` of ``sample_dir/scene.json`` (tileable when unreadable)."""
    try:
        return scene_garment_texture(json.loads((Path(sample_dir) / "scene.json").read_text()))
    except (OSError, json.JSONDecodeError):
        return DEFAULT_GARMENT_TEXTURE


def check_sample_id(sample_id: str) -> None:
    """Ids become folder names: no separators, no dot-dot, no hidden names."""
    if (not sample_id or "/" in sample_id or "\\" in sample_id or sample_id.startswith(".")
            or sample_id != sample_id.strip() or "\0" in sample_id):
        raise DatasetError(f"invalid sample id {sample_id!r}")


def read_dataset_json(root: str | os.PathLike) -> dict:
    path = Path(root) / "dataset.json"
    if not path.is_file():
        raise DatasetError("not a GCD-TS dataset (no dataset.json)", file=root)
    try:
        info = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(f"invalid JSON: {exc.msg}", file=path) from exc
    version = str(info.get("format_version", ""))
    if version.split(".")[0] != FORMAT_VERSION.split(".")[0]:
        raise DatasetError(f"dataset format version {version or '(none)'} is not supported "
                           f"(this gcdts reads {FORMAT_VERSION.split('.')[0]}.x)", file=path)
    return info


def open_dataset(root: str | os.PathLike, *, create: bool = False, config: dict | None = None,
                 stage: str | None = None) -> Dataset:
    """Open (or create) a dataset folder. ``config`` is recorded under ``config[stage]`` in
    ``dataset.json`` (each stage keeps the whole configuration it ran with)."""
    root = Path(root)
    path = root / "dataset.json"
    if not path.exists() and not create:
        raise DatasetError("not a GCD-TS dataset (no dataset.json)", file=root)
    if path.exists() and (config is None or stage is None):
        read_dataset_json(root)          # refuses unknown versions; writes nothing
        return Dataset(root)
    root.mkdir(parents=True, exist_ok=True)
    # Stages may start on one dataset at the same time: read-modify-write under a lock so no
    # stage's recorded config is lost.
    with _locked(root / ".dataset.lock"):
        if not path.exists():
            info = {"format_version": FORMAT_VERSION, "generator": f"gcdts {__version__}",
                    "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                    "views": list(VIEWS), "config": {}}
            atomic_write_json(path, info)
        info = read_dataset_json(root)
        if config is not None and stage is not None:
            info.setdefault("config", {})[stage] = config
            info["generator"] = f"gcdts {__version__}"
            atomic_write_json(path, info)
    return Dataset(root)
