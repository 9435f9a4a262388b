import numpy as np
import pytest

from o3dface.capture import SourceError, open_source
from o3dface.capture.landmarks import write_landmark_stream


@pytest.mark.parametrize("ending", [".csv", ".json", ".npz"])
def test_landmark_stream_round_trip(tmp_path, ending):
    rng = np.random.default_rng(1)
    P = rng.normal(0, 50, (5, 121, 3)) + [0, 0, 700]  # e.g. the Kinect SDK's 121 points
    path = write_landmark_stream(tmp_path / f"s{ending}", P, fps=25.0)
    src = open_source(path)
    assert len(src) == 5 and src.num_points == 121 and src.fps == 25.0
    frames = list(src)
    assert [f.index for f in frames] == list(range(5))
    np.testing.assert_allclose(np.stack([f.landmarks for f in frames]), P, atol=1e-4)
    assert frames[3].timestamp == pytest.approx(3 / 25.0)
    assert frames[0].color is None and frames[0].depth is None


def test_units_are_converted_to_mm(tmp_path):
    P = np.ones((2, 4, 3))
    np.savez(tmp_path / "m.npz", points=P, units="m")
    f = next(iter(open_source(tmp_path / "m.npz")))
    np.testing.assert_allclose(f.landmarks, 1000.0)


def test_bad_landmark_frames_are_skipped(tmp_path):
    lines = ["frame,timestamp,point,x,y,z"]
    for fr, n in enumerate([3, 3, 2, 3]):
        lines += [f"{fr},{fr / 30:.4f},{k},{k},1,{'nan' if fr == 3 and k == 0 else 2}" for k in range(n)]
    (tmp_path / "s.csv").write_text("\n".join(lines) + "\n")
    src = open_source(tmp_path / "s.csv")
    with pytest.warns(UserWarning, match="skipped frame"):
        frames = list(src)
    assert [f.index for f in frames] == [0, 1]
    assert src.skipped == {"wrong point count": 1, "non-finite points": 1}


@pytest.mark.parametrize("name, text, message", [
    ("a.csv", "frame,x\n1,2\n", "a landmark CSV needs the header frame,timestamp,point,x,y,z"),
    ("b.csv", "frame,timestamp,point,x,y,z\n0,0,0,a,b,c\n", "line 2: not numbers"),
    ("c.json", "[1, 2]", 'not a landmark stream \\(needs "format": "o3dface-landmark-stream"'),
    ("d.json", "{oops", r"d.json: not valid JSON \(line 1, column 2"),
    ("e.npz", "not a zip", "not a landmark NPZ"),
    ("f.npz", "", r"f.npz: not a landmark NPZ with a \(T, N, 3\) 'points' array \(empty file\)"),
    ("g.npz", "PK\x03\x04 truncated", r"g.npz: not a landmark NPZ with a \(T, N, 3\) 'points' array"),
    ("h.json", '{"format": "o3dface-landmark-stream", "version": 1, "fps": "fast", "frames": [{"points": [[1, 2, 3]]}]}',
     "h.json: fps must be a positive number, got 'fast'$"),
    ("i.json", '{"format": "o3dface-landmark-stream", "version": 1, "fps": -30, "frames": [{"points": [[1, 2, 3]]}]}',
     "i.json: fps must be a positive number, got -30$"),
    ("j.json", '{"format": "o3dface-landmark-stream", "version": 1, "units": ["m"], "frames": []}',
     r"j.json: unknown units \['m'\] \(known: mm, cm, m\)"),
])
def test_malformed_landmark_files(tmp_path, name, text, message):
    (tmp_path / name).write_text(text)
    with pytest.raises(SourceError, match=message):
        open_source(tmp_path / name)


def test_npz_fps_that_is_not_one_positive_number_is_one_clear_error(tmp_path):
    np.savez(tmp_path / "s.npz", points=np.zeros((2, 4, 3)), fps=np.array([25.0, 30.0]))
    with pytest.raises(SourceError, match=r"s.npz: fps must be a positive number, got array\(\[25., 30.\]\)"):
        open_source(tmp_path / "s.npz")
    np.savez(tmp_path / "s.npz", points=np.zeros((2, 4, 3)), fps=25.0)
    assert open_source(tmp_path / "s.npz").fps == 25.0


def test_writer_checks_its_input(tmp_path):
    with pytest.raises(ValueError, match=r"points must be \(T, N, 3\), got \(2, 3\)"):
        write_landmark_stream(tmp_path / "s.csv", np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"timestamps must be \(2,\), one per frame, got \(3,\)"):
        write_landmark_stream(tmp_path / "s.csv", np.zeros((2, 4, 3)), timestamps=[0.0, 0.1, 0.2])
    with pytest.raises(ValueError, match="fps must be a positive number, got 0"):
        write_landmark_stream(tmp_path / "s.json", np.zeros((2, 4, 3)), fps=0)
    assert not list(tmp_path.iterdir())  # nothing written
    ts = [0.0, 0.05]
    src = open_source(write_landmark_stream(tmp_path / "s.json", np.zeros((2, 4, 3)), timestamps=ts, fps=np.float32(20)))
    assert [f.timestamp for f in src] == ts and src.fps == 20.0


