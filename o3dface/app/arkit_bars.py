"""The app's ARKit section: the 52 weights of the shown frame as bars, and the Stream toggle.

    bars = ArkitBars()                       # plain controller, no window
    w = bars.weights(head, neutral, frame)   # worker thread: (52,) in [0, 1] (ARKIT_NAMES order) or None
    bars.set_stream("livelink://127.0.0.1:11111")   # main thread; None stops; StreamError if refused
    img = draw_bars(w)                       # (h, w, 3) uint8: one picture of 52 bars, grouped

The solver (o3dface.arkit.solve.ArkitSolver) is fitted to the neutral the app deforms from and
fitted again whenever that neutral changes (Set neutral, a tracker's calibration): `weights`
compares the array it is given with the one it was built on. Its One Euro filters run on the
worker's clock (time.monotonic), so scrubbing backwards does not feed them time going back.
Streaming sends each solved frame from the worker thread (o3dface.arkit.stream's senders; of
the 9 head/eye values, head yaw/pitch/roll come from the tracked pose, the eye angles are 0). Destinations go through
o3dface.arkit.stream.parse_destination: 127.0.0.1 and the protocol's port by default, never
0.0.0.0 or a broadcast address.

Thread roles: `weights` runs in the deformation worker; `set_stream`, `show` and the ArkitActions
mixin run on the main thread (only they touch widgets); a lock guards what both threads read.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from o3dface.arkit.names import ARKIT_NAMES, POSE_NAMES

__all__ = ["ArkitBars", "GROUPS", "COLUMNS", "draw_bars", "ArkitActions", "DEFAULT_URL"]

DEFAULT_URL = "livelink://127.0.0.1:11111"


def _group(name):
    for g in ("eye", "brow", "jaw", "mouth", "cheek", "nose", "tongue"):
        if name.startswith(g):
            return {"eye": "eyes", "brow": "brows", "cheek": "cheeks"}.get(g, g)
    raise ValueError(name)


# (group, indices into ARKIT_NAMES) in ARKit's order; two columns of about 30 rows each
GROUPS = tuple((g, tuple(i for i, n in enumerate(ARKIT_NAMES) if _group(n) == g))
               for g in ("eyes", "brows", "jaw", "mouth", "cheeks", "nose", "tongue"))
COLUMNS = (("eyes", "brows", "jaw", "cheeks"), ("mouth", "nose", "tongue"))


class ArkitBars:
    """The section's state: whether bars are wanted, the solver and its neutral, the stream.

    solver : callable(neutral (468, 3)) -> a solver with __call__(head, t) and reset(), default
    o3dface.arkit.solve.ArkitSolver (tests may pass another).  show : bars wanted (the toggle)."""

    def __init__(self, solver=None, show=True):
        self._make = solver
        self.show = bool(show)
        self.solver = None
        self.builds = 0              # how many times a solver was fitted (one per neutral)
        self._neutral = None
        self._lock = threading.Lock()
        self._url = None             # the destination asked for (main thread), or None
        self._dest = None            # its (kind, host, port)
        self._sender = None          # the open sender (worker thread)
        self._sending = None         # the destination the open sender sends to
        self.sent = 0                # frames sent since the stream was last started
        self.error = None            # the last stream error, in words
        self.last = None             # the last weights (52,)
        self.fps = 30.0              # the source's rate (the Live Link packets' frame rate)
        self._drawn = None           # (monotonic time, weights) of the last picture

    @property
    def streaming(self):
        return self._url is not None

    def set_stream(self, url):
        """Main thread: send to `url` from the next frame on (None stops). Raises
        o3dface.arkit.stream.StreamError for a destination it refuses (0.0.0.0, a bad scheme)."""
        from o3dface.arkit.stream import parse_destination

        dest = None if url is None else parse_destination(url.strip())
        with self._lock:
            self._url, self._dest, self.error = (None if url is None else url.strip()), dest, None
            self.sent = 0

    def weights(self, head, neutral, frame=0, pose=None):
        """Worker thread: the 52 weights of a frame (ARKIT_NAMES order, in [0, 1]), or None when
        nothing wants them (bars hidden, no stream) or there is no face or neutral.
        head, neutral : (468, 3) head-space mm.  frame : its index (the Live Link frame number).
        pose : (4, 4) camera_from_head or None: the streamed head yaw/pitch/roll (else 0)."""
        with self._lock:
            dest = self._dest
        if not self.show and dest is None:
            self._close()
            return None
        if head is None or neutral is None:
            return None
        if self.solver is None or neutral is not self._neutral:
            make = self._make
            if make is None:
                from o3dface.arkit.solve import ArkitSolver as make
            self.solver = make(np.asarray(neutral, np.float64))
            self._neutral = neutral
            self.builds += 1
        try:
            w = self.solver(np.asarray(head, np.float64), time.monotonic())
        except ValueError as exc:                  # landmarks not finite: this frame has no weights
            self.error = f"weights: {exc}"
            return None
        w = np.clip(np.asarray(w, np.float64), 0.0, 1.0)
        self.last = w
        self._send(dest, w, frame, pose)
        return w

    def _send(self, dest, w, frame, pose):
        if dest != self._sending:
            self._close()
        if dest is None:
            return
        from o3dface.arkit.stream import LivelinkSender, VmcSender

        try:
            if self._sender is None:
                kind, host, port = dest
                self._sender = (LivelinkSender if kind == "livelink" else VmcSender)(host, port)
                self._sending = dest
            extra = np.zeros(len(POSE_NAMES))
            if pose is not None:
                from o3dface.arkit.solve import head_angles

                extra[:3] = np.nan_to_num(head_angles(pose))
            self._sender.send(np.concatenate([w, extra]), int(frame), self.fps)
            self.sent += 1
        except (OSError, ValueError) as exc:        # unreachable host, python-osc missing: said, not raised
            self.error = f"stream: {type(exc).__name__}: {exc}"
            self._close()

    # a new picture at most this often: uploading it costs the main thread more than the solve
    PICTURE_EVERY_S = 1.0 / 15

    def picture(self, weights):
        """Worker thread: draw_bars(weights) when the bars are shown, the weights moved (by 0.005)
        since the last picture and PICTURE_EVERY_S has passed; else None (keep the last one)."""
        if weights is None or not self.show:
            return None
        now = time.monotonic()
        last = self._drawn
        if last is not None and (now - last[0] < self.PICTURE_EVERY_S or np.abs(weights - last[1]).max() < 0.005):
            return None
        self._drawn = (now, np.array(weights))
        return draw_bars(weights)

    def _close(self):
        if self._sender is not None:
            try:
                self._sender.close()
            except OSError:
                pass
        self._sender = self._sending = None

    def status(self):
        """One line for the section (any thread)."""
        if self.error:
            return self.error
        if self._url is None:
            return "stream off"
        return f"streaming to {self._url}: {self.sent} frames"


def _short(name):
    return name[:-4] + " L" if name.endswith("Left") else name[:-5] + " R" if name.endswith("Right") else name


def draw_bars(weights, width=320, row=10):
    """(h, width, 3) uint8 picture of the 52 weights: two columns of bars with names, grouped
    (GROUPS, COLUMNS). weights : (52,) in [0, 1] (None draws empty bars)."""
    import cv2

    w = np.zeros(len(ARKIT_NAMES)) if weights is None else np.clip(np.nan_to_num(np.asarray(weights, float)), 0, 1)
    groups = dict(GROUPS)
    rows = max(sum(len(groups[g]) + 1 for g in col) for col in COLUMNS)
    img = np.full((rows * row + 4, width, 3), 40, np.uint8)
    cw = width // len(COLUMNS)
    text_w, font = int(cw * 0.6), cv2.FONT_HERSHEY_SIMPLEX
    for c, col in enumerate(COLUMNS):
        x0, y = c * cw + 3, 2
        for g in col:
            cv2.putText(img, g, (x0, y + row - 2), font, 0.32, (150, 200, 255), 1, cv2.LINE_AA)
            y += row
            for i in groups[g]:
                cv2.putText(img, _short(ARKIT_NAMES[i]), (x0 + 4, y + row - 2), font, 0.28, (220, 220, 220), 1,
                            cv2.LINE_AA)
                bx, bw = x0 + text_w, cw - text_w - 8
                cv2.rectangle(img, (bx, y + 2), (bx + bw, y + row - 2), (70, 70, 70), -1)
                if w[i] > 0:
                    cv2.rectangle(img, (bx, y + 2), (bx + max(1, int(round(w[i] * bw))), y + row - 2),
                                  (90, 200, 120), -1)
                y += row
    return img


class ArkitActions:
    """The window's ARKit section (mixed into o3dface.app.retarget_app.RetargetApp; main thread).
    The window provides `w`, `window`, `worker`, `_message`."""

    @property
    def arkit(self):
        if self.__dict__.get("_arkit") is None:
            self._arkit = ArkitBars()
        return self._arkit

    def _show_arkit(self, picture):
        """picture : draw_bars' (h, w, 3) uint8 (drawn in the worker) or None (no change)."""
        from .launch import widget_image

        if picture is not None and self.arkit.show:
            self.w["arkit_image"].update_image(widget_image(picture))
        self.w["arkit_status"].text = self.arkit.status()

    def _on_arkit_show(self, on):
        self.arkit.show = bool(on)
        self.w["arkit_image"].visible = bool(on)
        self.window.set_needs_layout()

    def _on_arkit_stream(self, on):
        from o3dface.arkit.stream import StreamError

        try:
            self.arkit.set_stream(self.w["arkit_url"].text_value if on else None)
        except StreamError as exc:                 # refused (0.0.0.0, a bad URL): the stream stops
            self.arkit.set_stream(None)
            self.w["arkit_stream"].checked = False
            self.arkit.error = str(exc)
        self.w["arkit_status"].text = self.arkit.status()

    def _on_arkit_url(self, text):
        if self.arkit.streaming:
            self._on_arkit_stream(True)


def build_section(gui, app, em, w, section, row):
    """The ARKit section (main thread): a Show toggle, the bars picture, Stream and its URL.
    section / row : the panel's helpers (o3dface.app.panel)."""
    from .launch import widget_image

    s = section(gui, em, "ARKit weights")
    w["arkit_show"] = gui.Checkbox("Show bars")
    w["arkit_show"].checked = app.arkit.show
    w["arkit_show"].set_on_checked(app.later(app._on_arkit_show))
    w["arkit_stream"] = gui.Checkbox("Stream")
    w["arkit_stream"].set_on_checked(app.later(app._on_arkit_stream))
    s.add_child(row(gui, em, w["arkit_show"], w["arkit_stream"]))
    w["arkit_url"] = gui.TextEdit()
    w["arkit_url"].text_value = DEFAULT_URL
    w["arkit_url"].set_on_value_changed(app.later(app._on_arkit_url))
    s.add_child(w["arkit_url"])
    w["arkit_status"] = gui.Label("stream off")
    s.add_child(w["arkit_status"])
    w["arkit_image"] = gui.ImageWidget(widget_image(draw_bars(None)))
    s.add_child(w["arkit_image"])
    return s
