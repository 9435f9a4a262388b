"""The embedded sample recording: the performer's six expressions with small head motion,
ray cast into a Kinect-like 640x480 colour + 16-bit depth sequence, with ground truth.

    from o3dface.sample.recording import ensure_sample_recording, load_recording
    path = ensure_sample_recording()        # made once in $O3DFACE_CACHE (~/.cache/o3dface/)
    rec = load_recording(path)              # ground truth: rec.expression, rec.weights, rec.pose
    true = true_control_displacements(rec)  # (T, 38, 3) mm, head space

    o3dface sample [--out DIR]              # the command

Layout (data_schema/recording.md): color/000000.jpg, depth/000000.png (uint16 mm),
intrinsic.json (Open3D pinhole JSON + depth_scale, fps), ground_truth.npz. Rendering is CPU
ray casting (open3d.t.geometry.RaycastingScene: exact depth, Lambert shading of a key light on
per-vertex albedo), with seeded sensor noise and holes; deterministic.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["WIDTH", "HEIGHT", "FPS", "INTRINSICS", "VERSION", "Recording", "sequence", "render_frame",
           "make_recording", "ensure_sample_recording", "load_recording", "cache_dir",
           "true_control_displacements", "true_surface_points", "camera_from_model", "main"]

WIDTH, HEIGHT, FPS = 640, 480, 30.0
INTRINSICS = np.array([[525.0, 0, 319.5], [0, 525.0, 239.5], [0, 0, 1]])  # Kinect v1 colour
VERSION = 1
DISTANCE = 560.0      # mm from the camera to the head's centre (the face is ~100 mm nearer)
WALL = 1400.0         # mm, a back wall the depth camera sees
STILL, RAMP, HOLD, TAIL = 20, 8, 8, 10
SEED = 7
_NPZ_ERRORS = (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile)  # what a broken .npz raises


def _rot(axis, a):
    c, s = np.cos(a), np.sin(a)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def camera_from_model(yaw, pitch, roll, offset=(0.0, 0.0, 0.0)):
    """(4, 4) float64 camera_from_model: head rotated (radians; yaw about +y, pitch about +x,
    roll about +z of the model) then placed DISTANCE in front of the camera (+ offset mm)."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0]) @ _rot(2, roll) @ _rot(1, yaw) @ _rot(0, pitch)
    T[:3, 3] = np.array([0.0, 0.0, DISTANCE]) + np.asarray(offset, np.float64)
    return T


def sequence():
    """The sample's script: list of (expression or 'neutral', amount, camera_from_model, still)."""
    from o3dface.sample import EXPRESSIONS

    out = [("neutral", 0.0, camera_from_model(0, 0, 0), True) for _ in range(STILL)]
    k = 0

    def moving(expr, amount):
        nonlocal k
        t = k / FPS
        k += 1
        pose = camera_from_model(np.radians(6) * np.sin(2 * np.pi * t / 3.1),
                                 np.radians(4) * np.sin(2 * np.pi * t / 2.3 + 0.7),
                                 np.radians(2) * np.sin(2 * np.pi * t / 4.1 + 1.3),
                                 (6 * np.sin(2 * np.pi * t / 3.7), 3 * np.sin(2 * np.pi * t / 2.9), 0))
        out.append((expr, amount, pose, False))

    for expr in EXPRESSIONS:
        for i in range(RAMP):
            s = (i + 1) / RAMP
            moving(expr, s * s * (3 - 2 * s))
        for _ in range(HOLD):
            moving(expr, 1.0)
        for i in range(RAMP):
            s = 1 - (i + 1) / RAMP
            moving(expr, s * s * (3 - 2 * s))
    for _ in range(TAIL):
        moving("neutral", 0.0)
    return out


def _rays(K=INTRINSICS, width=WIDTH, height=HEIGHT):
    u, v = np.meshgrid(np.arange(width), np.arange(height))
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u, float)], -1)
    return np.concatenate([np.zeros_like(d), d], -1).reshape(-1, 6).astype(np.float32)


