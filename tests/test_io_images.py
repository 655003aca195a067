"""Image I/O (``gcdts/io/images.py``) and reproducible datasets: the same inputs and seed give
the same bytes, before and after the camera / image-I/O unification."""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np
import pytest

from gcdts.io.images import ImageError, read_depth, read_index, read_rgb, write_depth, write_index_png, write_png

# sha256[:16] of every file of two GCD garments mock-rendered at 64² and annotated (seed 0),
# recorded with the code before one camera module and one image module replaced the copies
# (commit d4dca13, whose EXR writer stamped the time: given the new writer's one-line header
# rule, ``spec.attribute("DateTime", 0)``, so that its bytes could be recorded at all). JSON files
# that hold absolute paths are hashed without those keys (PATH_KEYS): the data may live anywhere.
BEFORE = {
    "rand_0YN1FIW5GU/annotation.json": "07901d35a8b48f3a",
    "rand_0YN1FIW5GU/annotation.npz": "2bfb08f6154c753d",
    "rand_0YN1FIW5GU/body.ply": "aa0aa79acfb86f4a",
    "rand_0YN1FIW5GU/cameras.json": "c680803bd8b4108d",
    "rand_0YN1FIW5GU/garment.ply": "8c2ab46e968b80c2",
    "rand_0YN1FIW5GU/scene.json": "f754ee5d931336a5",
    "rand_0YN1FIW5GU/specification.json": "86e1e3e6611b3d87",
    "rand_0YN1FIW5GU/views/back.png": "c8d852b7d1a9ad23",
    "rand_0YN1FIW5GU/views/back_depth.exr": "91fc87080e62587b",
    "rand_0YN1FIW5GU/views/back_panels.png": "0bc13b8b1bc92b72",
    "rand_0YN1FIW5GU/views/front.png": "0439ca64c5659fbe",
    "rand_0YN1FIW5GU/views/front_depth.exr": "0293a2c18699b449",
    "rand_0YN1FIW5GU/views/front_panels.png": "9e45ac7a7a902582",
    "rand_0YN1FIW5GU/views/left.png": "c7ba13e1ed82912d",
    "rand_0YN1FIW5GU/views/left_depth.exr": "96eb7891b8ffd182",
    "rand_0YN1FIW5GU/views/left_panels.png": "ed395d0b4cec0356",
    "rand_0YN1FIW5GU/views/right.png": "8bc089a134b2937e",
    "rand_0YN1FIW5GU/views/right_depth.exr": "e0516a0752dff17b",
    "rand_0YN1FIW5GU/views/right_panels.png": "797af5600fcd6a8f",
    "rand_2CU0AIB2VI/annotation.json": "f0a0cbbf5028cb0c",
    "rand_2CU0AIB2VI/annotation.npz": "19facd113db4abab",
    "rand_2CU0AIB2VI/body.ply": "94626d43b7534e4f",
    "rand_2CU0AIB2VI/cameras.json": "4b11000dc12e72a6",
    "rand_2CU0AIB2VI/garment.ply": "fcdd714fa6d4b055",
    "rand_2CU0AIB2VI/scene.json": "43c448e8a729d2a8",
    "rand_2CU0AIB2VI/specification.json": "7c4d7b0de114aacc",
    "rand_2CU0AIB2VI/views/back.png": "899d6218a153a36c",
    "rand_2CU0AIB2VI/views/back_depth.exr": "2d69c8e3fe507856",
    "rand_2CU0AIB2VI/views/back_panels.png": "962983822bba13aa",
    "rand_2CU0AIB2VI/views/front.png": "a8613932e61981ea",
    "rand_2CU0AIB2VI/views/front_depth.exr": "ada15cd2de2ac355",
    "rand_2CU0AIB2VI/views/front_panels.png": "e3f91f38687f123c",
    "rand_2CU0AIB2VI/views/left.png": "e07755dc201feae3",
    "rand_2CU0AIB2VI/views/left_depth.exr": "abd2b9a12db66d9d",
    "rand_2CU0AIB2VI/views/left_panels.png": "75a89188a782a3cd",
    "rand_2CU0AIB2VI/views/right.png": "a9b1ecc35143a1b9",
    "rand_2CU0AIB2VI/views/right_depth.exr": "14aad333a98cb4d1",
    "rand_2CU0AIB2VI/views/right_panels.png": "c4dd96ac6786e0df",
}
PATH_KEYS = {"annotation.json": [("source",)], "scene.json": [("garment", "source")]}


