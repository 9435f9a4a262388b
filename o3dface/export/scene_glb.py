"""Moved: the scene writer is `o3dface.export.gltf.scene` (kept importable for old callers)."""

from .gltf.scene import _image_data, _materials, write_scene_glb  # noqa: F401

__all__ = ["write_scene_glb"]