def render_frame(V_cam, F, colors, rng=None, K=INTRINSICS, width=WIDTH, height=HEIGHT):
    """Ray cast a head into (color (H, W, 3) uint8 RGB, depth (H, W) uint16 mm, 0 = none).

    V_cam : (n, 3) float64 camera-space mm.  F : (m, 3) int64.  colors : (n, 3) uint8 albedo.
    rng : a numpy Generator for sensor noise (depth noise, holes at grazing angles and at
    random, colour noise), or None for a noise-free render.
    """
    import open3d as o3d

    from o3dface.tracking.geometry import vertex_normals

    z = WALL
    wall = np.array([[-3000, -3000, z], [3000, -3000, z], [3000, 3000, z], [-3000, 3000, z]], np.float32)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(V_cam.astype(np.float32), F.astype(np.uint32))
    scene.add_triangles(wall, np.array([[0, 2, 1], [0, 3, 2]], np.uint32))
    rays = _rays(K, width, height)
    ans = scene.cast_rays(o3d.core.Tensor(rays), nthreads=0)
    t = ans["t_hit"].numpy().astype(np.float64)
    geom = ans["geometry_ids"].numpy()
    prim = ans["primitive_ids"].numpy().astype(np.int64)
    uv = ans["primitive_uvs"].numpy().astype(np.float64)
    hit = np.isfinite(t)
    head = hit & (geom == 0)
    dirs = rays[:, 3:].astype(np.float64)
    dirs_n = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    light = np.array([0.35, -0.55, -1.0])
    light /= np.linalg.norm(light)
    rgb = np.zeros((len(rays), 3))
    idx = np.nonzero(head)[0]
    tri = F[prim[idx]]
    bary = np.column_stack([1 - uv[idx, 0] - uv[idx, 1], uv[idx, 0], uv[idx, 1]])
    N = vertex_normals(V_cam, F)
    n = np.einsum("kj,kjc->kc", bary, N[tri])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    facing = np.einsum("kc,kc->k", n, dirs_n[idx])
    n[facing > 0] *= -1
    albedo = np.einsum("kj,kjc->kc", bary, colors[tri].astype(np.float64))
    lam = np.clip(n @ light, 0, None)
    # Blinn-Phong highlight of the key light: skin's sheen, for shape cues
    half = light[None, :] - dirs_n[idx]
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    spec = 28.0 * np.clip(np.einsum("kc,kc->k", n, half), 0, None) ** 24
    rgb[idx] = albedo * (0.30 + 0.75 * lam[:, None]) + spec[:, None]
    widx = np.nonzero(hit & (geom == 1))[0]
    rgb[widx] = np.array([178.0, 180.0, 186.0]) * (0.30 + 0.75 * max(float(np.array([0, 0, -1.0]) @ light), 0))
    depth = np.where(hit, t, 0.0)  # rays have z = 1: t is the depth along the camera axis
    if rng is not None:
        noise = rng.normal(0.0, 1.0, len(depth)) * 0.6 * (depth / 600.0) ** 2
        depth = depth + np.where(head, noise, 0.0)  # the flat wall stays clean (small files)
        grazing = np.zeros(len(depth), bool)
        grazing[idx] = np.abs(facing) < 0.12
        depth[grazing | (rng.random(len(depth)) < 0.005)] = 0.0
        rgb = rgb + rng.normal(0.0, 2.0, rgb.shape)
    color = np.clip(np.round(rgb), 0, 255).astype(np.uint8).reshape(height, width, 3)
    depth = np.clip(np.round(depth), 0, 65535).astype(np.uint16).reshape(height, width)
    return color, depth


def make_recording(out, frames=None, log=print):
    """Render the sample recording into folder `out` (replaced atomically when done).

    frames : only the first `frames` frames of the script (tests), or None for all.
    Returns the Path of the finished recording.
    """
    from o3dface.sample.performer import load_performer

    out = Path(out)
    perf = load_performer()
    script = sequence()[: frames or None]
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "color").mkdir(parents=True)
    (tmp / "depth").mkdir()
    t0 = time.perf_counter()
    try:
        _render_into(tmp, script, perf, log)
    except BaseException:  # interrupted or failed: no half-made folder left behind
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        os.replace(out, old)
        os.replace(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        out.parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp, out)
    if log:
        log(f"{out}: {len(script)} frames {WIDTH}x{HEIGHT} in {time.perf_counter() - t0:.1f} s")
    return out


