"""Image files of a dataset, read and written in one place: 8-bit RGB PNGs, 16-bit index PNGs,
float32 depth EXRs (and the renderer's multilayer pass EXRs).

Writes are atomic (a temporary name in the same folder, then a rename) and reproducible: the
same pixels always give the same bytes. PNGs carry no metadata; depth EXRs carry no date
(``capDate``) header at all (OpenImageIO stamps the current time unless told otherwise).
Every failure is an :class:`ImageError` naming the file.
"""

from __future__ import annotations

import io
import os
import secrets
import struct
from pathlib import Path

import numpy as np

from gcdts.errors import GcdtsError

PNG_COMPRESS_LEVEL = 6


class ImageError(GcdtsError):
    """An image file is missing, unreadable, or not what the dataset format says."""


# -------------------------------------------------------------------------------------- PNG

def _open_png(path: Path):
    from PIL import Image, UnidentifiedImageError
    if not path.is_file():
        raise ImageError("image not found", file=path)
    try:
        im = Image.open(path)
        im.load()
    # Pillow reports a broken PNG as OSError, SyntaxError ("broken PNG file") or struct.error
    except (OSError, UnidentifiedImageError, ValueError, SyntaxError, struct.error) as exc:
        raise ImageError(f"cannot decode image: {exc}", file=path) from None
    return im


def read_rgb(path: str | os.PathLike, with_info: bool = False):
    """[H, W, 3] uint8 (any PNG / JPEG mode converted to RGB); with ``with_info`` also the
    file's text chunks as a dict."""
    path = Path(path)
    im = _open_png(path)
    with im:
        rgb = np.array(im.convert("RGB"))          # a writable copy
        info = dict(im.info)
    return (rgb, info) if with_info else rgb


def read_index(path: str | os.PathLike) -> np.ndarray:
    """A single-channel (16-bit) index map → [H, W] int32."""
    path = Path(path)
    with _open_png(path) as im:
        arr = np.asarray(im)
    if arr.ndim != 2:
        raise ImageError(f"index map must be single-channel, got shape {arr.shape}", file=path)
    return arr.astype(np.int32)


def png_bytes(array: np.ndarray) -> bytes:
    """PNG encoding of [H, W, 3] uint8, [H, W] uint8 or [H, W] uint16, no metadata."""
    from PIL import Image
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(array)).save(buf, format="PNG",
                                                      compress_level=PNG_COMPRESS_LEVEL)
    return buf.getvalue()


def write_png(path: str | os.PathLike, array: np.ndarray) -> None:
    """Write ``array`` (see :func:`png_bytes`) to ``path`` atomically."""
    from gcdts.dataset.store import atomic_write_bytes
    array = np.asarray(array)
    if array.dtype not in (np.uint8, np.uint16) or array.ndim not in (2, 3):
        raise ImageError(f"cannot write a {array.dtype} array of shape {array.shape} as PNG",
                         file=path)
    atomic_write_bytes(path, png_bytes(array))


def write_index_png(path: str | os.PathLike, index: np.ndarray) -> None:
    """An index map (0 background, 1 body, 2 + k panel k) as a 16-bit PNG."""
    index = np.asarray(index)
    if index.size and (index.min() < 0 or index.max() > 65535):
        raise ImageError(f"index map values out of range [{index.min()}, {index.max()}]", file=path)
    write_png(path, index.astype(np.uint16))


# -------------------------------------------------------------------------------------- EXR

def _oiio():
    import OpenImageIO as oiio
    return oiio


def read_depth(path: str | os.PathLike) -> np.ndarray:
    """The ``Z`` channel of an EXR (or its only channel) → [H, W] float32."""
    oiio = _oiio()
    path = Path(path)
    if not path.is_file():
        raise ImageError("depth map not found", file=path)
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise ImageError(f"cannot open depth map: {oiio.geterror()}", file=path)
    try:
        spec = inp.spec()
        names = list(spec.channelnames)
        data = inp.read_image(format="float")
    finally:
        inp.close()
    if data is None:
        raise ImageError("cannot read depth map pixels", file=path)
    data = np.asarray(data, np.float32).reshape(spec.height, spec.width, spec.nchannels)
    pick = [i for i, n in enumerate(names) if n == "Z" or n.endswith(".Z")]
    if pick:
        return data[..., pick[0]]
    if spec.nchannels == 1:
        return data[..., 0]
    raise ImageError(f"depth map has no 'Z' channel (channels: {', '.join(names)})", file=path)


def write_depth(path: str | os.PathLike, depth: np.ndarray) -> None:
    """[H, W] depth (metres, +inf background) as a float32 single-channel ``Z`` EXR (ZIP),
    written atomically, with no date in the header."""
    oiio = _oiio()
    path = Path(path)
    depth = np.ascontiguousarray(depth, np.float32)
    if depth.ndim != 2:
        raise ImageError(f"depth must be [H, W], got shape {depth.shape}", file=path)
    spec = oiio.ImageSpec(depth.shape[1], depth.shape[0], 1, "float")
    spec.channelnames = ("Z",)
    spec.attribute("compression", "zip")
    # OpenImageIO stamps the current time (an EXR ``capDate``) unless DateTime is set; an empty
    # string is still written (an empty ``capDate``), a non-string value is not written at all:
    # no date in the header, so identical depth gives identical bytes.
    spec.attribute("DateTime", 0)
    # OpenImageIO picks the format by the extension, so the temporary name ends in .exr
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(3)}.tmp.exr")
    out = oiio.ImageOutput.create(str(tmp))
    try:
        if out is None or not out.open(str(tmp), spec):
            raise ImageError(f"cannot write EXR: {oiio.geterror()}", file=path)
        ok = out.write_image(depth[..., None])      # [H, W, C]: a 2D array is misread
        out.close()
        if not ok:
            raise ImageError(f"cannot write EXR: {oiio.geterror()}", file=path)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def read_exr_parts(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Every part (subimage) of a multilayer EXR → {lower-case part name: [H, W] float32 of its
    first channel}."""
    oiio = _oiio()
    path = Path(path)
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise ImageError(f"cannot read the EXR: {oiio.geterror()}", file=path)
    out = {}
    try:
        k = 0
        while inp.seek_subimage(k, 0):
            spec = inp.spec()
            name = spec.getattribute("name") or f"part{k}"
            px = inp.read_image(k, 0, 0, spec.nchannels, "float")
            if px is None:
                raise ImageError(f"cannot read part {name!r}: {inp.geterror()}", file=path)
            out[name.lower()] = np.asarray(px).reshape(spec.height, spec.width, spec.nchannels)[..., 0]
            k += 1
    finally:
        inp.close()
    return out
