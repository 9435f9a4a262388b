"""o3dface.capture.isolated: .bag / .mkv headers checked in Python, native readers in a child
process, so a broken recording is one SourceError, never a crash of ours (issue 21)."""

import os
import signal
import struct

import numpy as np
import pytest

from o3dface.capture import Frame, SourceError, open_source
from o3dface.capture.isolated import BAG_MAGIC, IsolatedRecording, check_bag_header, check_mkv_header


def _bag_header(index_pos=0, hlen=None, data_len=4, pad=0):
    fields = b"".join(struct.pack("<I", len(f)) + f for f in
                      (b"op=\x03", b"index_pos=" + struct.pack("<Q", index_pos), b"conn_count=\0\0\0\0"))
    return BAG_MAGIC + struct.pack("<I", len(fields) if hlen is None else hlen) + fields + \
        struct.pack("<I", data_len) + b" " * (data_len + pad)


@pytest.mark.parametrize("data, why", [
    (b"#ROSBAG V2.0\n" + struct.pack("<I", 0x7FFFFFFF) + b"\0\0\0\0", "claims a 2147483647-byte header"),
    (b"#ROSBAG V2.0\n" + b"\x10" * 60 + b"\xff" * 4, "claims a 269488144-byte header"),    # 77 bytes, 0xFF last
    (b"#ROSBAG V2.0\n\0", "cut short after its first line"),
    (b"#ROSBAG V1.2\n" + b"\0" * 40, "it does not start with '#ROSBAG V2.0'"),
    (_bag_header(index_pos=1 << 40), "its index position is missing or past the end"),
    (_bag_header(data_len=4096)[:-100], "claims 4096 bytes of data past the end"),
])
def test_broken_bag_headers_are_refused_before_any_native_code(tmp_path, data, why):
    p = tmp_path / "take.bag"
    p.write_bytes(data)
    with pytest.raises(SourceError, match="take.bag: not a readable .bag") as e:
        check_bag_header(p)
    assert why in str(e.value)
    with pytest.raises(SourceError, match="not a readable .bag"):
        open_source(p)


def test_a_well_formed_bag_header_passes(tmp_path):
    p = tmp_path / "take.bag"
    p.write_bytes(_bag_header(index_pos=64, pad=100))
    check_bag_header(p)


@pytest.mark.parametrize("data, why", [
    (b"RIFF0000AVI ", "no EBML header"),
    (b"\x1a\x45\xdf\xa3\x01\xff\xff\xff\xff\xff\xff\xff", "claims more bytes than the file has"),
    (b"\x1a\x45\xdf\xa3\x8b\x42\x82\x88webmwebm" + b"\0" * 32, "doc type is not matroska"),
])
def test_broken_mkv_headers_are_refused(tmp_path, data, why):
    p = tmp_path / "take.mkv"
    p.write_bytes(data)
    with pytest.raises(SourceError, match=why):
        check_mkv_header(p)


def crashing_reader(kind, path, options, conn):
    os.kill(os.getpid(), signal.SIGSEGV)                    # what Open3D does on some broken files


def reader_that_crashes_at_frame_2(kind, path, options, conn):
    conn.send(("meta", {"fps": 15.0, "len": 5, "K": np.eye(3)}))
    for i in range(2):
        conn.send(("frame", Frame(color=np.full((4, 4, 3), i, np.uint8), index=i, timestamp=i / 15.0)))
    conn.send(("skip", 2, "empty frame"))
    os.kill(os.getpid(), signal.SIGSEGV)


def reader_of_three_frames(kind, path, options, conn):
    conn.send(("meta", {"fps": 15.0, "len": 3, "K": np.eye(3)}))
    for i in range(3):
        conn.send(("frame", Frame(color=np.full((4, 4, 3), i, np.uint8), index=i, timestamp=i / 15.0)))
    conn.send(("end",))


def test_a_reader_that_crashes_on_open_is_one_line():
    with pytest.raises(SourceError, match=r"^x.bag: not a readable .bag: the reader crashed \(SIGSEGV\) while opening it$"):
        IsolatedRecording("bag", "x.bag", target=crashing_reader)


def test_a_reader_that_crashes_mid_stream_keeps_the_frames_before():
    src = IsolatedRecording("mkv", "x.mkv", target=reader_that_crashes_at_frame_2)
    got = []
    with pytest.warns(UserWarning, match="mkv: skipped frame 2: empty frame"):
        with pytest.raises(SourceError, match=r"the reader crashed \(SIGSEGV\) at frame 2$"):
            for f in src:
                got.append(f.index)
    assert got == [0, 1] and src.skipped == {"empty frame": 1}


def test_frames_come_through_the_pipe_as_they_were():
    src = IsolatedRecording("bag", "x.bag", target=reader_of_three_frames)
    assert src.fps == 15.0 and len(src) == 3 and np.array_equal(src.K, np.eye(3))
    frames = list(src)
    assert [f.index for f in frames] == [0, 1, 2] and frames[2].color.mean() == 2
    src.close()
    src.close()
