"""Bounded reading of untrusted files: regular files only, size, depth and number limits.

Every loader of a user-supplied file (correspondences, intrinsics, landmark streams,
manifests, MeshLab .pp, images) reads through here, so a hostile file is one ValueError
subclass naming the file and the problem, never a hang, a traceback or a multi-GB allocation:

    data = read_regular(path, max_bytes, error=SourceError)      # bytes; refuses pipes, devices
    doc = load_json(path, error=CorrespondenceError)             # bounded JSON

`error` is the loader's own ValueError subclass: callers keep catching what they caught.
Limits (module constants, bytes / levels):
    JSON_MAX_BYTES 256 MiB, JSON_MAX_DEPTH 64 levels of nesting, integers within int64,
    no NaN / Infinity (nor numbers that overflow to infinity, 1e400).
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

from .errors import O3DFaceError

__all__ = ["SafeReadError", "check_regular", "read_regular", "load_json", "loads_json",
           "JSON_MAX_BYTES", "JSON_MAX_DEPTH", "INT_MAX"]

JSON_MAX_BYTES = 256 * 2**20
JSON_MAX_DEPTH = 64
INT_MAX = 2**63 - 1


class SafeReadError(O3DFaceError):
    """A file refused by a bounded reader (the default `error` class)."""


_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _kind(mode):
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def check_regular(path, error=SafeReadError):
    """Raise `error` "<path>: no such file" / "<path>: is a named pipe, not a regular file"
    unless `path` (symlinks followed) is a regular file; returns its os.stat_result.
    Never opens the file, so a pipe cannot block."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except OSError as exc:
        raise error(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{path}: is {_kind(st.st_mode)}, not a regular file")
    return st


def read_regular(path, max_bytes, error=SafeReadError, what="file"):
    """The bytes of regular file `path`, at most `max_bytes` long, else `error`.

    Opened non-blocking and checked with fstat on the open descriptor, so a path swapped for
    a pipe between the check and the open cannot hang the reader."""
    check_regular(path, error)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise error(f"{path}: cannot be read ({exc.strerror or exc})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{path}: is {_kind(st.st_mode)}, not a regular file")
        if st.st_size > max_bytes:
            raise error(f"{path}: {_mb(st.st_size)}, over the {_mb(max_bytes)} limit for a {what}")
        with os.fdopen(fd, "rb", closefd=True) as fh:
            fd = None
            data = _read_sized(fh, st.st_size, max_bytes)
    except OSError as exc:
        raise error(f"{path}: cannot be read ({exc.strerror or exc})") from None
    except MemoryError:
        raise error(f"{path}: out of memory reading it ({_mb(st.st_size)})") from None
    finally:
        if fd is not None:
            os.close(fd)
    if len(data) > max_bytes:            # grew while being read
        raise error(f"{path}: over the {_mb(max_bytes)} limit for a {what}")
    return data


def _read_sized(fh, size, max_bytes):
    """The file's bytes, read by its size (a buffer of that size + 1, not of `max_bytes`: a
    4 GiB cap must not reserve 4 GiB under `ulimit -v`), then in 1 MiB chunks should it have
    grown, stopping one byte past `max_bytes`."""
    data = fh.read(min(size, max_bytes) + 1)
    if len(data) <= size:
        return data
    more, n = [data], len(data)
    while n <= max_bytes:
        chunk = fh.read(min(1 << 20, max_bytes + 1 - n))
        if not chunk:
            break
        more.append(chunk)
        n += len(chunk)
    return b"".join(more)


def _mb(n):
    return f"{n / 2**20:.1f} MB" if n >= 2**20 else f"{n} bytes"


class _Refused(Exception):
    pass


def _constant(name):
    raise _Refused(f"{name} is not allowed (numbers must be finite)")


def _int(text):
    if len(text) > 20 or abs(int(text)) > INT_MAX:
        raise _Refused(f"the integer {text[:24]}{'...' if len(text) > 24 else ''} is out of range "
                       f"(|n| <= 2^63 - 1)")
    return int(text)


def _float(text):
    x = float(text)
    if x in (float("inf"), float("-inf")):
        raise _Refused(f"the number {text[:24]} overflows to infinity")
    return x


def _depth(text):
    """Deepest [ / { nesting of JSON `text` (strings skipped), without recursing."""
    import re

    import numpy as np

    stripped = re.sub(r'"(?:[^"\\]|\\.)*"', "", text)
    b = np.frombuffer(stripped.encode("utf-8", "replace"), np.uint8)
    step = np.zeros(len(b), np.int32)
    step[(b == ord("[")) | (b == ord("{"))] = 1
    step[(b == ord("]")) | (b == ord("}"))] = -1
    return int(np.cumsum(step).max()) if len(step) else 0


def loads_json(text, where, error=SafeReadError, max_depth=JSON_MAX_DEPTH):
    """json.loads with the bounds of this module; `where` names the file in the message."""
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise error(f"{where}: not UTF-8 text (byte {exc.start})") from None
    if text.startswith("\ufeff"):
        text = text[1:]
    if _depth(text) > max_depth:
        raise error(f"{where}: JSON nested deeper than {max_depth} levels")
    try:
        return json.loads(text, parse_constant=_constant, parse_int=_int, parse_float=_float)
    except _Refused as exc:
        raise error(f"{where}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise error(f"{where}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    except (ValueError, RecursionError) as exc:  # int digit limit, a recursion the scan missed
        raise error(f"{where}: not valid JSON ({exc})") from None


def load_json(path, error=SafeReadError, max_bytes=JSON_MAX_BYTES, max_depth=JSON_MAX_DEPTH, what="JSON file"):
    """The document of JSON file `path`, bounded (see the module docstring); else `error`
    with one message naming the file."""
    return loads_json(read_regular(Path(path), max_bytes, error, what), str(path), error, max_depth)
