import os

import pytest

from o3dface import safeio


class MyError(ValueError):
    pass


@pytest.mark.parametrize("text, message", [
    ('{"a": NaN}', "NaN is not allowed"),
    ('[Infinity]', "Infinity is not allowed"),
    ('{"width": 1e400}', "the number 1e400 overflows to infinity"),
    ('[9223372036854775808]', r"the integer 9223372036854775808 is out of range \(\|n\| <= 2\^63 - 1\)"),
    ('[' * 65 + ']' * 65, "JSON nested deeper than 64 levels"),
    ('{"a": [1, 2', r"not valid JSON \(line 1, column 12: Expecting .,. delimiter"),
    (b'{"a": "\xff"}', r"not UTF-8 text \(byte 7\)"),
])
def test_bounded_json_refuses_with_one_message_naming_the_file(tmp_path, text, message):
    p = tmp_path / "doc.json"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(MyError, match=f"^{p}: {message}"):
        safeio.load_json(p, MyError)


def test_bounded_json_reads_what_json_reads(tmp_path):
    p = tmp_path / "doc.json"
    p.write_text('\ufeff{"a": [1, -9223372036854775807, 2.5e300, "[[[[", {"b": null}]}')
    assert safeio.load_json(p) == {"a": [1, -9223372036854775807, 2.5e300, "[[[[", {"b": None}]}
    p.write_text('[' * 64 + ']' * 64)
    assert safeio.load_json(p) is not None
    p.write_text('["' + '[' * 1000 + '"]')        # brackets inside a string are not nesting
    assert safeio.load_json(p) == ['[' * 1000]


def test_only_regular_files_are_read_and_sizes_are_bounded(tmp_path):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    with pytest.raises(MyError, match=f"^{fifo}: is a named pipe, not a regular file$"):
        safeio.load_json(fifo, MyError)            # would block forever if opened
    with pytest.raises(MyError, match="is a folder, not a regular file"):
        safeio.load_json(tmp_path, MyError)
    with pytest.raises(MyError, match="is a character device, not a regular file"):
        safeio.read_regular("/dev/zero", 100, MyError)
    with pytest.raises(MyError, match="no such file"):
        safeio.load_json(tmp_path / "none.json", MyError)
    big = tmp_path / "big.json"
    big.write_text("[" + "0," * 600 + "0]")
    with pytest.raises(MyError, match=r"big.json: 1203 bytes, over the 1000 bytes limit for a manifest"):
        safeio.load_json(big, MyError, max_bytes=1000, what="manifest")


from hypothesis import given, strategies as st  # noqa: E402

from fuzzing import FUZZ, HOSTILE_TOKENS, json_values, only  # noqa: E402


@FUZZ
@given(parts=st.lists(st.sampled_from(HOSTILE_TOKENS + [b"[", b"]", b"{", b"}", b",", b":", b'"a"', b"1"]), max_size=40),
       value=json_values)
def test_bounded_json_raises_only_its_error(parts, value):
    import json

    only(MyError, lambda: safeio.loads_json(b"".join(parts), "f.json", MyError))
    text = json.dumps(value)                       # NaN / Infinity / 2^70 included
    if only(MyError, lambda: safeio.loads_json(text, "f.json", MyError)):
        assert "NaN" not in text and "Infinity" not in text
