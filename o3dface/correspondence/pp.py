"""MeshLab picked-points files: `.pp` (named 3D points) and `.pptpl` (a template of names).

MeshLab's "PickPoints" editing tool saves

    <!DOCTYPE PickedPoints>
    <PickedPoints>
     <DocumentData> <DateTime .../> <User .../> <DataFileName name="face.obj"/> ... </DocumentData>
     <point x="1.0" y="2.0" z="3.0" active="1" name="nose_tip"/>
    </PickedPoints>

and loads a template (`.pptpl`: `<PickPointTemplate><point name="..."/>...`) so a user picks
the named points in order. A `.pp` file stores coordinates, not vertex ids; importing snaps
each point to the nearest vertex of the closest triangle and refuses points that lie far from
the mesh (a file made for another mesh).

    names, P, active = read_pp(path)                  # plain data
    write_pp(path, names, P)                          # atomic
    write_pptpl(path, controls.names())
    c = import_pp(path, c, mesh=(V, F), side="target")
    export_pp(path, c, mesh=(V, F), side="target")
"""

from __future__ import annotations

import datetime as _dt
import getpass
from pathlib import Path
from xml.etree import ElementTree as ET
from xml.sax.saxutils import quoteattr

import numpy as np

from .. import atomic
from ..mesh import snap_to_vertices  # noqa: F401  (re-exported)
from ..errors import O3DFaceError

__all__ = ["MeshlabPPError", "read_pp", "write_pp", "read_pptpl", "write_pptpl", "import_pp",
           "export_pp", "snap_to_vertices", "READERS", "WRITERS"]


class MeshlabPPError(O3DFaceError):
    """A MeshLab .pp / .pptpl file that cannot be used, with a message that says why."""


PP_MAX_BYTES = 16 * 2**20     # a MeshLab .pp of thousands of points is a few hundred kB
PP_MAX_DEPTH = 32             # <PickedPoints><DocumentData><x/>: 3 levels
PP_MAX_COORD = 1e9            # |x|, |y|, |z| in mesh units


