"""References inside an input, resolved in one place: a file may name files beside it, nothing else.

An OBJ's `mtllib` and `map_*`, a glTF/VRM buffer or image `uri`, a manifest's recordings and
targets: every such name is untrusted (a shared character can name `../../.ssh/id_rsa`), so
readers never join it onto a folder themselves; they ask here (the shape of trimesh's
resolvers, with the containment check trimesh's FilePathResolver lacks):

    r = Resolver(obj_path)                 # the folder of the referring file, symlinks followed
    data = r.read("skin.png", "texture")   # bytes, or RefusedReference saying why
    path = r.path("takes/a", "recording")  # a checked absolute Path (folders allowed for recordings)
    data = r.read_or_skip("skin.png", "texture", where="skin.mtl")   # None + one warning line

A reference is refused when it is empty or holds a NUL; is a URL of any scheme but `data:`;
is absolute; leaves the referring file's folder after following symlinks (unless it lands in a
root allowed with `--allow-root DIR`, see `allowed_roots`); is not a regular file (a device, a
FIFO, a socket; a folder except for recordings); or is over the size cap of its kind (`CAPS`,
set here and nowhere else). Textures are also refused past `TEXTURE_MAX_PIXELS` (read from the
PNG / JPEG header, before any decoding).
"""

from __future__ import annotations

import base64
import contextlib
import contextvars
import os
import re
import stat
import sys
from pathlib import Path

__all__ = ["RefusedReference", "Resolver", "CAPS", "TEXTURE_MAX_PIXELS", "allowed_roots", "allow_roots",
           "image_pixels", "warn_once"]

MiB = 2**20
CAPS = {  # bytes per kind of reference (None: no cap of its own, the reader's cap applies)
    "texture": 64 * MiB,
    "material": 1 * MiB,
    "buffer": 2048 * MiB,
    "target": 4096 * MiB,
    "correspondences": 256 * MiB,
    "recording": None,
}
TEXTURE_MAX_PIXELS = 8192 * 8192
_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*:")
_ROOTS = contextvars.ContextVar("o3dface_allowed_roots", default=())


class RefusedReference(ValueError):
    """A reference inside an input that is not followed; the message names it and says why
    (`ref` the reference as written, `why` the reason alone)."""

    def __init__(self, msg, ref=None, why=None):
        super().__init__(msg)
        self.ref, self.why = ref, why or msg


def allowed_roots():
    """The extra folders references may reach (`--allow-root`), as resolved absolute paths."""
    return _ROOTS.get()


@contextlib.contextmanager
def allow_roots(dirs):
    """Within the block, references may also land inside each folder of `dirs` (--allow-root)."""
    token = _ROOTS.set(tuple(dict.fromkeys(os.path.realpath(os.path.abspath(d)) for d in dirs or ())))
    try:
        yield
    finally:
        _ROOTS.reset(token)


def _inside(path, root):
    return path == root or path.startswith(root.rstrip(os.sep) + os.sep)


_WARNED = set()


def warn_once(line):
    """Print `line` on stderr once per process (a texture refused is said once, not per writer)."""
    if line not in _WARNED:
        _WARNED.add(line)
        print(f"warning: {line}", file=sys.stderr, flush=True)