def _render_into(tmp, script, perf, log):
    """Render `script` with `perf` into the folder tmp: images, intrinsic.json, ground_truth.npz."""
    import cv2

    from o3dface import atomic
    from o3dface.capture.folder import write_intrinsic_json

    rng = np.random.default_rng(SEED)
    t0 = time.perf_counter()
    W, poses, names, amounts, still = [], [], [], [], []
    for i, (expr, amount, pose, is_still) in enumerate(script):
        w = perf.weights(expr, amount) if expr != "neutral" else np.zeros(len(perf.all_blendshape_names))
        V = perf.shape(w) @ pose[:3, :3].T + pose[:3, 3]
        color, depth = render_frame(V, perf.F, perf.colors, rng)
        ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(color, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95])
        ok2, png = cv2.imencode(".png", depth)
        assert ok and ok2
        (tmp / "color" / f"{i:06d}.jpg").write_bytes(jpg.tobytes())
        (tmp / "depth" / f"{i:06d}.png").write_bytes(png.tobytes())
        W.append(w)
        poses.append(pose)
        names.append(expr)
        amounts.append(amount)
        still.append(is_still)
        if log and (i + 1) % 25 == 0:
            log(f"  rendered {i + 1}/{len(script)} frames ({time.perf_counter() - t0:.0f} s)")
    write_intrinsic_json(tmp / "intrinsic.json", INTRINSICS, WIDTH, HEIGHT, depth_scale=1000.0, fps=FPS)
    atomic.save_npz(tmp / "ground_truth.npz", version=np.int32(VERSION), expression=np.array(names),
                    amount=np.array(amounts), weights=np.array(W, np.float32),
                    expression_names=np.array(perf.all_blendshape_names), pose=np.array(poses),
                    still=np.array(still), timestamps=np.arange(len(script)) / FPS, fps=np.float64(FPS),
                    intrinsics=INTRINSICS, identity_seed=np.int32(perf.identity_seed))


def cache_dir():
    """The o3dface cache folder: $O3DFACE_CACHE, else ~/.cache/o3dface."""
    return Path(os.environ.get("O3DFACE_CACHE") or Path.home() / ".cache" / "o3dface")


def _complete(path):
    gt = path / "ground_truth.npz"
    if not gt.is_file():
        return False
    try:
        with np.load(gt) as d:
            n, v = len(d["expression"]), int(d["version"])
    except _NPZ_ERRORS:
        return False
    return (v == VERSION and n == len(sequence()) and len(list((path / "color").glob("*.jpg"))) == n
            and len(list((path / "depth").glob("*.png"))) == n)


@contextlib.contextmanager
def _locked(path):
    """Hold an exclusive lock on the file `path` (made if missing) while inside: one process
    at a time (fcntl; no lock where fcntl is missing)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        yield
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        yield


def ensure_sample_recording(log=None):
    """Path of the full sample recording, made in the cache folder on first use.

    Safe to call from parallel processes (takes run side by side): one makes it while the
    others wait, then they all use it.
    """
    path = cache_dir() / f"sample-recording-v{VERSION}"
    if not _complete(path):
        with _locked(path.parent / f".{path.name}.lock"):
            if not _complete(path):  # another process may have made it while this one waited
                for stale in path.parent.glob(f".{path.name}.partial-*"):  # a killed run's
                    shutil.rmtree(stale, ignore_errors=True)
                make_recording(path, log=log)
    return path


@dataclass(frozen=True)
class Recording:
    """A recording with ground truth (the sample's layout).

    path : its folder.  expression : (T,) str.  amount : (T,) float64.
    weights : (T, 53) float64 in expression_names (ICT) order.  pose : (T, 4, 4) float64
    camera_from_model (model = the performer's head space).  still : (T,) bool.
    intrinsics : (3, 3) float64.  fps : float.
    """

    path: Path
    expression: np.ndarray
    amount: np.ndarray
    weights: np.ndarray
    expression_names: tuple
    pose: np.ndarray
    still: np.ndarray
    intrinsics: np.ndarray
    fps: float

    def __len__(self):
        return len(self.expression)

    def source(self):
        """The recording's frames (an o3dface.capture source)."""
        from o3dface.capture import open_source

        return open_source(self.path)


def load_recording(path=None):
    """A Recording from a folder with ground_truth.npz (None or 'sample': the sample)."""
    if path is None or str(path) == "sample":
        path = ensure_sample_recording()
    path = Path(path)
    gt = path / "ground_truth.npz"
    if not gt.is_file():
        raise ValueError(f"{path}: no ground_truth.npz (not a recording with ground truth)")
    try:
        with np.load(gt) as d:
            return Recording(path, d["expression"].astype(str), d["amount"].astype(np.float64),
                             d["weights"].astype(np.float64), tuple(str(s) for s in d["expression_names"]),
                             d["pose"].astype(np.float64), d["still"].astype(bool),
                             d["intrinsics"].astype(np.float64), float(d["fps"]))
    except _NPZ_ERRORS as exc:
        raise ValueError(f"{gt}: unreadable ground truth ({exc})") from None


def _as_recording(recording):
    return recording if isinstance(recording, Recording) else load_recording(recording)


def anchor_points(recording, anchors, frame=0):
    """Surface points of the performer under anchors in one frame: (triangle ids (k,),
    barycentric (k, 3)) on the performer's mesh.

    anchors : (k, 2) float64 pixels (x, y): the surface hit by each pixel's ray (a ray that
    misses takes the surface point closest to it at the head's depth); or (k, 3) float64
    camera-space mm (e.g. lifted landmarks): the closest surface point to each.
    """
    import open3d as o3d

    from o3dface.sample.performer import load_performer

    rec = _as_recording(recording)
    perf = load_performer()
    A = np.asarray(anchors, np.float64)
    if A.ndim != 2 or A.shape[1] not in (2, 3):
        raise ValueError(f"anchors must be (k, 2) pixels or (k, 3) camera-space mm, got {A.shape}")
    pose = rec.pose[frame]
    V = perf.shape(rec.weights[frame]) @ pose[:3, :3].T + pose[:3, 3]
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(V.astype(np.float32), perf.F.astype(np.uint32))
    if A.shape[1] == 3:
        c = scene.compute_closest_points(o3d.core.Tensor(A.astype(np.float32)))
        tri = c["primitive_ids"].numpy().astype(np.int64)
        uv = c["primitive_uvs"].numpy().astype(np.float64)
    else:
        K = rec.intrinsics
        d = np.column_stack([(A[:, 0] - K[0, 2]) / K[0, 0], (A[:, 1] - K[1, 2]) / K[1, 1], np.ones(len(A))])
        rays = np.concatenate([np.zeros_like(d), d], 1).astype(np.float32)
        ans = scene.cast_rays(o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy()
        tri = ans["primitive_ids"].numpy().astype(np.int64)
        uv = ans["primitive_uvs"].numpy().astype(np.float64)
        miss = ~np.isfinite(t)
        if miss.any():
            c = scene.compute_closest_points(o3d.core.Tensor((d[miss] * pose[2, 3]).astype(np.float32)))
            tri[miss] = c["primitive_ids"].numpy()
            uv[miss] = c["primitive_uvs"].numpy()
    bary = np.column_stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]])
    return tri, bary


