"""kill -9 at seeded points of ``gcdts annotate``, then rerun: the dataset's files equal an
uninterrupted run's byte for byte (gcdts/testing/reliability.py; tools/bench_reliability.py does
the same for a Cycles render and a training run)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from conftest import REPO
from gcdts.testing.reliability import (TIMESTAMPED, done_in_manifest, kill_then_resume,
                                       tree_hashes)


def _annotate(garments, out):
    return [sys.executable, "-m", "gcdts", "annotate", "--garments", str(garments), "--out",
            str(out)]


def test_annotate_killed_twice_then_rerun_equals_an_uninterrupted_run(tmp_path, gcd_sample_dirs):
    garments = gcd_sample_dirs[0].parent
    ref = tmp_path / "ref"
    subprocess.run(_annotate(garments, ref), check=True, cwd=REPO, capture_output=True)
    out = tmp_path / "run"
    # kill points drawn among 1..3 finished samples, at most 20 ms later: at least two samples
    # (0.03-0.13 s each, docs/benchmarks.md) are still to do, so the kill lands in the run
    r = kill_then_resume("annotate", _annotate(garments, out), out, ref,
                         done_in_manifest(out, "annotate"), len(gcd_sample_dirs) - 1,
                         np.random.default_rng(17), kills=2, delay_max_s=0.02, cwd=REPO)
    assert r.kills and r.kills[0].killed, r.notes
    assert 1 <= r.kills[0].units_at_kill < len(gcd_sample_dirs)
    assert r.resume_rc == 0
    assert r.matches, (r.differ, r.missing, r.extra)
    # every sample's three files, splits.json and the (empty) lock file; nothing in .staging
    compared = tree_hashes(ref)
    assert r.files == len(compared) == 3 * len(gcd_sample_dirs) + 2
    assert {k for k in compared if not k.startswith("samples/")} == {"splits.json", ".dataset.lock"}
    assert not [k for k in tree_hashes(out, ()) if k.startswith(".staging/")]


def test_the_comparison_sees_a_torn_or_leftover_file(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for root in (a, b):
        (root / "samples" / "s").mkdir(parents=True)
        (root / "samples" / "s" / "annotation.npz").write_bytes(b"0123456789")
        (root / "dataset.json").write_text(f'{{"created": "{root.name}"}}')
    assert tree_hashes(a) == tree_hashes(b)                 # dataset.json is timestamped
    assert "dataset.json" in TIMESTAMPED
    (b / "samples" / "s" / "annotation.npz").write_bytes(b"01234")          # torn
    (b / ".staging").mkdir()
    (b / ".staging" / "half").write_bytes(b"x")                               # left behind
    ha, hb = tree_hashes(a), tree_hashes(b)
    assert ha["samples/s/annotation.npz"] != hb["samples/s/annotation.npz"]
    assert set(hb) - set(ha) == {".staging/half"}
