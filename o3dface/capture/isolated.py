"""Native recording readers (RealSense .bag, Azure Kinect .mkv) kept out of our process.

Open3D's readers crash the process on some broken files (a 21-byte `#ROSBAG V2.0` file with a
huge record-header length: SIGSEGV, no message). So the container's header is checked here
first, in Python (`check_bag_header`, `check_mkv_header`), and the reader itself runs in a
spawned child process that streams Frames back through a pipe (`IsolatedRecording`): a crash
in the library becomes one SourceError, "not a readable .bag: the reader crashed (SIGSEGV)
at frame N", exit 2 from the CLI, and the take's other work is unharmed.
"""

from __future__ import annotations

import signal
import struct
import warnings

from o3dface.capture import Frame, Source, SourceError

__all__ = ["check_bag_header", "check_mkv_header", "IsolatedRecording", "BAG_MAGIC"]

BAG_MAGIC = b"#ROSBAG V2.0\n"
_EBML = b"\x1a\x45\xdf\xa3"


def _head(path, n):
    from o3dface.safeio import check_regular

    st = check_regular(path, SourceError)
    with open(path, "rb") as fh:
        return fh.read(n), st.st_size


def check_bag_header(path):
    """SourceError "not a readable .bag: ..." unless `path` starts like a rosbag 2.0 file: the
    magic line, then a bag-header record (op 0x03) whose header and data lengths fit the file
    and whose index position lies inside it."""
    data, size = _head(path, 1 << 16)
    where = f"{path}: not a readable .bag"
    if not data.startswith(BAG_MAGIC):
        raise SourceError(f"{where} (it does not start with {BAG_MAGIC[:-1].decode()!r})")
    pos = len(BAG_MAGIC)
    if size < pos + 8:
        raise SourceError(f"{where}: cut short after its first line ({size} bytes)")
    (hlen,) = struct.unpack_from("<I", data, pos)
    if hlen > 4096 or pos + 4 + hlen + 4 > min(size, len(data)):
        raise SourceError(f"{where}: its first record claims a {hlen}-byte header, past the end of the file")
    fields, at, end = {}, pos + 4, pos + 4 + hlen
    while at + 4 <= end:
        (flen,) = struct.unpack_from("<I", data, at)
        if at + 4 + flen > end:
            raise SourceError(f"{where}: a header field runs past its record")
        key, eq, value = data[at + 4:at + 4 + flen].partition(b"=")
        if not eq:
            raise SourceError(f"{where}: a header field without '='")
        fields[key] = value
        at += 4 + flen
    if fields.get(b"op") != b"\x03":
        raise SourceError(f"{where}: its first record is not the bag header")
    (dlen,) = struct.unpack_from("<I", data, end)
    if end + 4 + dlen > size:
        raise SourceError(f"{where}: its bag header claims {dlen} bytes of data past the end of the file")
    index = fields.get(b"index_pos", b"")
    if len(index) != 8 or struct.unpack("<Q", index)[0] > size:
        raise SourceError(f"{where}: its index position is missing or past the end of the file (unfinished "
                          "recording? re-index it with `rosbag reindex`)")


def _vint(data, at):
    """(value, length) of an EBML variable-size integer at `at`, or (None, 0)."""
    if at >= len(data) or data[at] == 0:
        return None, 0
    n = 8 - data[at].bit_length() + 1
    if at + n > len(data):
        return None, 0
    v = data[at] & (0xFF >> n)
    for b in data[at + 1:at + n]:
        v = (v << 8) | b
    return v, n


def check_mkv_header(path):
    """SourceError "not a readable .mkv: ..." unless `path` starts with an EBML header that
    fits the file and names the matroska doc type."""
    data, size = _head(path, 1 << 16)
    where = f"{path}: not a readable .mkv"
    if not data.startswith(_EBML):
        raise SourceError(f"{where} (no EBML header: not a Matroska file)")
    n, k = _vint(data, 4)
    if n is None or 4 + k + n > min(size, len(data)):
        raise SourceError(f"{where}: its EBML header claims more bytes than the file has")
    if b"matroska" not in data[4 + k:4 + k + n]:
        raise SourceError(f"{where}: its EBML doc type is not matroska")
    if size < 4 + k + n + 16:
        raise SourceError(f"{where}: nothing after its header ({size} bytes)")


def _child_main(kind, path, options, conn):
    """Child process: open the recording with Open3D, send ('meta', dict), then ('frame',
    Frame) / ('skip', i, reason) per frame, then ('end',); ('error', message) on a SourceError."""
    from o3dface.capture import sensors

    try:
        src = sensors.BagSource(path) if kind == "bag" else sensors.MKVSource(path, **options)
    except SourceError as exc:
        conn.send(("error", str(exc)))
        return
    conn.send(("meta", {"fps": src.fps, "len": src._len, "K": src.K}))
    src._skip = lambda i, reason: conn.send(("skip", i, reason))
    try:
        for f in src:
            conn.send(("frame", f))
        conn.send(("end",))
    except (BrokenPipeError, EOFError):
        pass
    finally:
        src.close()


class IsolatedRecording(Source):
    """A .bag / .mkv read by Open3D in a spawned child process (see the module docstring).

    kind : 'bag' | 'mkv'.  target : the child's entry point (tests pass their own)."""

    def __init__(self, kind, path, options=None, target=_child_main):
        import multiprocessing as mp

        super().__init__()
        self.kind, self.path, self._done = kind, str(path), 0
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=target, args=(kind, self.path, dict(options or {}), child), daemon=True)
        self._proc.start()
        child.close()
        msg = self._recv("while opening it")
        if msg[0] == "error":
            self.close()
            raise SourceError(msg[1])
        meta = msg[1]
        self.fps, self._len, self.K = float(meta["fps"]), meta["len"], meta["K"]

    def __len__(self):
        if self._len is None:
            raise TypeError("length unknown")
        return self._len

    def _recv(self, when):
        try:
            return self._conn.recv()
        except (EOFError, OSError):
            self._proc.join(10)
            code = self._proc.exitcode
            if code is not None and code < 0:
                how = signal.Signals(-code).name
            else:
                how = f"exit code {code}" if code is not None else "no answer"
            self.close()
            raise SourceError(f"{self.path}: not a readable .{self.kind}: the reader crashed ({how}) {when}") from None

    def __iter__(self):
        while True:
            msg = self._recv(f"at frame {self._done}")
            if msg[0] == "end":
                break
            if msg[0] == "skip":
                self.skipped[msg[2]] = self.skipped.get(msg[2], 0) + 1
                warnings.warn(f"{self.kind}: skipped frame {msg[1]}: {msg[2]}", stacklevel=2)
            elif msg[0] == "frame" and isinstance(msg[1], Frame):
                self._done += 1
                yield msg[1]

    def close(self):
        p = getattr(self, "_proc", None)
        if p is not None and p.is_alive():
            p.terminate()
            p.join(5)
        if getattr(self, "_conn", None) is not None:
            self._conn.close()
            self._conn = None