def dataset_digest(root: Path) -> dict[str, str]:
    out = {}
    for p in sorted((root / "samples").rglob("*")):
        if not p.is_file():
            continue
        data = p.read_bytes()
        if p.name in PATH_KEYS:
            obj = json.loads(data)
            for keys in PATH_KEYS[p.name]:
                node = obj
                for k in keys[:-1]:
                    node = node[k]
                node.pop(keys[-1])
            data = json.dumps(obj, sort_keys=True).encode()
        out[p.relative_to(root / "samples").as_posix()] = hashlib.sha256(data).hexdigest()[:16]
    return out


def _mock_dataset(dirs, root):
    from gcdts.annotate.batch import Settings, annotate_dataset
    from gcdts.testing.fake_render import fake_rendered_dataset
    fake_rendered_dataset(dirs, root, size=64)
    summary, _ = annotate_dataset(root, Settings(seed=0))
    assert not summary.failed, summary.failed
    return root


def test_mock_dataset_is_byte_identical_to_the_one_written_before(gcd_sample_dirs, tmp_path):
    by = {d.name: d for d in gcd_sample_dirs}
    dirs = [by["rand_2CU0AIB2VI"], by["rand_0YN1FIW5GU"]]
    got = dataset_digest(_mock_dataset(dirs, tmp_path / "a"))
    assert got == BEFORE
    # and again, in another folder: nothing depends on the time or the place
    assert dataset_digest(_mock_dataset(dirs, tmp_path / "b")) == got


def test_depth_exr_round_trip_has_no_date_and_same_bytes(tmp_path):
    import OpenImageIO as oiio
    depth = np.full((5, 7), np.inf, np.float32)
    depth[1:4, 2:5] = np.linspace(1.0, 2.0, 9, dtype=np.float32).reshape(3, 3)
    write_depth(tmp_path / "a.exr", depth)
    time.sleep(1.1)                                     # the old header had one-second dates
    write_depth(tmp_path / "b.exr", depth)
    assert (tmp_path / "a.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()
    back = read_depth(tmp_path / "a.exr")
    assert back.dtype == np.float32 and np.array_equal(back, depth)
    inp = oiio.ImageInput.open(str(tmp_path / "a.exr"))
    spec = inp.spec()
    assert tuple(spec.channelnames) == ("Z",) and spec.getattribute("DateTime") is None
    inp.close()
    # no date attribute in the header at all, not even an empty one
    header = (tmp_path / "a.exr").read_bytes()[:1000]
    assert b"capDate" not in header and b"DateTime" not in header and b"channels" in header
    assert not [p for p in tmp_path.iterdir() if "tmp" in p.name]      # renamed into place


def test_png_round_trip_and_errors_name_the_file(tmp_path):
    rgb = np.random.default_rng(0).integers(0, 256, (6, 8, 3), dtype=np.uint8)
    index = np.arange(48, dtype=np.int64).reshape(6, 8) * 1000
    write_png(tmp_path / "rgb.png", rgb)
    write_index_png(tmp_path / "idx.png", index)
    assert np.array_equal(read_rgb(tmp_path / "rgb.png"), rgb)
    assert np.array_equal(read_index(tmp_path / "idx.png"), index)
    with pytest.raises(ImageError, match="single-channel") as e:
        read_index(tmp_path / "rgb.png")
    assert "rgb.png" in str(e.value)
    (tmp_path / "cut.png").write_bytes((tmp_path / "rgb.png").read_bytes()[:40])
    with pytest.raises(ImageError, match="cut.png"):
        read_rgb(tmp_path / "cut.png")
    with pytest.raises(ImageError, match="missing.exr"):
        read_depth(tmp_path / "missing.exr")
    with pytest.raises(ImageError, match="out of range"):
        write_index_png(tmp_path / "bad.png", np.array([[70000]]))
