import numpy as np
import pytest

from o3dface.arkit.livelink import (LivelinkError, decode_packet, encode_packet, livelink_csv_text, parse_timecode,
                                    timecode)
from o3dface.arkit.names import ARKIT_NAMES
from o3dface.arkit.weights import read_weights


def test_timecodes():
    assert timecode(0, 30) == "00:00:00:00.000"
    assert timecode(1 + 1 / 30, 30) == "00:00:01:01.000"
    assert timecode(3725.5, 60) == "01:02:05:30.000"
    assert timecode(0.5 / 60, 60) == "00:00:00:00.500"
    assert parse_timecode("20:33:22:41.599") == (20 * 3600 + 33 * 60 + 22, 41, 0.599)
    for bad in ("00:00:00", "00:61:00:00.0", "aa:00:00:00", "00:00:00:-1"):
        with pytest.raises(LivelinkError, match="bad timecode"):
            parse_timecode(bad)


def test_csv_rows_follow_the_header_and_read_back(tmp_path):
    rng = np.random.default_rng(1)
    W = rng.uniform(0, 1, (7, 52))
    P = rng.uniform(-0.5, 0.5, (7, 9))
    text = livelink_csv_text(W, P, fps=60)
    lines = text.splitlines()
    header = lines[0].split(",")
    row = lines[3].split(",")
    assert len(lines) == 8 and row[0] == "00:00:00:02.000" and row[1] == "61" and len(row) == 63
    assert float(row[header.index("JawLeft")]) == pytest.approx(W[2, ARKIT_NAMES.index("jawLeft")], abs=1e-8)
    assert float(row[header.index("JawRight")]) == pytest.approx(W[2, ARKIT_NAMES.index("jawRight")], abs=1e-8)
    assert float(row[header.index("HeadRoll")]) == pytest.approx(P[2, 2], abs=1e-8)
    p = tmp_path / "take.csv"
    p.write_text(text)
    take = read_weights(p)
    assert take.fps == 60 and np.allclose(take.times, np.arange(7) / 60)
    assert np.allclose(take.weights, W, atol=1e-8) and np.allclose(take.pose, P, atol=1e-8)


def test_packet_layout_is_live_links():
    v = np.linspace(-1, 1, 61)
    data = encode_packet(v, frame=1234, fps=60, device_id="dev", subject="face")
    # version 6, then length-prefixed strings, all big-endian
    assert data[0] == 6 and data[1:5] == b"\x00\x00\x00\x03" and data[5:8] == b"dev"
    assert data[8:12] == b"\x00\x00\x00\x04" and data[12:16] == b"face"
    assert int.from_bytes(data[16:20], "big") == 1234
    assert int.from_bytes(data[24:28], "big") == 60 and int.from_bytes(data[28:32], "big") == 1
    assert data[32] == 61 and len(data) == 33 + 61 * 4
    assert np.frombuffer(data[33:37], ">f4")[0] == np.float32(-1)
    p = decode_packet(data)
    assert p["version"] == 6 and p["subject"] == "face" and p["frame"] == 1234 and p["fps"] == (60, 1)
    assert np.allclose(p["values"], v, atol=1e-6)
    with pytest.raises(LivelinkError, match="do not hold 61 values"):
        decode_packet(data[:-1])
    with pytest.raises(LivelinkError, match="malformed"):
        decode_packet(data[:10])
    with pytest.raises(ValueError, match=r"values must be \(61,\)"):
        encode_packet(v[:52], 0, 60)
