"""A GLB container written in a stream: a glTF document plus one binary buffer.

    b = GlbBuilder(doc, binary=b"...")            # an existing document and its BIN chunk
    acc = b.accessor(array, FLOAT, "VEC3", target=ARRAY_BUFFER, minmax=True)
    view = b.view(png_bytes)                      # raw bytes (an image)
    b.write(path)                                  # atomic; the BIN data goes through a temp file

Arrays added are written to a temporary file at once (not held), so a long take's morph
targets never sit in memory together; `write` then puts header, JSON and the BIN chunk
together under the final name. The builder owns buffer 0 of the document.
"""

from __future__ import annotations

import json
import os
import struct
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["GlbBuilder", "FLOAT", "UINT8", "UINT16", "UINT32", "ARRAY_BUFFER", "ELEMENT_ARRAY_BUFFER"]

FLOAT, UINT8, UINT16, UINT32 = 5126, 5121, 5123, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
_DTYPE = {FLOAT: "<f4", UINT8: "u1", UINT16: "<u2", UINT32: "<u4"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


class GlbBuilder:
    """Appends buffer views and accessors to a document; see the module docstring."""

    def __init__(self, doc=None, binary=b"", folder=None):
        self.doc = doc if doc is not None else {"asset": {"version": "2.0", "generator": "o3dface"}}
        for key in ("bufferViews", "accessors"):
            self.doc.setdefault(key, [])
        self._tmp = tempfile.TemporaryFile(dir=folder)
        self.size = 0
        if binary:
            self._put(bytes(binary))

    def _put(self, data):
        self._tmp.write(data)
        self.size += len(data)
        pad = (-self.size) % 4
        if pad:
            self._tmp.write(b"\0" * pad)
            self.size += pad

    def view(self, data, target=None, stride=None):
        """Index of a new buffer view holding `data` (bytes)."""
        v = {"buffer": 0, "byteOffset": self.size, "byteLength": len(data)}
        if target is not None:
            v["target"] = target
        if stride:
            v["byteStride"] = stride
        self._put(data)
        self.doc["bufferViews"].append(v)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, array, component, kind, target=None, minmax=False, normalized=False):
        """Index of a new accessor over `array` ((count, width) or (count,)), written now."""
        a = np.ascontiguousarray(np.asarray(array).reshape(-1, _WIDTH[kind]), _DTYPE[component])
        acc = {"bufferView": self.view(a.tobytes(), target), "componentType": component, "count": int(len(a)),
               "type": kind}
        if normalized:
            acc["normalized"] = True
        if minmax and len(a):
            acc["min"] = [_num(x) for x in a.min(axis=0)]
            acc["max"] = [_num(x) for x in a.max(axis=0)]
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def zeros(self, count, kind="VEC3"):
        """Index of an accessor of `count` zeros with no data (glTF: no bufferView = zeros)."""
        self.doc["accessors"].append({"componentType": FLOAT, "count": int(count), "type": kind,
                                      "min": [0.0] * _WIDTH[kind], "max": [0.0] * _WIDTH[kind]})
        return len(self.doc["accessors"]) - 1

    def write(self, path):
        """Write the .glb atomically; returns the path. The builder cannot be used after."""
        from ... import atomic

        buffers = self.doc.get("buffers") or [{}]
        buffers[0] = {k: v for k, v in buffers[0].items() if k not in ("uri",)}
        buffers[0]["byteLength"] = self.size
        self.doc["buffers"] = buffers
        for key in ("bufferViews", "accessors"):
            if not self.doc[key]:
                del self.doc[key]
        js = json.dumps(self.doc, separators=(",", ":")).encode("utf-8")
        js += b" " * ((-len(js)) % 4)
        total = 12 + 8 + len(js) + 8 + self.size
        with atomic.atomic_path(path) as tmp, open(tmp, "wb") as out:
            out.write(struct.pack("<4sII", b"glTF", 2, total))
            out.write(struct.pack("<I4s", len(js), b"JSON"))
            out.write(js)
            out.write(struct.pack("<I4s", self.size, b"BIN\0"))
            self._tmp.seek(0)
            while True:
                block = self._tmp.read(1 << 22)
                if not block:
                    break
                out.write(block)
            out.flush()
            os.fsync(out.fileno())
        self._tmp.close()
        return Path(path)

    def close(self):
        self._tmp.close()


def _num(x):
    x = x.item() if hasattr(x, "item") else x
    return float(x) if isinstance(x, float) else int(x)