def true_surface_points(recording, triangles, barycentric):
    """(T, k, 3) float64 mm: surface points carried by barycentric coordinates, head space."""
    from o3dface.sample.performer import load_performer

    rec = _as_recording(recording)
    perf = load_performer()
    return np.stack([perf.points(w, triangles, barycentric) for w in rec.weights])


def true_control_displacements(recording, anchors=None, frame=0, controls=None):
    """(T, 38, 3) float64 mm: the TRUE head-space displacement of each control point.

    A control point's true motion is that of the performer's surface point under its landmark
    in the neutral frame `frame` (carried along by barycentric coordinates on the performer's
    mesh), relative to that frame, in the performer's head space (+y up, +z to the viewer).
    anchors : the control landmarks in that frame, as (38, 3) camera-space mm (e.g. the
    tracker's lifted neutral points: the closest surface point is used, robust at the chin's
    silhouette) or (38, 2) pixels (the surface hit by each pixel's ray); None = the lifted
    landmarks of FaceTracker on that frame.
    controls : (38,) source vertex ids (default o3dface.controls.source_vertices()).
    """
    rec = _as_recording(recording)
    if anchors is None:
        from o3dface.controls import source_vertices
        from o3dface.tracking import FaceTracker

        frame_data, reason = rec.source().read(frame)
        r = FaceTracker(filter=False).process(frame_data) if frame_data is not None else None
        if r is None or not r.ok:
            raise ValueError(f"no face tracked in frame {frame} of {rec.path}")
        ids = source_vertices() if controls is None else np.asarray(controls, np.int64)
        anchors = r.points[ids]
    tri, bary = anchor_points(rec, anchors, frame)
    P = true_surface_points(rec, tri, bary)
    return P - P[frame]


def main(argv=None):
    from o3dface.cli import UserError

    ap = argparse.ArgumentParser(prog="o3dface sample", description="Make the embedded sample RGB-D "
                                 "recording (640x480 colour + 16-bit depth, intrinsics, ground truth).")
    ap.add_argument("--out", help="folder to write (default: the cache, $O3DFACE_CACHE or ~/.cache/o3dface)")
    ap.add_argument("--frames", type=int, help="only the first N frames (quick look)")
    args = ap.parse_args(argv)
    if args.frames is not None and args.frames < 1:
        raise UserError("--frames must be at least 1")
    if args.frames is not None and not args.out:
        raise UserError("--frames needs --out (the cache holds the whole recording)")
    if args.out:
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise UserError(f"{out} exists and is not a folder")
        if out.is_dir() and any(out.iterdir()) and not (out / "ground_truth.npz").is_file():
            raise UserError(f"{out} is a non-empty folder that is not a recording; choose another")
        make_recording(out, frames=args.frames)
    else:
        print(ensure_sample_recording(log=print))
    return 0
