"""Fuzz: a weights file (Live Link CSV, MediaPipe JSON, our dump) and a Live Link packet are read
or refused with their one-line error, never another exception; what is read is finite."""

import json

import numpy as np
from hypothesis import given, strategies as st

from fuzzing import FUZZ, mutated_bytes, mutated_json, only
from o3dface.arkit.livelink import LivelinkError, decode_packet, encode_packet, livelink_csv_text
from o3dface.arkit.weights import WeightsError, read_weights

CSV = livelink_csv_text(np.linspace(0, 1, 3 * 52).reshape(3, 52), fps=30).encode()
MEDIAPIPE = [{"timestamp_ms": 33 * k, "face_blendshapes": [[{"category_name": "jawOpen", "score": 0.1 * k},
                                                            {"category_name": "eyeBlinkLeft", "score": 0.2}]]}
             for k in range(3)]
DUMP = {"format": "o3dface.arkit-weights", "version": 1, "fps": 30, "names": ["jawOpen", "EyeBlinkLeft", "HeadYaw"],
        "frames": [{"frame": k, "time": k / 30, "values": [0.1, 0.2, 0.3]} for k in range(3)]}


def _read(tmp_path, name, data):
    p = tmp_path / name
    p.write_bytes(data)

    def run():
        take = read_weights(p)
        assert np.isfinite(take.weights).all() and np.isfinite(take.pose).all() and len(take) >= 1
        assert len(take.times) == len(take) and (len(take) == 1 or np.all(np.diff(take.times) > 0))
    return only(WeightsError, run, data, "weights")


@FUZZ
@given(data=st.data())
def test_livelink_csv(tmp_path_factory, data):
    _read(tmp_path_factory.mktemp("w"), "take.csv", data.draw(mutated_bytes(CSV)))


@FUZZ
@given(data=st.data())
def test_mediapipe_json(tmp_path_factory, data):
    _read(tmp_path_factory.mktemp("w"), "mp.json", data.draw(mutated_json(MEDIAPIPE)))


@FUZZ
@given(data=st.data())
def test_our_dump(tmp_path_factory, data):
    _read(tmp_path_factory.mktemp("w"), "dump.json", data.draw(mutated_json(DUMP)))


@FUZZ
@given(data=st.data())
def test_packets(data):
    packet = data.draw(mutated_bytes(encode_packet(np.zeros(61), 7, 60)))
    only(LivelinkError, lambda: decode_packet(packet), packet, "packet")


