"""Moved: the morph-target bases are `o3dface.export.gltf.basis` (kept importable for old callers)."""

from .gltf.basis import *  # noqa: F401,F403
from .gltf.basis import __all__  # noqa: F401
