"""Reading and writing ``annotation.npz`` / ``annotation.json``.

The npz is written byte-for-byte deterministically: keys in a fixed order, uncompressed
(``ZIP_STORED``), every member dated 1980-01-01 with fixed permissions, so the same arrays always
give the same file (``numpy.savez`` stamps the current time). Both files go to a temporary name
and are renamed into place, the npz first: ``annotation.json`` records the npz's sha256, so a
reader (and the skip logic) can tell a complete pair from one interrupted between the renames.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path

import numpy as np

from gcdts.dataset.store import atomic_write_bytes

NPZ = "annotation.npz"
JSON = "annotation.json"
_DATE = (1980, 1, 1, 0, 0, 0)


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """A numpy-readable ``.npz`` of ``arrays`` (in dict order), identical for identical arrays."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for key, arr in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_DATE)
            info.compress_type = zipfile.ZIP_STORED
            info.external_attr = 0o644 << 16
            info.create_system = 3
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def json_bytes(meta: dict) -> bytes:
    return (json.dumps(meta, indent=1, sort_keys=False, allow_nan=False) + "\n").encode()


def write_annotation(folder: str | Path, arrays: dict[str, np.ndarray], meta: dict) -> dict:
    """Write both files into ``folder``; returns {file name: sha256}."""
    folder = Path(folder)
    data = npz_bytes(arrays)
    npz_sha = hashlib.sha256(data).hexdigest()
    meta = dict(meta, npz_sha256=npz_sha)
    text = json_bytes(meta)
    atomic_write_bytes(folder / NPZ, data)
    atomic_write_bytes(folder / JSON, text)
    return {NPZ: npz_sha, JSON: hashlib.sha256(text).hexdigest()}


def read_annotation(folder: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """(arrays, meta) of a sample folder. Never unpickles (``allow_pickle=False``). A missing,
    torn or non-annotation file raises :class:`AnnotationError` naming it."""
    from gcdts.annotate.errors import AnnotationError
    folder = Path(folder)
    try:
        meta = json.loads((folder / JSON).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise AnnotationError(f"unreadable {JSON} ({type(exc).__name__}: {exc})",
                              file=folder / JSON, sample=folder.name) from None
    try:
        with np.load(folder / NPZ, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise AnnotationError(f"unreadable {NPZ} ({type(exc).__name__}: {exc}): torn or not "
                              "an annotation; re-run gcdts annotate", file=folder / NPZ,
                              sample=folder.name) from None
    return arrays, meta


def annotation_is_current(folder: str | Path, inputs_digest: str) -> bool:
    """True when the folder holds a complete annotation made from inputs with this digest."""
    folder = Path(folder)
    try:
        meta = json.loads((folder / JSON).read_text())
        data = (folder / NPZ).read_bytes()
    except (OSError, json.JSONDecodeError):
        return False
    return (meta.get("inputs_digest") == inputs_digest
            and meta.get("npz_sha256") == hashlib.sha256(data).hexdigest())
