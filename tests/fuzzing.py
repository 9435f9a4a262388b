"""Shared pieces of the loader fuzz tests (hypothesis, bounded so the suite stays fast).

Each loader's fuzz test mutates a valid file (structured: a JSON value swapped for a hostile
one; bytes: truncated, flipped, spliced with hostile tokens) and asserts the loader either
reads it or raises its documented error type, nothing else. Cases that once broke a loader are
kept under tests/fuzz_cases/<loader>/ and replayed by `regression_cases`.
"""

import contextlib
import hashlib
import json
import os
from pathlib import Path

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

CASES = Path(__file__).parent / "fuzz_cases"

# derandomized: the same examples on every run and machine (CI never flakes); no database files.
# O3DFACE_FUZZ_EXAMPLES=N (and O3DFACE_FUZZ_SEED to vary them) runs a longer campaign by hand.
_N = int(os.environ.get("O3DFACE_FUZZ_EXAMPLES", "60"))
_SEED = os.environ.get("O3DFACE_FUZZ_SEED")
FUZZ = settings(max_examples=_N, deadline=None, derandomize=_SEED is None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

HOSTILE_TOKENS = [b"NaN", b"Infinity", b"-Infinity", b"1e400", b"-1e400", b"9223372036854775808",
                  b"-1", b"0", b"1e30", b"[" * 200, b"{" * 100, b"null", b"\"\"", b"[]", b"{}", b"\xff\xfe",
                  b"\x00", b"1.5", b"true", b"99999999999999999999999999", b"\"\\ud800\""]

scalars = (st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.sampled_from([-1, 0, 1, 2**31, 2**63])
           | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=6))
json_values = st.recursive(scalars, lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=5), c, max_size=3),
                           max_leaves=8)


def _paths(doc, prefix=()):
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:6]):          # the first few items of long lists
            yield from _paths(v, prefix + (i,))


def _replace(doc, path, value, delete=False):
    if not path:
        return value
    doc = json.loads(json.dumps(doc))
    node = doc
    for k in path[:-1]:
        node = node[k]
    if delete and isinstance(node, dict):
        node.pop(path[-1])
    else:
        node[path[-1]] = value
    return doc


@st.composite
def mutated_json(draw, doc, max_mutations=3):
    """Text of `doc` with 1..max_mutations values replaced by hostile JSON values (or keys
    deleted), serialised with NaN / Infinity allowed, optionally byte-mutated."""
    for _ in range(draw(st.integers(1, max_mutations))):
        paths = list(_paths(doc))
        path = draw(st.sampled_from(paths))
        doc = _replace(doc, path, draw(json_values), delete=draw(st.booleans()))
    text = json.dumps(doc).encode()
    return draw(mutated_bytes(text, max_edits=1)) if draw(st.booleans()) else text


@st.composite
def mutated_bytes(draw, data, max_edits=3):
    """`data` truncated, bytes flipped or removed, hostile tokens spliced in."""
    data = bytearray(data)
    for _ in range(draw(st.integers(1, max_edits))):
        kind = draw(st.sampled_from(["truncate", "flip", "insert", "delete"]))
        at = draw(st.integers(0, max(0, len(data))))
        if kind == "truncate":
            del data[at:]
        elif kind == "flip" and at < len(data):
            data[at] = draw(st.integers(0, 255))
        elif kind == "insert":
            data[at:at] = draw(st.sampled_from(HOSTILE_TOKENS) | st.binary(max_size=8))
        elif kind == "delete":
            del data[at:at + draw(st.integers(1, 16))]
    return bytes(data)


def regression_cases(loader):
    """The kept cases of one loader: files under tests/fuzz_cases/<loader>/ (sorted)."""
    d = CASES / loader
    return sorted(p for p in d.iterdir() if p.is_file()) if d.is_dir() else []


MEMORY_BUDGET = 2 * 2**30      # bytes a loader may add to the process while reading one case


@contextlib.contextmanager
def memory_budget(extra=MEMORY_BUDGET):
    """Cap the address space at its current size + `extra` (Linux), so a loader that tries a
    multi-GB allocation from a tiny file fails the test with MemoryError instead of the OOM
    killer ending the whole run."""
    try:
        import resource

        vm = int(Path("/proc/self/statm").read_text().split()[0]) * resource.getpagesize()
        old = resource.getrlimit(resource.RLIMIT_AS)
        limit = vm + extra if old[1] == resource.RLIM_INFINITY else min(vm + extra, old[1])
        resource.setrlimit(resource.RLIMIT_AS, (limit, old[1]))
    except (ImportError, OSError, ValueError):
        yield
        return
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, old)


def only(error, call, data=None, loader="case"):
    """call(); returns True when it succeeded, False when it raised exactly `error` (or a
    subclass) with a one-line message; any other exception (MemoryError included: see
    memory_budget) fails the test (and, with O3DFACE_FUZZ_DUMP=folder set, writes the input
    `data` there, to keep as a case)."""
    try:
        with memory_budget():
            call()
    except error as exc:
        msg = str(exc)
        assert msg and "\n" not in msg and "Traceback" not in msg, repr(msg)
        return False
    except BaseException:
        dump = os.environ.get("O3DFACE_FUZZ_DUMP")
        if dump and data is not None:
            Path(dump).mkdir(parents=True, exist_ok=True)
            (Path(dump) / f"{loader}-{hashlib.sha1(data).hexdigest()[:10]}").write_bytes(data)
        raise
    return True
