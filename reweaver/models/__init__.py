"""The ReWeaver network and its training objective (imports torch)."""

from reweaver.models.reweaver import ReWeaver, build_model

__all__ = ["ReWeaver", "build_model"]
