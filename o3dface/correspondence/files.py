"""Control-point correspondences: which target vertex matches each of the 38 source points.

A `Correspondences` holds, in the preset's order, each point's name, region, source vertex
(on the 468-vertex tracking mesh, pre-filled from the preset) and target vertex (-1 while not
picked), plus the identities of the two meshes it was made for. Files are JSON
(`data_schema/correspondences.schema.json`), written atomically:

    c = load_correspondences(path, target=(V, F))   # refuses a file made for another mesh
    save_correspondences(path, c, source=(Vs, Fs), target=(Vt, Ft))

Auto-suggest lives in `o3dface.correspondence.suggest`; MeshLab picked-points files (.pp,
.pptpl) in `o3dface.correspondence.pp`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .. import atomic, controls
from ..mesh import mesh_identity, same_mesh
from ..errors import O3DFaceError

__all__ = ["CorrespondenceError", "Correspondences", "new_correspondences", "load_correspondences",
           "save_correspondences", "to_dict", "from_dict", "FORMAT", "SCHEMA_VERSION"]

FORMAT = "o3dface.correspondences"
SCHEMA_VERSION = 1


class CorrespondenceError(O3DFaceError):
    """A correspondence file or edit that cannot be used, with a message that says why."""


@dataclass(frozen=True)
class Correspondences:
    """38 source/target vertex pairs in preset order (immutable: edits return a new object).

    names : tuple of str.  regions : tuple of str ('top' | 'middle' | 'bottom').
    source_vertices : (k,) int64.  target_vertices : (k,) int64, -1 = not picked.
    source_identity / target_identity : dict from `mesh_identity` (or None when unknown).
    dense : tuple of (source_vertex, target_vertex) int pairs for dense driving (every source
        point with a target vertex, the named ones included; distinct target vertices), or None.
    """

    names: tuple
    regions: tuple
    source_vertices: np.ndarray
    target_vertices: np.ndarray
    source_identity: dict | None = None
    target_identity: dict | None = None
    meta: dict = field(default_factory=dict)
    dense: tuple | None = None

    def __len__(self):
        return len(self.names)

    @property
    def picked(self):
        """(k,) bool: which points have a target vertex."""
        return self.target_vertices >= 0

    @property
    def n_picked(self):
        return int(self.picked.sum())

    @property
    def complete(self):
        return self.n_picked == len(self)

    def index(self, name):
        try:
            return self.names.index(name)
        except ValueError:
            raise CorrespondenceError(f"no control point named {name!r}") from None

    def with_target(self, i, vertex):
        """A copy with point i (index or name) matched to target `vertex` (-1 clears it)."""
        i = self.index(i) if isinstance(i, str) else int(i)
        tv = self.target_vertices.copy()
        tv[i] = int(vertex)
        return replace(self, target_vertices=tv)

    def with_source(self, i, vertex):
        i = self.index(i) if isinstance(i, str) else int(i)
        sv = self.source_vertices.copy()
        sv[i] = int(vertex)
        return replace(self, source_vertices=sv)

    def __eq__(self, other):
        return (isinstance(other, Correspondences) and self.names == other.names
                and self.regions == other.regions
                and np.array_equal(self.source_vertices, other.source_vertices)
                and np.array_equal(self.target_vertices, other.target_vertices))


def new_correspondences(preset="mpeg4-38", target=None, source=None):
    """Source side pre-filled from the preset, no target picked yet."""
    pts = controls.preset(preset)
    return Correspondences(tuple(p.name for p in pts), tuple(p.region for p in pts),
                           np.array([p.source_vertex for p in pts], np.int64),
                           np.full(len(pts), -1, np.int64),
                           source_identity=_topology_identity(source) if source is not None else None,
                           target_identity=mesh_identity(*target) if target is not None else None)


def _topology_identity(source):
    # The source is a topology (the 468-vertex tracking mesh); its positions change per
    # performer and per frame, so only vertex and triangle counts and triangles are hashed.
    return mesh_identity(*source, positions=False)


def to_dict(c, source=None, target=None):
    """The JSON document of `c`; positions are included for meshes given as (V, F)."""
    Vs = np.asarray(source[0]) if source is not None else None
    Vt = np.asarray(target[0]) if target is not None else None
    points = []
    for i, (name, region) in enumerate(zip(c.names, c.regions)):
        sv, tv = int(c.source_vertices[i]), int(c.target_vertices[i])
        p = {"name": name, "region": region, "source_vertex": sv, "target_vertex": tv if tv >= 0 else None}
        if Vs is not None:
            p["source_position"] = [round(float(x), 6) for x in Vs[sv]]
        if Vt is not None and tv >= 0:
            p["target_position"] = [round(float(x), 6) for x in Vt[tv]]
        points.append(p)
    return {
        "format": FORMAT,
        "version": SCHEMA_VERSION,
        "source_mesh": _topology_identity(source) if source is not None else c.source_identity,
        "target_mesh": mesh_identity(*target) if target is not None else c.target_identity,
        "meta": dict(c.meta),
        "points": points,
        **({"dense": [{"source_vertex": int(a), "target_vertex": int(b)} for a, b in c.dense]}
           if c.dense is not None else {}),
    }


def _fail(where, msg):
    raise CorrespondenceError(f"{where}: {msg}")


def _check_identity(where, doc, key):
    ident = doc.get(key)
    if ident is None:
        return None
    if not isinstance(ident, dict) or not {"vertices", "triangles", "topology"} <= set(ident):
        _fail(where, f"'{key}' must be an object with 'vertices', 'triangles' and 'topology'")
    try:
        out = {"vertices": int(ident["vertices"]), "triangles": int(ident["triangles"]),
               "topology": str(ident["topology"])}
        if "sha256" in ident:
            out["sha256"] = str(ident["sha256"])
        if "fingerprint" in ident:
            out["fingerprint"] = [float(x) for x in ident["fingerprint"]]
            if len(out["fingerprint"]) != 12:
                raise ValueError
    except (TypeError, ValueError):
        _fail(where, f"'{key}' has a malformed vertex/triangle count or fingerprint")
    return out


def from_dict(doc, where="correspondences"):
    """Parse and validate a JSON document (see the schema); raises CorrespondenceError."""
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        _fail(where, f"not an o3dface correspondence file (expected \"format\": \"{FORMAT}\")")
    if doc.get("version") != SCHEMA_VERSION:
        _fail(where, f"unsupported version {doc.get('version')!r} (this o3dface reads version {SCHEMA_VERSION})")
    pts = doc.get("points")
    if not isinstance(pts, list) or not pts:
        _fail(where, "'points' must be a non-empty list")
    names, regions, sv, tv = [], [], [], []
    for i, p in enumerate(pts):
        if not isinstance(p, dict):
            _fail(where, f"point {i} is not an object")
        for key in ("name", "region", "source_vertex"):
            if key not in p:
                _fail(where, f"point {i} has no '{key}'")
        if not isinstance(p["name"], str):
            _fail(where, f"point {i}: 'name' must be a string, got {p['name']!r}")
        if p["region"] not in controls.REGIONS:
            _fail(where, f"point {i} ({p['name']}): region must be one of {', '.join(controls.REGIONS)}, got {p['region']!r}")
        t = p.get("target_vertex")
        for key, v in (("source_vertex", p["source_vertex"]), ("target_vertex", t)):
            if (v is not None or key == "source_vertex") and (isinstance(v, bool) or not isinstance(v, int) or v < 0):
                _fail(where, f"point {i} ({p['name']}): '{key}' must be a vertex index >= 0, got {v!r}")
        names.append(str(p["name"]))
        regions.append(p["region"])
        sv.append(p["source_vertex"])
        tv.append(-1 if t is None else t)
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        _fail(where, f"duplicate point names: {', '.join(dup)}")
    src_id = _check_identity(where, doc, "source_mesh")
    tgt_id = _check_identity(where, doc, "target_mesh")
    for ident, verts, side in ((src_id, sv, "source"), (tgt_id, tv, "target")):
        if ident is not None and max(verts) >= ident["vertices"]:
            _fail(where, f"a {side} vertex index ({max(verts)}) is out of range for its mesh of {ident['vertices']} vertices")
    picked = [v for v in tv if v >= 0]
    if len(set(picked)) != len(picked):
        _fail(where, "two points share one target vertex")
    dense = _check_dense(where, doc.get("dense"), src_id, tgt_id)
    return Correspondences(tuple(names), tuple(regions), np.array(sv, np.int64), np.array(tv, np.int64),
                           src_id, tgt_id, _meta(where, doc), dense)


def _meta(where, doc):
    meta = doc.get("meta")
    if meta is not None and not isinstance(meta, dict):
        _fail(where, f"'meta' must be an object, got {type(meta).__name__}")
    return dict(meta or {})


def _check_dense(where, dense, src_id, tgt_id):
    """The optional 'dense' list as a tuple of (source, target) pairs, or None."""
    if dense is None:
        return None
    if not isinstance(dense, list):
        _fail(where, "'dense' must be a list of {\"source_vertex\", \"target_vertex\"} objects")
    pairs = []
    for i, p in enumerate(dense):
        if not isinstance(p, dict) or not {"source_vertex", "target_vertex"} <= set(p):
            _fail(where, f"dense pair {i} must be an object with 'source_vertex' and 'target_vertex'")
        a, b = p["source_vertex"], p["target_vertex"]
        for key, v in (("source_vertex", a), ("target_vertex", b)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                _fail(where, f"dense pair {i}: '{key}' must be a vertex index >= 0, got {v!r}")
        pairs.append((a, b))
    for k, ident, side in ((0, src_id, "source"), (1, tgt_id, "target")):
        if ident is not None and pairs and max(p[k] for p in pairs) >= ident["vertices"]:
            _fail(where, f"a dense {side} vertex index ({max(p[k] for p in pairs)}) is out of range "
                         f"for its mesh of {ident['vertices']} vertices")
    if len({a for a, _ in pairs}) != len(pairs):
        _fail(where, "two dense pairs share one source vertex")
    if len({b for _, b in pairs}) != len(pairs):
        _fail(where, "two dense pairs share one target vertex")
    return tuple(pairs)


def check_target(c, target, where="correspondences"):
    """Raise CorrespondenceError unless `c` was made for the mesh target=(V, F)."""
    if c.target_identity is None:
        return
    have = mesh_identity(*target)
    want = c.target_identity
    if not same_mesh(have, want):
        _fail(where, f"made for another target mesh ({want['vertices']} vertices, {want['triangles']} triangles, "
                     f"hash {want.get('sha256', want['topology'])}), not this one ({have['vertices']} vertices, "
                     f"{have['triangles']} triangles, hash {have['sha256']})")


def load_correspondences(path, target=None, source=None):
    """Read a correspondence JSON file; with target=(V, F), refuse one made for another mesh."""
    from ..safeio import load_json

    where = str(path)
    doc = load_json(path, CorrespondenceError, what="correspondence file")
    c = from_dict(doc, where)
    if target is not None:
        check_target(c, target, where)
        if c.target_vertices.max() >= len(target[0]):
            _fail(where, "a target vertex index is out of range for the target mesh")
    if source is not None and c.source_vertices.max() >= len(source[0]):
        _fail(where, "a source vertex index is out of range for the source mesh")
    if c.dense and target is not None and max(b for _, b in c.dense) >= len(target[0]):
        _fail(where, "a dense target vertex index is out of range for the target mesh")
    return c


def save_correspondences(path, c, source=None, target=None):
    """Write `c` as JSON atomically (temp file + rename); returns the path."""
    return atomic.write_json(path, to_dict(c, source, target))
