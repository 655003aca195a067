"""kill -9 at a seeded point of a command, rerun it, and compare the dataset with an
uninterrupted run's: the one definition ``tests/test_bad_inputs.py`` and
``tools/bench_reliability.py`` share.

A command is killed with SIGKILL on its whole process group (the CLI and its workers, as a
node failure or ``kill -9`` of the job would) once ``progress()`` reports at least ``after``
finished units, plus a seeded delay so the kill lands inside the next unit.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

# Files whose bytes legitimately differ between two runs of the same command on the same inputs:
# dataset.json records when the dataset was created, manifest.jsonl the time and seconds of every
# attempt (and an interrupted run has more attempts), logs/ the render workers' own logs.
# Everything else must be byte-identical, and nothing may be left in .staging/.
TIMESTAMPED = ("dataset.json", "manifest.jsonl", "logs/")


def tree_hashes(root: str | os.PathLike, exclude=TIMESTAMPED) -> dict[str, str]:
    """sha256 of every file under ``root`` by relative path, except ``exclude`` (prefixes)."""
    root = Path(root)
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if p.is_file() and not any(rel == e or rel.startswith(e) for e in exclude):
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def done_in_manifest(root: str | os.PathLike, stage: str) -> Callable[[], int]:
    """A progress function: how many samples' last ``stage`` record in ``root/manifest.jsonl``
    is done (torn lines ignored)."""
    path = Path(root) / "manifest.jsonl"

    def count() -> int:
        if not path.is_file():
            return 0
        last = {}
        for line in path.read_bytes().splitlines():
            try:
                rec = json.loads(line)
            except (json.JSONDecodeError, UnicodeDecodeError):
                continue
            if isinstance(rec, dict) and rec.get("stage") == stage:
                last[rec.get("id")] = rec.get("status")
        return sum(s == "done" for s in last.values())
    return count


@dataclass
class Kill:
    after: int            # finished units when the kill was armed
    delay_s: float        # then this long
    killed: bool          # False: the command finished first
    units_at_kill: int
    seconds: float


def run_and_kill(cmd: list[str], progress: Callable[[], int], after: int, delay_s: float,
                 timeout_s: float = 600, cwd=None, env=None, log=None) -> Kill:
    """Start ``cmd`` in its own session; once ``progress() >= after`` wait ``delay_s`` and
    SIGKILL its process group. ``killed`` is False when it exited before."""
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=log or subprocess.DEVNULL,
                            stderr=subprocess.STDOUT, start_new_session=True)
    try:
        while progress() < after:
            if proc.poll() is not None:
                return Kill(after, delay_s, False, progress(), time.monotonic() - t0)
            if time.monotonic() - t0 > timeout_s:
                raise TimeoutError(f"{cmd[:4]}…: no progress to {after} in {timeout_s} s")
            time.sleep(0.01)
        end = time.monotonic() + delay_s
        while time.monotonic() < end and proc.poll() is None:
            time.sleep(0.005)
        if proc.poll() is not None:
            return Kill(after, delay_s, False, progress(), time.monotonic() - t0)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return Kill(after, delay_s, True, progress(), time.monotonic() - t0)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@dataclass
class KillResume:
    """An interrupted-then-resumed run against an uninterrupted one."""
    name: str
    kills: list[Kill] = field(default_factory=list)
    resume_rc: int | None = None
    files: int = 0                      # files compared
    differ: list[str] = field(default_factory=list)   # relative paths whose bytes differ
    missing: list[str] = field(default_factory=list)  # in the reference, not in the resumed run
    extra: list[str] = field(default_factory=list)    # the other way round
    notes: list[str] = field(default_factory=list)

    @property
    def matches(self) -> bool:
        return self.resume_rc == 0 and not (self.differ or self.missing or self.extra)

    def compare(self, ref: dict[str, str], got: dict[str, str]) -> None:
        self.files = len(ref)
        self.differ = sorted(k for k in ref.keys() & got.keys() if ref[k] != got[k])
        self.missing = sorted(ref.keys() - got.keys())
        self.extra = sorted(got.keys() - ref.keys())


def kill_then_resume(name: str, cmd: list[str], out: Path, ref_out: Path,
                     progress: Callable[[], int], n_units: int, rng, kills: int = 1,
                     delay_max_s: float = 0.3, resume_cmd: list[str] | None = None,
                     compare: Callable[[Path, Path, KillResume], None] | None = None,
                     cwd=None, env=None, timeout_s: float = 600, log=None) -> KillResume:
    """Run ``cmd`` (writing ``out``) and kill it ``kills`` times at seeded points (after
    distinct random numbers of finished units in [1, n_units - 1], each plus up to
    ``delay_max_s``; ``n_units`` may be less than the run's units, to kill early), rerunning it (``resume_cmd`` when given) after each kill; then run it to
    completion and compare ``out`` with ``ref_out`` (an uninterrupted run):
    :func:`tree_hashes` by default."""
    res = KillResume(name)
    points = sorted(int(x) for x in rng.choice(np.arange(1, n_units),
                                               size=min(kills, n_units - 1), replace=False))
    for after in points:
        done = progress()
        if done >= after:
            res.notes.append(f"kill point {after}: {done} of {n_units} were done already")
            continue
        k = run_and_kill(cmd if not res.kills or resume_cmd is None else resume_cmd, progress,
                         after, float(rng.uniform(0.0, delay_max_s)), timeout_s, cwd, env, log)
        res.kills.append(k)
        if not k.killed:
            res.notes.append(f"kill {len(res.kills)}: the command finished first")
            break
    final = subprocess.run(resume_cmd or cmd, cwd=cwd, env=env, stdout=log or subprocess.DEVNULL,
                           stderr=subprocess.STDOUT, timeout=timeout_s)
    res.resume_rc = final.returncode
    if compare is not None:
        compare(out, ref_out, res)
    else:
        res.compare(tree_hashes(ref_out), tree_hashes(out))
    return res
