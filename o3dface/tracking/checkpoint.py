"""Checkpoints of stateful objects (the tracker, its filters), generic over their attributes.

    state = snapshot(obj, skip=("_detector",))     # a dict of deep copies of obj's attributes
    restore_into(obj, state)                       # obj continues exactly where it was
    fields = to_fields(state); state = from_fields(fields)   # to / from numpy arrays (an NPZ)

A value is None, bool, int, float, str, a numpy array or scalar, a list / tuple / dict of
values, or an object of an o3dface class, kept as {"__object__": "module:Class", "state":
{...}} (its own attributes, recursively): state a class gains later is included without
touching this module. Anything else (a function, a file, a model) raises TypeError naming the
attribute, so a new kind of state cannot be silently left out.

to_fields / from_fields store the arrays as NPZ members and the rest as JSON (floats written
with repr, which round-trips every float64 exactly, NaN included): a resumed run is
byte-identical to an uninterrupted one. from_fields rebuilds only o3dface classes.
"""

from __future__ import annotations

import importlib
import json

import numpy as np

from ..errors import O3DFaceError

__all__ = ["snapshot", "restore_into", "to_fields", "from_fields", "CheckpointError"]

_SCALARS = (type(None), bool, int, float, str)


class CheckpointError(O3DFaceError):
    """A saved state that cannot be restored (damaged, or from an incompatible version)."""


def _encode(v, where):
    if isinstance(v, np.ndarray):
        if v.dtype.hasobject:
            raise TypeError(f"cannot checkpoint {where}: an object array")
        return v.copy()
    if isinstance(v, np.generic):
        return v.copy()
    if isinstance(v, _SCALARS):
        return v
    if isinstance(v, list):
        return [_encode(x, f"{where}[{i}]") for i, x in enumerate(v)]
    if isinstance(v, tuple):
        return tuple(_encode(x, f"{where}[{i}]") for i, x in enumerate(v))
    if isinstance(v, dict):
        if not all(isinstance(k, str) for k in v):
            raise TypeError(f"cannot checkpoint {where}: a dict with keys that are not strings")
        return {k: _encode(x, f"{where}.{k}") for k, x in v.items()}
    cls = type(v)
    if cls.__module__.startswith("o3dface.") and hasattr(v, "__dict__") and not isinstance(v, type):
        return {"__object__": f"{cls.__module__}:{cls.__qualname__}", "state": snapshot(v, where=where)}
    raise TypeError(f"cannot checkpoint {where}: a {cls.__module__}.{cls.__qualname__}")


def snapshot(obj, skip=(), where=None):
    """{attribute: deep copy} of obj's attributes but those in `skip` (see the module docstring)."""
    where = where or type(obj).__name__
    return {k: _encode(v, f"{where}.{k}") for k, v in vars(obj).items() if k not in skip}


def _class(name):
    module, _, qual = name.partition(":")
    if not module.startswith("o3dface.") or not qual:
        raise CheckpointError(f"saved state names a class outside o3dface ({name!r})")
    try:
        cls = importlib.import_module(module)
        for part in qual.split("."):
            cls = getattr(cls, part)
    except (ImportError, AttributeError):
        raise CheckpointError(f"saved state names an unknown class {name!r}") from None
    if not isinstance(cls, type):
        raise CheckpointError(f"saved state names {name!r}, which is not a class")
    return cls


def _decode(v, current):
    if isinstance(v, dict) and set(v) == {"__object__", "state"}:
        cls = _class(v["__object__"])
        obj = current if type(current) is cls else cls.__new__(cls)
        restore_into(obj, v["state"])
        return obj
    if isinstance(v, np.ndarray):
        return v.copy()
    if isinstance(v, list):
        return [_decode(x, None) for x in v]
    if isinstance(v, tuple):
        return tuple(_decode(x, None) for x in v)
    if isinstance(v, dict):
        return {k: _decode(x, None) for k, x in v.items()}
    return v.copy() if isinstance(v, np.generic) else v


def restore_into(obj, state, skip=()):
    """Set obj's attributes from `state` (a `snapshot`); nested o3dface objects are restored
    in place where obj already holds one of the same class."""
    if not isinstance(state, dict):
        raise CheckpointError("saved state is not a dict of attributes")
    for k, v in state.items():
        if k not in skip:
            setattr(obj, k, _decode(v, getattr(obj, k, None)))
    return obj


# ------------------------------------------------------------------------- to / from arrays

def to_fields(state, prefix="state"):
    """{name: numpy array} holding `state` (for np.savez): '<prefix>' is the JSON of the
    structure, '<prefix>_<i>' the arrays it refers to."""
    arrays = []

    def enc(v):
        if isinstance(v, (np.ndarray, np.generic)):
            arrays.append(np.asarray(v))
            return {"__array__": len(arrays) - 1, "scalar": isinstance(v, np.generic)}
        if isinstance(v, list):
            return [enc(x) for x in v]
        if isinstance(v, tuple):
            return {"__tuple__": [enc(x) for x in v]}
        if isinstance(v, dict):
            return {"__dict__": {k: enc(x) for k, x in v.items()}}
        return v

    doc = json.dumps(enc(state))
    out = {prefix: np.array(doc)}
    out.update({f"{prefix}_{i}": a for i, a in enumerate(arrays)})
    return out


def from_fields(fields, prefix="state"):
    """The state `to_fields` stored (fields: a mapping such as an open NpzFile);
    CheckpointError when it is damaged."""
    try:
        doc = json.loads(str(fields[prefix][()]))

        def dec(v):
            if isinstance(v, list):
                return [dec(x) for x in v]
            if isinstance(v, dict) and "__array__" in v:
                a = np.asarray(fields[f"{prefix}_{int(v['__array__'])}"])
                return a[()] if v.get("scalar") else a
            if isinstance(v, dict) and "__tuple__" in v:
                return tuple(dec(x) for x in v["__tuple__"])
            if isinstance(v, dict) and "__dict__" in v:
                return {k: dec(x) for k, x in v["__dict__"].items()}
            if isinstance(v, dict):
                raise ValueError(f"an entry of unknown kind {sorted(v)[:3]}")
            return v

        return dec(doc)
    except (KeyError, ValueError, TypeError, IndexError) as exc:
        raise CheckpointError(f"saved state is damaged ({exc})") from None
