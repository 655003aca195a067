"""Shared fixtures. Real data comes from ../shared/data (CI has ../shared beside the clone);
tests that need it skip with a clear reason when it is absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("GCDTS_SHARED_DATA", REPO.parent / "shared" / "data"))
GCD_SAMPLES = SHARED_DATA / "gcd" / "samples"
GCD_SPECS = SHARED_DATA / "gcd" / "specs"
GC_ASSETS = SHARED_DATA / "garmentcode"
LEGACY = SHARED_DATA / "legacy"
EXAMPLES = REPO / "gcdts" / "data" / "examples"


def _need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"real data not found at {path} (put the project's ../shared beside the clone "
                    "or set GCDTS_SHARED_DATA)")
    return path


@pytest.fixture(scope="session")
def gcd_sample_dirs() -> list[Path]:
    _need(GCD_SAMPLES)
    dirs = sorted(p for p in GCD_SAMPLES.iterdir() if p.is_dir() and p.name.startswith("rand_"))
    assert len(dirs) == 5
    return dirs


@pytest.fixture(scope="session")
def gcd_spec_files() -> list[Path]:
    _need(GCD_SPECS)
    return sorted(GCD_SPECS.glob("*/*_specification.json"))


@pytest.fixture(scope="session")
def garmentcode_assets() -> Path:
    return _need(GC_ASSETS)


@pytest.fixture(scope="session")
def legacy_dir() -> Path:
    return _need(LEGACY)


def pytest_collection_modifyitems(config, items):
    """Tests marked ``blender`` skip with a reason when bpy is not importable."""
    import importlib.util
    if importlib.util.find_spec("bpy") is not None:
        return
    skip = pytest.mark.skip(reason="bpy (Blender as a module) is not installed")
    for item in items:
        if "blender" in item.keywords:
            item.add_marker(skip)


# ----------------------------------------------------------------------------- reweaver datasets

def _write_stats(root: Path) -> None:
    from gcdts.testing.fake_render import write_stats
    write_stats(root)


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory, gcd_sample_dirs) -> Path:
    """The five GCD samples mock-rendered at 56² (numpy renderer, no Blender) and annotated:
    a complete GCD-TS dataset in seconds, for the reader and training tests."""
    from gcdts.annotate.batch import Settings, annotate_dataset
    from gcdts.testing.fake_render import fake_rendered_dataset
    root = tmp_path_factory.mktemp("reweaver") / "ds"
    fake_rendered_dataset(gcd_sample_dirs, root, size=56)
    summary, _ = annotate_dataset(root, Settings(seed=0))
    assert not summary.failed, summary.failed
    _write_stats(root)
    return root


@pytest.fixture(scope="session")
def rendered8(tmp_path_factory, gcd_sample_dirs) -> Path:
    """Eight garments rendered with Blender at 56² and annotated: the five GCD samples and three
    built-in garments draped on Anny bodies (``gcdts synth``, seed 0, further draws until three
    pass, as ``gcdts demo`` does; first recipe only: the fallbacks rescue none of these draws and
    cost minutes)."""
    import subprocess
    import sys
    pytest.importorskip("bpy")
    base = tmp_path_factory.mktemp("rendered8")
    garments = base / "garments"
    made: list[Path] = []
    drawn = 0
    while len(made) < 3 and drawn < 9:
        want = 3 - len(made)
        subprocess.run([sys.executable, "-m", "gcdts", "synth", "--n", str(want), "--start",
                        str(drawn), "--seed", "0", "--out", str(garments), "--workers", "2",
                        "--skip-failed", "--no-fallback"], check=False)
        drawn += want
        made = sorted(p for p in (garments / "samples").iterdir() if p.is_dir()) \
            if (garments / "samples").is_dir() else []
    assert len(made) == 3, f"only {len(made)} of {drawn} built-in garments draped"
    ds = base / "ds"
    subprocess.run([sys.executable, "-m", "gcdts", "render", "--garments", str(gcd_sample_dirs[0].parent),
                    "--garments", str(garments / "samples"), "--out", str(ds), "--resolution", "56",
                    "--seed", "0"], check=True)
    subprocess.run([sys.executable, "-m", "gcdts", "annotate", str(ds)], check=True)
    return ds
