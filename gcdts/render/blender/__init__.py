"""The Blender adapter: a fully specified scene description (``scene.json`` content + arrays)
in, image files out. Nothing random happens here; this package and ``gcdts.drape.blender`` are
the only places that import ``bpy``.

Entry point: :func:`gcdts.render.blender.engine.render_views`.
"""

from __future__ import annotations

from gcdts.errors import GcdtsError


class BlenderError(GcdtsError):
    """bpy is missing or Blender refused the scene."""


def import_bpy():
    """``bpy`` with a clear message when Blender-as-a-module is not installed."""
    try:
        import bpy  # noqa: F401
    except ImportError as exc:          # pragma: no cover - depends on the environment
        raise BlenderError("bpy (Blender as a Python module) is not installed: "
                           "pip install bpy==5.0.1 (Python 3.11), or `pip install gcdts[blender]` "
                           f"(import bpy: {type(exc).__name__}: {exc})") from exc
    return bpy
