"""One run at a time per output folder: OUT/.o3dface.lock holds the writer's PID.

    with folder_lock(out):          # PipelineError "... is being written by process 1234 ..."
        ...

A second run into the same folder (another shell, another take of a manifest, a Dask worker
on this machine) is refused with a message naming the first run's PID. A lock left by a
process that no longer exists (killed, crashed, the machine restarted) is stale and taken
over. The lock file is created with O_EXCL, so two runs starting at once cannot both get it.
"""

from __future__ import annotations

import contextlib
import os
import socket
from pathlib import Path

from .spec import _fail

__all__ = ["folder_lock", "LOCK_NAME"]

LOCK_NAME = ".o3dface.lock"
_HELD = set()        # locks this process holds: a lock naming our own PID and not in here is a
                     # dead process's whose PID was reused (containers restart PIDs from 1)


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:       # someone else's live process
        return True
    return True


def _holder(path):
    """(pid, host) written in the lock file, or None when it is unreadable / half-written."""
    try:
        pid, host = path.read_text().split()[:2]
        return int(pid), host
    except (OSError, ValueError):
        return None


def _age(path):
    import time

    try:
        return time.time() - path.stat().st_mtime
    except OSError:
        return float("inf")


def _try_create(path):
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        return False
    with os.fdopen(fd, "w") as fh:
        fh.write(f"{os.getpid()} {socket.gethostname()}\n")
    return True


@contextlib.contextmanager
def folder_lock(out):
    """Hold OUT/.o3dface.lock for the duration; PipelineError when another live run holds it."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_NAME
    for _ in range(3):
        if _try_create(path):
            break
        held = _holder(path)
        if held is None and _age(path) < 10.0:       # just created, its PID not written yet
            _fail(f"{out}: is being written by another run (just starting); try again in a moment")
        mine = held == (os.getpid(), socket.gethostname())
        if mine and str(path.resolve()) in _HELD:
            _fail(f"{out}: is being written by another run in this process")
        if held is not None and not mine and (held[1] != socket.gethostname() or _alive(held[0])):
            where = "" if held[1] == socket.gethostname() else f" on {held[1]}"
            _fail(f"{out}: is being written by another run (process {held[0]}{where}); wait for it to "
                  f"finish, or remove {path} if that run is gone")
        # stale (its process is gone) or torn: take it over
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
    else:
        _fail(f"{out}: could not take the lock {path}")
    key = str(path.resolve())
    _HELD.add(key)
    try:
        yield path
    finally:
        _HELD.discard(key)
        if _holder(path) == (os.getpid(), socket.gethostname()):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
