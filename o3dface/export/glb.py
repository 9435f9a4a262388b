"""Moved: the GLB container is `o3dface.export.gltf.container` (kept importable for old callers)."""

from .gltf.container import *  # noqa: F401,F403
from .gltf.container import __all__  # noqa: F401
