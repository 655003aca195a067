"""One exception family for reweaver: every error names the file and the sample it concerns."""

from __future__ import annotations

from pathlib import Path


class ReweaverError(Exception):
    """Base class: ``str(err)`` reads ``<file>: <message> (sample <id>)``."""

    def __init__(self, message: str, *, file: str | Path | None = None, sample: str | None = None):
        super().__init__(message)
        self.message = message
        self.file = str(file) if file is not None else None
        self.sample = sample

    def __str__(self) -> str:
        text = f"{self.file}: {self.message}" if self.file else self.message
        if self.sample:
            text += f" (sample {self.sample})"
        return text


class DatasetFormatError(ReweaverError):
    """A dataset (or one of its samples) cannot be read as GCD-TS format 1.x."""


class CheckpointError(ReweaverError):
    """A checkpoint or pretrained-weights file is missing, foreign or does not fit the model."""


class NonFiniteLossError(ReweaverError):
    """Training produced a NaN/inf loss; the message names the step, the terms and the samples."""
