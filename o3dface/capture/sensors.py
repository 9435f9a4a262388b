"""RealSense (.bag, live) and Azure Kinect (.mkv, live) through Open3D, depth aligned to colour.

Where a device or its runtime library is missing, opening raises one SourceError saying what
is missing and how to get it; iteration skips and counts bad frames, never crashes.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from o3dface.capture import Frame, Source, SourceError, check_frame_images, depth_to_mm

__all__ = ["BagSource", "MKVSource", "RealSenseSource", "AzureKinectSource", "open_sensor"]

_K4A_HELP = ("the Azure Kinect runtime (libk4a 1.4) is needed: install the Azure Kinect Sensor SDK "
             "(packages.microsoft.com: k4a-tools, libk4a1.4) and connect the camera")
_RS_HELP = ("no RealSense camera found: connect one (USB 3) and check it with `realsense-viewer`; "
            "Open3D's PyPI wheel includes librealsense")


def _require_k4a():
    """SourceError unless libk4a (and libk4arecord) load; Open3D aborts the process otherwise."""
    import ctypes

    for lib in ("libk4a.so", "libk4arecord.so"):
        try:
            ctypes.CDLL(lib)
        except OSError:
            raise SourceError(f"{lib} not found: {_K4A_HELP}") from None


def _rgbd_arrays(rgbd):
    """(color uint8 (H, W, 3), raw depth (H, W)) from a legacy or tensor RGBDImage."""
    c, d = rgbd.color, rgbd.depth
    if hasattr(c, "as_tensor"):
        c, d = c.as_tensor().numpy(), d.as_tensor().numpy()
    c, d = np.asarray(c), np.asarray(d)
    if d.ndim == 3 and d.shape[2] == 1:     # tensor images are (H, W, 1)
        d = d[..., 0]
    if c.ndim == 3 and c.shape[2] == 4:
        c = c[..., :3]
    return np.ascontiguousarray(c), d


def _make_frame(source, i, rgbd, depth_scale, K, timestamp):
    """The Frame of an RGBDImage (K (3, 3) or None), or None after counting why it is unusable."""
    color, raw = _rgbd_arrays(rgbd)
    if raw.size and (raw.ndim != 2 or raw.dtype != np.uint16):
        source._skip(i, f"depth image is {raw.dtype}{'' if raw.ndim == 2 else f', {raw.shape[-1]} channels'}; "
                        "needs 16-bit single-channel")
        return None
    depth = depth_to_mm(raw, depth_scale) if raw.size else None
    reason = check_frame_images(color if color.size else None, depth)
    if reason:
        source._skip(i, reason)
        return None
    return Frame(color=color, depth=depth, intrinsics=None if K is None else K.copy(), timestamp=timestamp,
                 index=i, depth_source="sensor")


class _RecordingSource(Source):
    """A recording read frame by frame through an Open3D reader (self.reader): .bag, .mkv."""

    depth_scale = 1000.0

    def __len__(self):
        if self._len is None:
            raise TypeError("length unknown")
        return self._len

    def _timestamp(self, i):
        return i / self.fps

    def __iter__(self):
        i = 0
        while not self.reader.is_eof():
            rgbd = self.reader.next_frame()
            if rgbd is None or rgbd.is_empty():
                if self.reader.is_eof():
                    break
                self._skip(i, "empty frame")
            else:
                f = _make_frame(self, i, rgbd, self.depth_scale, self.K, self._timestamp(i))
                if f is not None:
                    yield f
            i += 1

    def close(self):
        if self.reader.is_opened():
            self.reader.close()


class BagSource(_RecordingSource):
    """A RealSense .bag recording (open3d.t.io.RSBagReader)."""

    kind = "bag"

    def __init__(self, path):
        import open3d as o3d

        super().__init__()
        self.reader = o3d.t.io.RSBagReader()
        if not self.reader.open(str(path)):
            raise SourceError(f"cannot open {path} as a RealSense .bag recording")
        md = self.reader.metadata
        self.fps = float(md.fps or 30.0)
        self.depth_scale = float(md.depth_scale or 1000.0)
        self.K = np.asarray(md.intrinsics.intrinsic_matrix, np.float64)
        self._len = int(round(md.stream_length_usec * 1e-6 * self.fps)) or None

    def _timestamp(self, i):
        return self.reader.get_timestamp() * 1e-6


def _k4a_intrinsics(metadata):
    """(3, 3) float64 colour intrinsics of an Azure Kinect recording (via Open3D's JSON)."""
    import open3d as o3d

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "intrinsic.json"
        o3d.io.write_azure_kinect_mkv_metadata(str(p), metadata)
        from o3dface.capture.folder import read_intrinsic_json

        return read_intrinsic_json(p)[0]


class MKVSource(_RecordingSource):
    """An Azure Kinect .mkv recording (open3d.io.AzureKinectMKVReader), depth in colour's frame."""

    kind = "mkv"

    def __init__(self, path, fps=30.0):
        import open3d as o3d

        super().__init__()
        if not Path(path).is_file():
            raise SourceError(f"no such file: {path}")
        _require_k4a()
        self.reader = o3d.io.AzureKinectMKVReader()
        if not self.reader.open(str(path)):
            raise SourceError(f"cannot open {path} as an Azure Kinect .mkv recording ({_K4A_HELP})")
        try:
            md = self.reader.get_metadata()
            self.K = _k4a_intrinsics(md)
        except BaseException:
            self.reader.close()
            raise
        self.fps = float(fps)
        self._len = int(round(md.stream_length_usec * 1e-6 * self.fps)) or None


class RealSenseSource(Source):
    """A live RealSense camera (open3d.t.io.RealSenseSensor), depth aligned to colour."""

    kind = "realsense"

    def __init__(self, device=0):
        import open3d as o3d

        super().__init__()
        try:
            devices = o3d.t.io.RealSenseSensor.enumerate_devices()
        except Exception as exc:  # librealsense missing from this build
            raise SourceError(f"RealSense support unavailable in this Open3D build ({exc}); {_RS_HELP}") from None
        if len(devices) <= device:
            raise SourceError(_RS_HELP)
        self.sensor = o3d.t.io.RealSenseSensor()
        if not self.sensor.init_sensor(o3d.t.io.RealSenseSensorConfig(), device):
            raise SourceError(f"cannot start RealSense camera {device}: {_RS_HELP}")
        md = self.sensor.get_metadata()
        self.fps = float(md.fps or 30.0)
        self.depth_scale = float(md.depth_scale or 1000.0)
        self.K = np.asarray(md.intrinsics.intrinsic_matrix, np.float64)
        self.sensor.start_capture(False)
        self._t0 = None

    def __iter__(self):
        i = 0
        while True:
            rgbd = self.sensor.capture_frame(True, True)
            t = self.sensor.get_timestamp() * 1e-6
            self._t0 = t if self._t0 is None else self._t0
            if rgbd.is_empty():
                self._skip(i, "empty frame")
            else:
                f = _make_frame(self, i, rgbd, self.depth_scale, self.K, t - self._t0)
                if f is not None:
                    yield f
            i += 1

    def close(self):
        self.sensor.stop_capture()


class AzureKinectSource(Source):
    """A live Azure Kinect (open3d.io.AzureKinectSensor), depth aligned to colour."""

    kind = "azure-kinect"

    def __init__(self, device=0, fps=30.0):
        import open3d as o3d

        super().__init__()
        _require_k4a()
        self.sensor = o3d.io.AzureKinectSensor(o3d.io.AzureKinectSensorConfig())
        try:
            ok = self.sensor.connect(device)
        except Exception as exc:
            raise SourceError(f"Azure Kinect unavailable ({exc}); {_K4A_HELP}") from None
        if not ok:
            raise SourceError(f"cannot connect to Azure Kinect {device}: {_K4A_HELP}")
        self.fps = float(fps)
        self.K = None  # the live sensor does not expose intrinsics through Open3D's Python API

    def __iter__(self):
        i = 0
        while True:
            rgbd = self.sensor.capture_frame(True)
            if rgbd is None:
                self._skip(i, "empty frame")
            else:
                f = _make_frame(self, i, rgbd, 1000.0, self.K, i / self.fps)
                if f is not None:
                    yield f
            i += 1

    def close(self):
        self.sensor.disconnect()


def open_sensor(name, **options):
    """A live sensor by name: 'realsense[:N]' or 'azure-kinect[:N]' / 'kinect[:N]'."""
    from o3dface.capture import parse_device

    kind, device = parse_device(name)
    if kind == "realsense":
        return RealSenseSource(device, **options)
    return AzureKinectSource(device, **options)
