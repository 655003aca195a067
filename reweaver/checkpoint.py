"""Checkpoints: written atomically (temporary file, fsync, rename), read with
``torch.load(weights_only=True)`` (no code runs on load), the whole config inside.

Content: ``{"format": "reweaver-checkpoint", "version": 1, "config": Config.to_dict(),
"model": state_dict, "optimizer", "scheduler", "progress": {"step", "epoch", "batch"},
"rng": {...}, "meta": {...}}``; ``optimizer``/``scheduler``/``rng`` are absent in an exported
model-only file.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

import torch

from reweaver.config import Config
from reweaver.errors import CheckpointError

FORMAT = "reweaver-checkpoint"
VERSION = 1


def save_checkpoint(path: str | Path, payload: dict) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(3)}.tmp")
    try:
        with open(tmp, "wb") as fh:
            torch.save({"format": FORMAT, "version": VERSION, **payload}, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def load_checkpoint(path: str | Path, map_location="cpu") -> dict:
    """The checkpoint dict, after checking it is one of ours. Never unpickles code."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError("no such checkpoint", file=path)
    try:
        ck = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:                     # noqa: BLE001 — torn, foreign or unsafe file
        raise CheckpointError(f"not a readable checkpoint ({type(exc).__name__}: "
                              f"{str(exc).splitlines()[0] if str(exc) else ''})", file=path) from None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise CheckpointError("not a reweaver checkpoint", file=path)
    if ck.get("version") != VERSION:
        raise CheckpointError(f"checkpoint version {ck.get('version')} is not supported "
                              f"(this reweaver reads {VERSION})", file=path)
    try:
        ck["config_obj"] = Config.from_dict(ck["config"])
    except (KeyError, ValueError, TypeError) as exc:
        raise CheckpointError(f"checkpoint config is invalid: {exc}", file=path) from None
    return ck


def load_model(path: str | Path, device="cpu"):
    """(model in eval mode, Config) from a checkpoint file."""
    from reweaver.models.reweaver import build_model
    ck = load_checkpoint(path)
    cfg = ck["config_obj"]
    model = build_model(cfg.model)
    try:
        model.load_state_dict(ck["model"], strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"weights do not fit the model its config describes: "
                              f"{str(exc).splitlines()[0]}", file=path) from None
    return model.to(device).eval(), cfg