class Resolver:
    """Resolves the references of one input file (or of a folder, `folder=True`).

    referrer : the file whose references these are (its folder, symlinks followed, is the root)
      or, with folder=True, the folder itself.
    uri : True for glTF (percent-encoded URIs: `my%20skin.png`), False for OBJ / manifests.
    """

    def __init__(self, referrer, uri=False, folder=False):
        p = os.path.realpath(os.path.abspath(referrer))
        self.root = p if folder else os.path.dirname(p)
        self.referrer = str(referrer)
        self.uri = uri

    def _refuse(self, ref, why):
        shown = ref if not isinstance(ref, str) or len(ref) <= 80 else ref[:77] + "..."
        raise RefusedReference(f"{shown!r} in {self.referrer}: {why}", ref, why)

    def path(self, ref, kind, must_exist=True):
        """The checked absolute Path that `ref` names (see the module docstring), else
        RefusedReference. must_exist=False: a missing file is returned (its reader says so)."""
        if isinstance(ref, os.PathLike):         # already resolved here: containment checked again
            return self._checked(str(ref), os.path.realpath(ref), kind, must_exist)
        if not isinstance(ref, str) or not ref.strip():
            self._refuse(ref, "is not a file name")
        if "\0" in ref:
            self._refuse(ref, "holds a NUL character")
        name = ref
        if self.uri:
            from urllib.parse import unquote

            name = unquote(ref)
        if _URL.match(name) and not re.match(r"^[A-Za-z]:[\\/]", name):
            scheme = name.split(":", 1)[0].lower()
            self._refuse(ref, "is a data: URI, not a file" if scheme == "data" else
                         f"is a {scheme}: URL (only files beside it and data: URIs are read)")
        name = name.replace("\\", "/")
        if name.startswith("/") or re.match(r"^[A-Za-z]:/", name):
            self._refuse(ref, "is an absolute path (only files beside it are read)")
        return self._checked(ref, os.path.realpath(os.path.join(self.root, name)), kind, must_exist)

    def _checked(self, ref, real, kind, must_exist=True):
        roots = (self.root,) + allowed_roots()
        if not any(_inside(real, r) for r in roots):
            self._refuse(ref, f"leaves the folder {self.root} (to {real}); allow with --allow-root DIR")
        try:
            st = os.stat(real)
        except FileNotFoundError:
            if not must_exist:
                return Path(real)
            self._refuse(ref, f"no such file ({real})")
        except OSError as exc:
            self._refuse(ref, f"cannot be read ({exc.strerror or exc})")
        if stat.S_ISDIR(st.st_mode) and kind == "recording":
            return Path(real)
        if not stat.S_ISREG(st.st_mode):
            from .safeio import _kind

            self._refuse(ref, f"is {_kind(st.st_mode)}, not a regular file")
        cap = CAPS.get(kind)
        if cap is not None and st.st_size > cap:
            self._refuse(ref, f"is {st.st_size / MiB:.1f} MB, over the {cap / MiB:.0f} MB limit for a {kind}")
        return Path(real)

    def read(self, ref, kind):
        """The bytes `ref` names: a data: URI decoded, or the checked file read; else RefusedReference."""
        if isinstance(ref, str) and ref[:5].lower() == "data:":
            data = _data_uri(ref)
            if data is None:
                self._refuse(ref, "is a data: URI that does not decode")
        else:
            from .safeio import SafeReadError, read_regular

            p = self.path(ref, kind)
            try:
                data = read_regular(p, CAPS.get(kind) or CAPS["target"], SafeReadError, what=kind)
            except SafeReadError as exc:
                self._refuse(ref, str(exc)[len(str(p)) + 2:] if str(exc).startswith(str(p)) else str(exc))
        cap = CAPS.get(kind)
        if cap is not None and len(data) > cap:
            self._refuse(ref, f"holds {len(data) / MiB:.1f} MB, over the {cap / MiB:.0f} MB limit for a {kind}")
        if kind == "texture":
            px = image_pixels(data)
            if px is not None and px > TEXTURE_MAX_PIXELS:
                self._refuse(ref, f"is a {px / 1e6:.0f}-megapixel image, over the "
                                       f"{TEXTURE_MAX_PIXELS / 1e6:.0f}-megapixel limit for a texture")
        return data

    def read_or_skip(self, ref, kind, where=None):
        """`read`, or None with one warning line naming the reference and why it is skipped."""
        try:
            return self.read(ref, kind)
        except RefusedReference as exc:
            warn_once(f"{kind} skipped: {exc}")
            return None

    def path_or_skip(self, ref, kind):
        """`path`, or None with one warning line naming the reference and why it is skipped."""
        try:
            return self.path(ref, kind)
        except RefusedReference as exc:
            warn_once(f"{kind} skipped: {exc}")
            return None


def _data_uri(uri):
    head, sep, body = uri.partition(",")
    if not sep:
        return None
    try:
        if head.lower().endswith(";base64"):
            return base64.b64decode(body, validate=False)
        from urllib.parse import unquote_to_bytes

        return unquote_to_bytes(body)
    except ValueError:
        return None


def image_pixels(data):
    """width * height from a PNG, JPEG, BMP or TIFF header (no decoding: o3dface.capture.images,
    the header reader frames use too), or None for another format."""
    from .capture.images import image_header

    head = image_header(data if isinstance(data, bytes) else bytes(data[:2 * MiB]))
    return None if head is None else int(head[0]) * int(head[1])
