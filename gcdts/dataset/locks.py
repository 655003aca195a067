"""What every batch stage shares about its run: one writer per folder (an advisory lock), whether
a recorded process still runs, and the failure record of a sample."""

from __future__ import annotations

import contextlib
import fcntl
import os
import traceback
from pathlib import Path

from gcdts.errors import GcdtsError


@contextlib.contextmanager
def exclusive_lock(path: Path, busy: str):
    """Hold an exclusive ``flock`` on ``path`` (created) for the block; raise
    ``DatasetError(busy)`` naming the folder when another process holds it."""
    from gcdts.dataset.store import DatasetError
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DatasetError(busy, file=path.parent) from None
        yield
    finally:
        os.close(fd)


def process_alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, e.g. a killed worker nobody reaped, does not)."""
    stat = Path(f"/proc/{pid}/stat")
    if stat.parent.parent.is_dir() and Path("/proc/self").exists():
        try:
            state = stat.read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            return False
        return state not in ("Z", "X")
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def error_record(exc: BaseException) -> dict:
    """The manifest's ``error`` of a failed sample: our errors by their message; a bug or an
    unforeseen input still one failed sample, with where it happened."""
    if isinstance(exc, GcdtsError):
        return {"type": type(exc).__name__, "message": str(exc)}
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
    return {"type": type(exc).__name__, "message": f"{exc}{where}"}
