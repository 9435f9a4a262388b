"""Live Link Face's CSV takes and UDP packets.

    write_livelink_csv(path, weights, pose, fps)      # (T, 52) ARKit order, (T, 9) radians
    take = read_weights(path)                          # any weights file (o3dface.arkit.weights)
    data = encode_packet(values, frame, fps)           # (61,) -> bytes (one UDP datagram)
    packet = decode_packet(data)                       # -> dict

CSV layout (Live Link Face's own): a header `Timecode,BlendShapeCount,` then LIVELINK_NAMES (the
52 in the CSV's order, then HeadYaw ... RightEyeRoll), one row per frame: the timecode
`HH:MM:SS:FF.mmm` (FF the frame within the second at the take's rate, .mmm the sub-frame), 61,
and the 61 values.

UDP packet (Live Link Face's, as Unreal's Live Link plugin reads it; every number big-endian):
    uint8 version (6) | uint32 n + n bytes device id (UTF-8) | uint32 n + n bytes subject name |
    uint32 frame number | float32 sub-frame | uint32 rate numerator | uint32 rate denominator |
    uint8 value count (61) | 61 float32: the 52 in ARKIT_NAMES order (the packet's order, not the
    CSV's), then the 9 of POSE_NAMES.
"""

from __future__ import annotations

import math
import struct

import numpy as np

from .names import ARKIT_NAMES, LIVELINK_CSV_NAMES, LIVELINK_NAMES, POSE_NAMES

__all__ = ["write_livelink_csv", "livelink_csv_text", "timecode", "parse_timecode", "encode_packet",
           "decode_packet", "PACKET_VERSION", "LivelinkError"]

PACKET_VERSION = 6
_CSV_FROM_ARKIT = np.array([ARKIT_NAMES.index(n[0].lower() + n[1:]) for n in LIVELINK_CSV_NAMES])


class LivelinkError(ValueError):
    """A Live Link file or packet that cannot be read, with the reason."""


def timecode(seconds, fps):
    """`HH:MM:SS:FF.mmm` of a time in seconds at `fps` (FF: frame in the second, .mmm sub-frame)."""
    frames = float(seconds) * float(fps)
    whole = int(math.floor(frames + 1e-6))
    sub = max(0.0, frames - whole)
    per_second = int(round(fps))
    s, ff = divmod(whole, per_second)
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h:02d}:{m:02d}:{s:02d}:{ff:02d}.{min(int(round(sub * 1000)), 999):03d}"


def parse_timecode(text):
    """(seconds (int), frame (int), sub-frame (float)) of `HH:MM:SS:FF[.mmm]`; LivelinkError."""
    parts = str(text).strip().split(":")
    try:
        if len(parts) != 4:
            raise ValueError
        h, m, s = (int(p) for p in parts[:3])
        ff, _, sub = parts[3].partition(".")
        frame = int(ff)
        subf = float("0." + sub) if sub else 0.0
        if min(h, m, s, frame) < 0 or m > 59 or s > 59:
            raise ValueError
    except ValueError:
        raise LivelinkError(f"bad timecode {text!r} (want HH:MM:SS:FF.mmm)") from None
    return h * 3600 + m * 60 + s, frame, subf


def livelink_csv_text(weights, pose=None, fps=60.0, start=0.0):
    """Live Link Face CSV text. weights : (T, 52) float ARKit_NAMES order; pose : (T, 9) float
    radians (POSE_NAMES) or None (zeros); fps : the take's rate; start : first frame's time (s)."""
    W = np.asarray(weights, np.float64)
    if W.ndim != 2 or W.shape[1] != len(ARKIT_NAMES):
        raise ValueError(f"weights must be (T, {len(ARKIT_NAMES)}), got {W.shape}")
    P = np.zeros((len(W), len(POSE_NAMES))) if pose is None else np.asarray(pose, np.float64)
    if P.shape != (len(W), len(POSE_NAMES)):
        raise ValueError(f"pose must be ({len(W)}, {len(POSE_NAMES)}), got {P.shape}")
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps!r}")
    V = np.nan_to_num(np.hstack([W[:, _CSV_FROM_ARKIT], P]))
    lines = [",".join(("Timecode", "BlendShapeCount") + LIVELINK_NAMES)]
    for t, row in enumerate(V):
        lines.append(",".join([timecode(start + t / fps, fps), str(len(LIVELINK_NAMES))]
                              + [f"{v:.8f}".rstrip("0").rstrip(".") if v else "0" for v in row]))
    return "\n".join(lines) + "\n"


def write_livelink_csv(path, weights, pose=None, fps=60.0, start=0.0):
    """Write a Live Link Face CSV take atomically; returns the path."""
    from .. import atomic

    return atomic.write_text(path, livelink_csv_text(weights, pose, fps, start))


def encode_packet(values, frame, fps, subframe=0.0, device_id="o3dface", subject="o3dface"):
    """One Live Link Face UDP datagram. values : (61,) float (ARKIT_NAMES then POSE_NAMES);
    frame : int frame number at `fps` (an integer rate, or a (numerator, denominator) pair)."""
    v = np.asarray(values, np.float64)
    if v.shape != (len(ARKIT_NAMES) + len(POSE_NAMES),):
        raise ValueError(f"values must be ({len(ARKIT_NAMES) + len(POSE_NAMES)},), got {v.shape}")
    num, den = (fps if isinstance(fps, tuple) else (int(round(fps)), 1))
    dev, sub = device_id.encode("utf-8"), subject.encode("utf-8")
    return b"".join([struct.pack(">B", PACKET_VERSION), struct.pack(">I", len(dev)), dev,
                     struct.pack(">I", len(sub)), sub,
                     struct.pack(">IfIIB", int(frame) & 0xFFFFFFFF, float(subframe), num, den, len(v)),
                     struct.pack(f">{len(v)}f", *np.nan_to_num(v))])


def decode_packet(data):
    """{version, device_id, subject, frame, subframe, fps: (num, den), values: (61,) float32}
    of one datagram; LivelinkError for a malformed one."""
    try:
        b = memoryview(bytes(data))
        (version,) = struct.unpack_from(">B", b, 0)
        off = 1
        strings = []
        for _ in range(2):
            (n,) = struct.unpack_from(">I", b, off)
            if n > 1024:
                raise LivelinkError(f"string of {n} bytes")
            strings.append(bytes(b[off + 4: off + 4 + n]).decode("utf-8"))
            off += 4 + n
        frame, subframe, num, den, count = struct.unpack_from(">IfIIB", b, off)
        off += 17
        if off + 4 * count != len(b):
            raise LivelinkError(f"{len(b)} bytes do not hold {count} values")
        values = np.frombuffer(bytes(b[off:]), ">f4").astype(np.float32)
    except (struct.error, UnicodeDecodeError) as exc:
        raise LivelinkError(f"malformed Live Link packet ({exc})") from None
    return {"version": version, "device_id": strings[0], "subject": strings[1], "frame": frame,
            "subframe": subframe, "fps": (num, den), "values": values}
