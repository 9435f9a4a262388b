"""`o3dface stream`: ARKit weights live, as Live Link Face UDP packets or VMC OSC messages.

    o3dface stream [--recording SRC] --to livelink://HOST:PORT [--subject NAME] [--neutral-frames N]
    o3dface stream [--recording SRC] --to vmc://HOST:PORT [--names arkit|pascal|ict]
    o3dface bench stream [--recording SRC] [--frames N]

SRC is a weights file (Live Link CSV, MediaPipe JSON/CSV: sent as they are) or anything
`o3dface retarget` tracks (the sample, a folder, a video, a sensor); without --recording the
default camera. Frames go out at the source's rate (a file is paced by its timestamps; a camera
as it comes). HOST defaults to 127.0.0.1; 0.0.0.0 (or any broadcast address) only with
--allow-any-host. Ports: Live Link 11111, VMC 39539 (their defaults).

Live Link: one datagram per frame, o3dface.arkit.livelink.encode_packet (61 values).
VMC: per frame one `/VMC/Ext/Blend/Val` (name, float) per shape, then `/VMC/Ext/Blend/Apply`
(python-osc, the optional extra `stream`, imported when used).

Latency (`bench stream`): from the moment a frame was read (capture) to the moment its packet
left the socket, per frame; the median and 95th percentile are printed.

Thread role: one thread reads, tracks, solves and sends; nothing here touches a GUI.
"""

from __future__ import annotations

import argparse
import socket
import sys
import time
from urllib.parse import urlsplit

import numpy as np

from .names import ARKIT_NAMES, POSE_NAMES, styled

__all__ = ["parse_destination", "LivelinkSender", "VmcSender", "frames_of", "stream", "main", "bench_main",
           "DEFAULT_PORTS", "StreamError"]

DEFAULT_PORTS = {"livelink": 11111, "vmc": 39539}


class StreamError(ValueError):
    """A stream that cannot start (bad destination, source), with the reason."""


def parse_destination(text, allow_any_host=False):
    """(kind, host, port) of 'livelink://HOST:PORT' or 'vmc://HOST:PORT' (HOST, PORT optional)."""
    u = urlsplit(str(text))
    if u.scheme not in DEFAULT_PORTS:
        raise StreamError(f"unknown destination {text!r}; want livelink://HOST:PORT or vmc://HOST:PORT")
    try:
        port = u.port or DEFAULT_PORTS[u.scheme]
    except ValueError:
        raise StreamError(f"bad port in {text!r}") from None
    host = u.hostname or "127.0.0.1"
    if not allow_any_host and host in ("0.0.0.0", "::", "255.255.255.255"):
        raise StreamError(f"refusing to send to {host} (every interface / broadcast); pass --allow-any-host "
                          "to mean it")
    return u.scheme, host, port


class LivelinkSender:
    """Live Link Face UDP datagrams to (host, port)."""

    def __init__(self, host, port, subject="o3dface", device_id="o3dface"):
        self.addr = (host, int(port))
        self.subject, self.device_id = subject, device_id
        self.sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_DGRAM)

    def send(self, values, frame, fps):
        from .livelink import encode_packet

        self.sock.sendto(encode_packet(values, frame, fps, device_id=self.device_id, subject=self.subject), self.addr)

    def close(self):
        self.sock.close()


class VmcSender:
    """VMC protocol OSC to (host, port): /VMC/Ext/Blend/Val per shape, then /VMC/Ext/Blend/Apply."""

    def __init__(self, host, port, style="arkit"):
        try:
            from pythonosc.udp_client import SimpleUDPClient
        except ImportError as exc:
            raise StreamError(f"vmc:// needs python-osc (pip install 'o3dface[stream]'): {exc}") from None
        self.client = SimpleUDPClient(host, int(port))
        self.names = [styled(n, style) for n in ARKIT_NAMES]

    def send(self, values, frame, fps):
        for n, v in zip(self.names, values[: len(ARKIT_NAMES)]):
            self.client.send_message("/VMC/Ext/Blend/Val", [n, float(v)])
        self.client.send_message("/VMC/Ext/Blend/Apply", [])

    def close(self):
        self.client._sock.close()


def frames_of(recording=None, neutral_frames=10, profile=None, fps=None, pace=True):
    """(fps, iterator of (index, timestamp s, values (61,), read time perf_counter)) of a source.
    A weights file yields its rows (at `fps` where given: a Live Link CSV shorter than a second
    does not tell its rate); a frame source is tracked and solved (nothing is yielded for the
    neutral calibration frames or frames without a face).
    pace: each frame is held until its time (from the first frame's) has come, as a camera
    would deliver it, and its read time is that moment: the latency is then what a live
    capture sees (tracking, solving, sending), not time spent waiting."""
    from .weights import is_weights_file

    if recording is not None and is_weights_file(recording):
        from .weights import WeightsError, read_weights

        try:
            take = read_weights(recording, fps)
        except WeightsError as exc:
            raise StreamError(str(exc)) from None
        V = np.hstack([take.weights, take.pose])
        if profile is not None:
            V[:, : len(ARKIT_NAMES)] = profile.apply(take.weights, take.times)

        def rows():
            clock = _Pacer(pace)
            for k in range(len(V)):
                yield k, float(take.times[k]), V[k], clock.wait(float(take.times[k]))
        return take.fps, rows()
    from ..capture import SourceError, open_source

    name = "webcam" if recording is None else recording
    if str(name) == "sample":
        from ..sample.recording import ensure_sample_recording

        name = ensure_sample_recording()
    try:
        src = open_source(name)
    except SourceError as exc:
        raise StreamError(f"recording {exc}") from None
    live = getattr(src, "is_webcam", False) or getattr(src, "kind", "") in ("realsense", "azure-kinect", "sensor")
    return float(getattr(src, "fps", 30.0) or 30.0), _tracked(src, neutral_frames, profile, pace and not live)