def test_landmark_schema_describes_the_json_writer(tmp_path):
    import json
    from pathlib import Path

    schema = json.loads((Path(__file__).parents[2] / "data_schema" / "landmark_stream.schema.json").read_text())
    doc = json.loads(write_landmark_stream(tmp_path / "s.json", np.zeros((2, 3, 3))).read_text())
    assert set(schema["required"]) <= set(doc)
    assert doc["format"] == schema["properties"]["format"]["const"]
    assert set(doc["frames"][0]) <= set(schema["properties"]["frames"]["items"]["properties"])


def test_the_json_writer_output_validates_against_the_schema(tmp_path):
    import json
    from pathlib import Path

    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((Path(__file__).parents[2] / "data_schema" / "landmark_stream.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    doc = json.loads(write_landmark_stream(tmp_path / "s.json", np.ones((3, 5, 3)), fps=25.0).read_text())
    jsonschema.validate(doc, schema)
    doc["frames"][1]["points"][0] = [1.0, 2.0]  # a point needs x, y and z
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(doc, schema)


def _json_stream(path, indices, n=3):
    import json

    frames = [{"points": [[1.0, 2.0, 3.0]] * n} if i is None else {"index": i, "points": [[1.0, 2.0, 3.0]] * n}
              for i in indices]
    path.write_text(json.dumps({"format": "o3dface-landmark-stream", "version": 1, "frames": frames}))
    return path


@pytest.mark.parametrize("indices, message", [
    ([0, 1, 1, 2], "frame 2: index 1 repeats the previous frame's \\(1\\)"),
    ([0, 2, 1, 3], "frame 2: index 1 is lower than the previous frame's \\(2\\)"),
    ([-1, 0, 1], "frame 0: index -1 is not a whole number from 0 to 2147483647"),
    ([0, 1.5, 2], "frame 1: index 1.5 is not a whole number"),
    ([0, 2**40], "frame 1: index 1099511627776 is not a whole number"),
    ([3, None, 4], "frame 2: index 4 repeats"),                 # a frame without an index follows the one before
])
def test_the_index_rule_refuses_repeated_decreasing_or_negative_indices(tmp_path, indices, message):
    with pytest.raises(SourceError, match=f"s.json: {message}"):
        open_source(_json_stream(tmp_path / "s.json", indices))


def test_gaps_and_missing_indices_follow_the_rule(tmp_path):
    frames = list(open_source(_json_stream(tmp_path / "s.json", [None, 4, None, 9])))
    assert [f.index for f in frames] == [0, 4, 5, 9]


def test_csv_rows_of_a_frame_are_together_and_points_appear_once(tmp_path):
    head = "frame,timestamp,point,x,y,z\n"
    rows = lambda f, ks: "".join(f"{f},{f / 30},{k},1,2,3\n" for k in ks)
    (tmp_path / "a.csv").write_text(head + rows(0, [0, 1]) + rows(1, [0, 1]) + rows(0, [0, 1]))
    with pytest.raises(SourceError, match="a.csv: line 6: frame 0 appears again after frame 1"):
        open_source(tmp_path / "a.csv")
    (tmp_path / "b.csv").write_text(head + rows(0, [1, 0]) + rows(1, [0, 0]) + rows(2, [0, 1]) + rows(3, [0, 1, 2]))
    src = open_source(tmp_path / "b.csv")
    with pytest.warns(UserWarning):
        frames = list(src)
    assert [f.index for f in frames] == [0, 2]      # shuffled point rows are fine; a repeated point is not
    assert src.skipped == {"malformed points": 1, "wrong point count": 1}
    (tmp_path / "c.csv").write_text(head + rows(5, [0]) + rows(2, [0]))
    with pytest.raises(SourceError, match="c.csv: frame 1: index 2 is lower than the previous frame's \\(5\\)"):
        open_source(tmp_path / "c.csv")


def test_npz_header_sizes_and_timestamps_are_checked_before_loading(tmp_path):
    import io
    import zipfile

    # a header claiming 2^40 frames over a few bytes of data: refused before np.load allocates
    hdr = io.BytesIO()
    np.lib.format.write_array_header_1_0(hdr, {"descr": "<f8", "fortran_order": False, "shape": (2**40, 468, 3)})
    with zipfile.ZipFile(tmp_path / "big.npz", "w") as zf:
        zf.writestr("points.npy", hdr.getvalue() + b"\x00" * 64)
    with pytest.raises(SourceError, match=r"big.npz: member 'points' claims shape \(1099511627776, 468, 3\)"):
        open_source(tmp_path / "big.npz")
    np.savez(tmp_path / "ts.npz", points=np.zeros((3, 4, 3)), timestamps=np.zeros((3, 2)))
    with pytest.raises(SourceError, match=r"ts.npz: 'timestamps' must be \(3,\), one per frame, got \(3, 2\)"):
        open_source(tmp_path / "ts.npz")
    np.savez(tmp_path / "obj.npz", points=np.array([None, 1], dtype=object))
    with pytest.raises(SourceError, match="obj.npz: member 'points' holds Python objects"):
        open_source(tmp_path / "obj.npz")
    np.savez(tmp_path / "inf.npz", points=np.zeros((2, 4, 3)), timestamps=np.array([0.0, np.inf]))
    assert [f.timestamp for f in open_source(tmp_path / "inf.npz")] == [0.0, 1 / 30.0]  # not finite: index / fps
