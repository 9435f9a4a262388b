"""Atomic file writes: a temp file in the same folder, flushed, fsynced, then renamed.

A reader never sees a half-written file, and a crash or kill leaves the old file (or none),
never a truncated one. Every writer in o3dface goes through here, and so every write is
confined: inside `confine_writes(out)` (a take's run) a destination that lies outside `out`,
symlinks resolved, is refused with `OutsideOutput` before anything is created. Names that come
from an input (texture files, part, take and target names) become one path component with
`safe_name` first.
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import os
import re
import tempfile
import unicodedata
from pathlib import Path

__all__ = ["atomic_path", "write_bytes", "write_text", "write_json", "save_npz", "confine_writes", "check_output",
           "safe_name", "OutsideOutput"]

_ROOT = contextvars.ContextVar("o3dface_output_root", default=None)


class OutsideOutput(ValueError):
    """A write refused because its destination lies outside the output folder."""


@contextlib.contextmanager
def confine_writes(root):
    """Within the block every write through this module must land inside folder `root`
    (symlinks resolved: a link in `root` pointing elsewhere is refused too)."""
    token = _ROOT.set(os.path.realpath(os.path.abspath(root)))
    try:
        yield
    finally:
        _ROOT.reset(token)


def check_output(path):
    """`path` as a Path, or OutsideOutput when a `confine_writes` root is set and `path`
    (its folders' symlinks and '..' resolved) lies outside it."""
    root = _ROOT.get()
    path = Path(path)
    if root is not None:
        real = os.path.realpath(os.path.abspath(path))
        if real != root and not real.startswith(root.rstrip(os.sep) + os.sep):
            raise OutsideOutput(f"{path}: refused, outside the output folder {root} (to {real})")
    return path


_RESERVED = {"CON", "PRN", "AUX", "NUL", *(f"COM{i}" for i in range(1, 10)), *(f"LPT{i}" for i in range(1, 10))}


def safe_name(name, default="unnamed", max_len=80):
    """One safe path component from a name an input chose: letters, digits, '-', '_', '.' and
    spaces kept (Unicode letters too), everything else (separators, NUL, control characters,
    lone surrogates) an '_'; no leading '.', not '..', not a Windows device name, at most
    `max_len` characters; `default` when nothing is left."""
    s = unicodedata.normalize("NFC", str(name).encode("utf-8", "replace").decode("utf-8"))
    s = re.sub(r"[^\w.\- ]", "_", s).strip(" .")
    s = s[:max_len].strip(" ") or default
    if s.split(".")[0].upper() in _RESERVED:
        s = "_" + s
    return s


def _umask():
    mask = os.umask(0o022)   # read it (at import, in the importing thread) and put it back
    os.umask(mask)
    return mask


_UMASK = _umask()


@contextlib.contextmanager
def atomic_path(path, suffix=None):
    """Yield a temporary path next to `path`; on success rename it onto `path`.

    The temporary name keeps the final suffix (so writers that pick a format from the file
    ending, like Open3D's, still work) and starts with '.' and ends in '.tmp<suffix>' so it
    never looks like a finished output. On error the temp file is removed and `path` is
    untouched.
    """
    path = check_output(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix if suffix is None else suffix
    fd, tmp = tempfile.mkstemp(prefix="." + path.stem + ".", suffix=".tmp" + suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        # mkstemp makes 0600 files; give the result the mode a plain open() would have
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_bytes(path, data: bytes) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))


def write_json(path, obj, indent=2) -> Path:
    return write_text(path, json.dumps(obj, indent=indent) + "\n")


def save_npz(path, compressed=True, **arrays) -> Path:
    import numpy as np

    with atomic_path(path, suffix=".npz") as tmp:
        (np.savez_compressed if compressed else np.savez)(tmp, **arrays)
    return Path(path)