class _Pacer:
    """Holds frames until their time: wait(t) returns perf_counter() once t (s, from the first
    frame) has come (at once when not pacing)."""

    def __init__(self, pace):
        self.pace, self.t0 = pace, None

    def wait(self, t):
        now = time.perf_counter()
        if not self.pace:
            return now
        if self.t0 is None:
            self.t0 = now - t
        due = self.t0 + t
        if due > now:
            time.sleep(due - now)
        return time.perf_counter()


def _tracked(src, neutral_frames, profile, pace):
    import warnings

    from ..tracking import FaceTracker
    from .solve import ArkitSolver, head_angles

    tracker = FaceTracker(filter=True, neutral_frames=neutral_frames)
    solver = None
    clock = _Pacer(pace)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for frame in src:
                t_read = clock.wait(float(frame.timestamp))
                try:
                    r = tracker.process(frame)
                except (ValueError, ArithmeticError, np.linalg.LinAlgError):
                    continue
                if not r.ok or tracker.neutral is None:
                    continue
                if solver is None:
                    solver = ArkitSolver(tracker.neutral)
                w = solver(r.head, r.timestamp)
                if profile is not None:
                    w = profile.apply(w[None], np.array([r.timestamp]))[0]
                v = np.zeros(len(ARKIT_NAMES) + len(POSE_NAMES))
                v[: len(ARKIT_NAMES)] = w
                v[len(ARKIT_NAMES): len(ARKIT_NAMES) + 3] = np.nan_to_num(head_angles(r.pose))
                yield int(r.index), float(r.timestamp), v, t_read
    finally:
        src.close()


def stream(frames, fps, sender, max_frames=None):
    """Send every frame of `frames` (frames_of's iterator, paced there) with `sender`.
    Returns {frames, seconds, latency_ms: [per frame, read -> sent]}."""
    lat = []
    n = 0
    start = time.perf_counter()
    for index, ts, values, t_read in frames:
        sender.send(values, index, fps)
        lat.append((time.perf_counter() - t_read) * 1e3)
        n += 1
        if max_frames and n >= max_frames:
            break
    return {"frames": n, "seconds": time.perf_counter() - start, "latency_ms": lat}


def _sender(dest, args):
    kind, host, port = parse_destination(dest, args.allow_any_host)
    if kind == "livelink":
        return LivelinkSender(host, port, subject=args.subject)
    return VmcSender(host, port, style=args.names)


def _parser(prog):
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    ap.add_argument("--recording", default=None, help="weights file or frames (default: the default camera)")
    ap.add_argument("--to", default="livelink://127.0.0.1:11111", help="livelink://HOST:PORT or vmc://HOST:PORT")
    ap.add_argument("--subject", default="o3dface", help="Live Link subject name")
    ap.add_argument("--names", default="arkit", choices=("arkit", "pascal", "ict"), help="VMC shape names")
    ap.add_argument("--neutral-frames", type=int, default=10)
    ap.add_argument("--fps", type=float, default=None, help="a weights file's rate where it does not say")
    ap.add_argument("--profile", default=None, help="per-channel profile JSON (data_schema/arkit_profile)")
    ap.add_argument("--allow-any-host", action="store_true", help="allow 0.0.0.0 / broadcast destinations")
    ap.add_argument("--no-pace", action="store_true", help="send as fast as frames come")
    return ap


def _profile(path):
    if path is None:
        return None
    from .profile import load_profile

    return load_profile(path)


def main(argv=None):
    from ..cli import UserError

    a = _parser("o3dface stream").parse_args(argv)
    try:
        sender = _sender(a.to, a)
        fps, frames = frames_of(a.recording, a.neutral_frames, _profile(a.profile), a.fps, not a.no_pace)
    except (StreamError, ValueError) as exc:
        raise UserError(str(exc)) from None
    try:
        res = stream(frames, fps, sender)
    finally:
        sender.close()
    print(f"sent {res['frames']} frames to {a.to} in {res['seconds']:.1f} s", file=sys.stderr)
    return 0


def bench_main(argv=None):
    """`o3dface bench stream`: capture -> packet latency, to a UDP sink on 127.0.0.1."""
    from ..cli import UserError

    ap = _parser("o3dface bench stream")
    ap.add_argument("--frames", type=int, default=0, help="stop after N frames (0: all)")
    a = ap.parse_args(argv)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    port = sink.getsockname()[1]
    kind = urlsplit(a.to).scheme or "livelink"
    try:
        sender = _sender(f"{kind}://127.0.0.1:{port}", a)
        fps, frames = frames_of(a.recording or "sample", a.neutral_frames, _profile(a.profile), a.fps,
                                not a.no_pace)
    except (StreamError, ValueError) as exc:
        raise UserError(str(exc)) from None
    try:
        res = stream(frames, fps, sender, max_frames=a.frames or None)
    finally:
        sender.close()
        sink.close()
    lat = np.array(res["latency_ms"])
    if not len(lat):
        raise UserError("no frame was sent (no face tracked?)")
    rest = lat[1:] if len(lat) > 1 else lat      # the first frame also builds the solver (one-time setup)
    print(f"{kind} stream of {a.recording or 'sample'}: {res['frames']} frames; capture -> packet latency "
          f"median {np.median(rest):.2f} ms, p95 {np.percentile(rest, 95):.2f} ms, max {rest.max():.2f} ms "
          f"(first frame, with setup: {lat[0]:.1f} ms)")
    return 0
