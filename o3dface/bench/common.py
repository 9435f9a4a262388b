"""What `o3dface bench deform` and `bench deform --scale` (and `bench app`, `bench export`)
share: the meshes (the sample targets and target-a's Loop subdivisions), their 38 controls, the
control motion that drives them, and the frame timer."""

from __future__ import annotations

import gc
import time

import numpy as np

__all__ = ["K_CONTROLS", "farthest_point_controls", "sample_controls", "motion", "meshes", "time_frames"]

K_CONTROLS = 38


def farthest_point_controls(V, k=K_CONTROLS, seed=0):
    """(k,) int64 vertex ids by farthest-point sampling from a seeded random start."""
    from o3dface.mesh.graph import farthest_points

    return farthest_points(V, k, seed=seed)


def sample_controls(name, V):
    """((38,) int64 control vertex ids on sample target `name`, how they were chosen)."""
    try:
        from o3dface.correspondence import load_correspondences
        from o3dface.sample import correspondences_path

        c = np.asarray(load_correspondences(correspondences_path(name)).target_vertices, np.int64)
        if len(c) == K_CONTROLS and (c >= 0).all() and c.max() < len(V) and len(np.unique(c)) == len(c):
            return c, "sample correspondences"
    except (ImportError, OSError, ValueError):
        pass
    return farthest_point_controls(V), "farthest-point sampling"


def motion(target, controls, frames):
    """(frames, k, 3) float64 control displacements: the six expressions, each ramped 0-1-0."""
    from o3dface.sample import EXPRESSIONS

    names = list(EXPRESSIONS)
    out = np.empty((frames, len(controls), 3))
    full = {e: (target.expression(e) - target.V)[controls] for e in names}
    for f in range(frames):
        x = f * len(names) / frames
        out[f] = np.sin(np.pi * (x % 1.0)) * full[names[int(x)]]
    return out


def meshes(max_subdiv):
    """[dict]: per mesh its label ('mesh'), V (n, 3) float64, F (m, 3) int64, controls (38,) int64,
    regions (n,) int64, the sample 'target' whose expressions drive it and its 'base_controls'
    (on a subdivided mesh: target-a and its controls), and 'controls_from' (how they were chosen)."""
    from scipy.spatial import cKDTree

    from o3dface.sample import TARGET_NAMES, load_target

    out = []
    for name in TARGET_NAMES:
        t = load_target(name)
        c, how = sample_controls(name, t.V)
        out.append({"mesh": name, "V": t.V, "F": t.F, "controls": c, "regions": t.regions,
                    "target": t, "base_controls": c, "controls_from": how})
    base = out[0]
    if max_subdiv:
        import open3d as o3d

        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(base["V"]),
                                      o3d.utility.Vector3iVector(base["F"].astype(np.int32)))
        for s in range(1, max_subdiv + 1):
            m = m.subdivide_loop(number_of_iterations=1)
            V = np.asarray(m.vertices, np.float64).copy()
            F = np.asarray(m.triangles, np.int64).copy()
            tree = cKDTree(V)
            c = tree.query(base["V"][base["controls"]])[1].astype(np.int64)
            regions = base["regions"][cKDTree(base["V"]).query(V)[1]]
            out.append({"mesh": f"target-a/loop{s}", "V": V, "F": F, "controls": c, "regions": regions,
                        "target": base["target"], "base_controls": base["controls"],
                        "controls_from": base["controls_from"] + " (nearest after subdivision)"})
    return out


# ----------------------------------------------------------------------------- measuring

def time_frames(fn, Ds, budget):
    """(t,) float64 seconds of fn(D) per frame D of Ds: a warm-up first (counted as a frame when
    it is slow), then frames until `budget` seconds are spent (at least 3, or 1 when one frame
    is slower than the whole budget); the garbage collector paused meanwhile."""
    t0 = time.perf_counter()
    fn(Ds[0])  # warm-up; a slow method's first call counts as a frame instead (and as budget spent)
    first = time.perf_counter() - t0
    times, todo, start = ([first], Ds[1:], t0) if first > 0.2 else ([], Ds, time.perf_counter())
    min_frames = 1 if first > budget else 3  # a frame slower than the whole budget: once is enough
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for D in todo:
            if len(times) >= min_frames and time.perf_counter() - start > budget:
                break
            t0 = time.perf_counter()
            fn(D)
            times.append(time.perf_counter() - t0)
    finally:
        if gc_was:
            gc.enable()
    return np.array(times)
