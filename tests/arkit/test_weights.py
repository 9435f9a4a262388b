import json

import numpy as np
import pytest

from o3dface.arkit.names import ARKIT_NAMES
from o3dface.arkit.weights import WeightsError, is_weights_file, read_weights, write_weights_json


def test_mediapipe_json_and_our_dump(tmp_path):
    frames = [{"timestamp_ms": 40 * k, "face_blendshapes": [[{"category_name": "_neutral", "score": 0.9},
                                                              {"category_name": "jawOpen", "score": 0.1 * k},
                                                              {"category_name": "eyeBlinkLeft", "score": 0.5}]]}
              for k in range(5)]
    p = tmp_path / "mp.json"
    p.write_text(json.dumps(frames))
    assert is_weights_file(p)
    take = read_weights(p)
    assert take.fps == pytest.approx(25) and np.allclose(take.times, np.arange(5) * 0.04)
    assert np.allclose(take.weights[:, ARKIT_NAMES.index("jawOpen")], 0.1 * np.arange(5))
    assert take.present.sum() == 2
    out = write_weights_json(tmp_path / "dump.json", take, style="ict")
    doc = json.loads(out.read_text())
    assert doc["names"][0] == "eyeBlink_L" and len(doc["names"]) == 61
    back = read_weights(out)
    assert np.allclose(back.weights, take.weights, atol=1e-6) and back.fps == pytest.approx(25)


def test_plain_csv_any_style(tmp_path):
    p = tmp_path / "w.csv"
    p.write_text("frame,timestamp,eyeBlink_L,MouthSmileRight,somethingElse\n0,0.0,0.5,0.25,7\n1,0.5,1,0,7\n")
    take = read_weights(p)
    assert take.fps == 2 and take.weights[0, ARKIT_NAMES.index("eyeBlinkLeft")] == 0.5
    assert take.weights[0, ARKIT_NAMES.index("mouthSmileRight")] == 0.25


@pytest.mark.parametrize("text,message", [
    ("a,b\n1,2\n", "no column is an ARKit blendshape name"),
    ("jawOpen\n", "no frame"),
    ("jawOpen,eyeBlinkLeft\n0.1\n", "line 2 has 1 cells, the header 2"),
    ("jawOpen\nx\n", "line 2: not a number"),
    ("jawOpen\nnan\n", "not a finite number"),
    ("Timecode,BlendShapeCount,JawOpen\n00:00:0x:00.000,61,0\n", "bad timecode"),
])
def test_bad_files_one_line(tmp_path, text, message):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(WeightsError, match=message):
        read_weights(p)


@pytest.mark.parametrize("doc,message", [
    ([], "no frames"),
    ([1, 2], "frame 0 is not an object"),
    ([{"jawOpen": 0.1, "timestamp": "x"}], "a timestamp is not a number"),
    ([{"blendshapes": 5}], "blendshapes is not a list"),
    ({"format": "o3dface.arkit-weights", "names": ["jawOpen"], "frames": [{"time": 0}]}, "'time' and 'values'"),
    ([{"foo": 1}], "no column is an ARKit blendshape name"),
])
def test_bad_json_one_line(tmp_path, doc, message):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(WeightsError, match=message):
        read_weights(p)


def test_landmark_streams_are_not_weights(tmp_path):
    p = tmp_path / "lm.csv"
    p.write_text("frame,timestamp,point,x,y,z\n0,0,0,1,2,3\n")
    assert not is_weights_file(p) and not is_weights_file(tmp_path)