def _parse(path, root_tag):
    """The root element of a MeshLab XML file, read through o3dface.safeio (a regular file,
    at most PP_MAX_BYTES), refusing DTD entities (billion laughs, external entities) and
    nesting deeper than PP_MAX_DEPTH before building the tree."""
    from ..safeio import read_regular

    path = Path(path)
    data = read_regular(path, PP_MAX_BYTES, MeshlabPPError, what="MeshLab file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MeshlabPPError(f"{path}: cannot be read (not UTF-8 text at byte {exc.start})") from None
    if "<!ENTITY" in text.upper():
        raise MeshlabPPError(f"{path}: declares XML entities, which MeshLab never writes (refused)")
    parser = ET.XMLPullParser(events=("start", "end"))
    depth, root = 0, None
    try:
        parser.feed(text)
        parser.close()
        for event, el in parser.read_events():
            depth += 1 if event == "start" else -1
            if depth > PP_MAX_DEPTH:
                raise MeshlabPPError(f"{path}: XML nested deeper than {PP_MAX_DEPTH} levels")
            root = el if root is None else root
    except ET.ParseError as exc:
        raise MeshlabPPError(f"{path}: not valid XML ({exc})") from None
    if root is None:
        raise MeshlabPPError(f"{path}: not valid XML (no element)")
    if root.tag != root_tag:
        raise MeshlabPPError(f"{path}: not a MeshLab {root_tag} file (root element is <{root.tag}>)")
    return root


def read_pp(path):
    """Read a MeshLab .pp file.

    Returns names : list of str, positions : (k, 3) float64, active : (k,) bool.
    Raises MeshlabPPError for a file that is not a readable .pp file.
    """
    root = _parse(path, "PickedPoints")
    names, pts, active = [], [], []
    for i, el in enumerate(root.iter("point")):
        try:
            xyz = [float(el.attrib[k]) for k in ("x", "y", "z")]
        except KeyError as exc:
            raise MeshlabPPError(f"{path}: point {i} has no '{exc.args[0]}' attribute") from None
        except ValueError:
            raise MeshlabPPError(f"{path}: point {i} has a coordinate that is not a number") from None
        if not np.all(np.isfinite(xyz)):
            raise MeshlabPPError(f"{path}: point {i} has a coordinate that is not finite")
        if np.abs(xyz).max() > PP_MAX_COORD:
            raise MeshlabPPError(f"{path}: point {i} has a coordinate beyond +-{PP_MAX_COORD:g} "
                                 f"({max(xyz, key=abs):g})")
        names.append(el.attrib.get("name", str(i + 1)))
        pts.append(xyz)
        active.append(el.attrib.get("active", "1") != "0")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise MeshlabPPError(f"{path}: duplicate point names: {', '.join(dup)}")
    return names, np.array(pts, np.float64).reshape(-1, 3), np.array(active, bool)


def write_pp(path, names, positions, active=None, mesh_name="", template_name=""):
    """Write a MeshLab .pp file atomically.

    names : (k,) str.  positions : (k, 3) float.  active : (k,) bool or None (all active).
    """
    P = np.asarray(positions, np.float64).reshape(-1, 3)
    if len(names) != len(P):
        raise MeshlabPPError(f"{len(names)} names for {len(P)} positions")
    active = np.ones(len(P), bool) if active is None else np.asarray(active, bool)
    now = _dt.datetime.now()
    try:
        user = getpass.getuser()
    except Exception:  # no user name in this environment (containers): leave it empty
        user = ""
    lines = ["<!DOCTYPE PickedPoints>", "<PickedPoints>", " <DocumentData>",
             f'  <DateTime time="{now:%H:%M:%S}" date="{now:%Y-%m-%d}"/>',
             f"  <User name={quoteattr(user)}/>",
             f"  <DataFileName name={quoteattr(str(mesh_name))}/>",
             f"  <templateName name={quoteattr(str(template_name))}/>",
             " </DocumentData>"]
    for n, p, a in zip(names, P, active):
        lines.append(f' <point x="{p[0]:.6f}" y="{p[1]:.6f}" z="{p[2]:.6f}" active="{int(a)}" '
                     f"name={quoteattr(str(n))}/>")
    lines.append("</PickedPoints>")
    return atomic.write_text(path, "\n".join(lines) + "\n")


def read_pptpl(path):
    """Names (list of str) of a MeshLab .pptpl picked-points template."""
    root = _parse(path, "PickPointTemplate")
    names = [el.attrib.get("name", "") for el in root.iter("point")]
    if any(not n for n in names):
        raise MeshlabPPError(f"{path}: a template point has no name")
    return names


def write_pptpl(path, names):
    """Write a MeshLab .pptpl template of point names atomically."""
    lines = ["<!DOCTYPE PickPointTemplate>", "<PickPointTemplate>"]
    lines += [f" <point name={quoteattr(str(n))}/>" for n in names]
    lines.append("</PickPointTemplate>")
    return atomic.write_text(path, "\n".join(lines) + "\n")


def import_pp(path, c, mesh, side="target", max_distance=None):
    """A copy of Correspondences `c` with the points of a .pp file snapped onto `mesh`.

    mesh : (V, F) of that side.  side : 'target' or 'source'.  Points are matched by name;
    inactive points are skipped. max_distance (mesh units; default 2% of the mesh's largest
    extent) refuses a file whose points lie off this mesh. Raises MeshlabPPError.
    """
    if side not in ("target", "source"):
        raise MeshlabPPError(f"side must be 'target' or 'source', got {side!r}")
    names, P, active = read_pp(path)
    V, F = np.asarray(mesh[0], np.float64), np.asarray(mesh[1], np.int64)
    unknown = [n for n in names if n not in c.names]
    if unknown:
        raise MeshlabPPError(f"{path}: {len(unknown)} point name(s) are not control points: "
                             f"{', '.join(unknown[:5])}{' ...' if len(unknown) > 5 else ''}")
    keep = np.flatnonzero(active)
    if len(keep) == 0:
        raise MeshlabPPError(f"{path}: no active points")
    vids, dist = snap_to_vertices(V, F, P[keep])
    limit = 0.02 * float(np.ptp(V, axis=0).max()) if max_distance is None else float(max_distance)
    far = dist > limit
    if far.any():
        raise MeshlabPPError(f"{path}: {int(far.sum())} of {len(keep)} points lie more than {limit:.3g} "
                             f"from this {side} mesh ({len(V)} vertices): made for another mesh?")
    out = c
    for j, v in zip(keep, vids):
        out = out.with_target(names[j], v) if side == "target" else out.with_source(names[j], v)
    tv = out.target_vertices[out.target_vertices >= 0]
    if side == "target" and len(set(tv.tolist())) != len(tv):
        raise MeshlabPPError(f"{path}: two points snap to one target vertex")
    return out


def export_pp(path, c, mesh, side="target", mesh_name="", template_name="o3dface-mpeg4-38"):
    """Write the picked points of one side of `c` as a MeshLab .pp file (unpicked are left out).

    mesh : (V, F) of that side (positions come from its V).
    """
    V = np.asarray(mesh[0], np.float64)
    ids = c.target_vertices if side == "target" else c.source_vertices
    keep = np.flatnonzero(ids >= 0)
    return write_pp(path, [c.names[i] for i in keep], V[ids[keep]], mesh_name=mesh_name,
                    template_name=template_name)


READERS = {"pp": read_pp, "pptpl": read_pptpl}
WRITERS = {"pp": write_pp, "pptpl": write_pptpl}
