"""The commands in README.md and docs/*.md stay true: every fence whose info string is
`sh runnable` is run (the convention is in docs/architecture.md, "Runnable commands in the
docs"), and every relative link names a file, and a heading, that exists."""
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MARKER = "sh runnable"
LINKED = ("tests", "scripts", "data_schema", "docs", "o3dface")


def runnable_blocks(text):
    """[(first line number, [command, ...])] of the fences whose info string is MARKER.
    Only fences at the start of a line count (an indented example of a fence is text)."""
    blocks, lines, i = [], text.split("\n"), 0
    while i < len(lines):
        if lines[i].rstrip() == "```" + MARKER:
            start, body = i + 1, []
            i += 1
            while i < len(lines) and lines[i].rstrip() != "```":
                body.append(lines[i])
                i += 1
            if i == len(lines):
                raise ValueError(f"line {start}: runnable fence is never closed")
            blocks.append((start + 1, join_commands(body)))
        i += 1
    return blocks


def join_commands(body):
    """Commands from a fence's lines: `\\` at a line's end continues it, `#` lines are comments."""
    commands, current = [], ""
    for line in body:
        stripped = line.strip()
        if not current and (not stripped or stripped.startswith("#")):
            continue
        if stripped.endswith("\\"):
            current += stripped[:-1].rstrip() + " "
            continue
        commands.append(current + stripped)
        current = ""
    if current:
        commands.append(current.strip())
    return commands


def to_argv(command):
    """The checkout's own interpreter for `o3dface ...` and `python ...`."""
    argv = shlex.split(command)
    if argv[0] == "o3dface":
        return [sys.executable, "-m", "o3dface", *argv[1:]]
    if argv[0] in ("python", "python3"):
        return [sys.executable, *argv[1:]]
    return argv


def collected():
    cases = []
    for doc in DOCS:
        for line, commands in runnable_blocks(doc.read_text(encoding="utf-8")):
            cases.append(pytest.param(doc, line, commands, id=f"{doc.relative_to(ROOT)}:{line}"))
    return cases


def test_the_extractor_reads_the_convention():
    text = ("x\n```sh runnable\n# a comment\no3dface fit \\\n  --help\n\npython -V\n```\n"
            "    ```sh runnable\n    o3dface app\n    ```\n```sh\no3dface app\n```\n")
    assert runnable_blocks(text) == [(3, ["o3dface fit --help", "python -V"])]
    assert to_argv("o3dface fit --help") == [sys.executable, "-m", "o3dface", "fit", "--help"]
    with pytest.raises(ValueError, match="line 1: runnable fence is never closed"):
        runnable_blocks("```sh runnable\no3dface --help\n")


def test_there_are_runnable_commands_in_the_readme_and_the_docs():
    where = {doc.name for doc in DOCS if runnable_blocks(doc.read_text(encoding="utf-8"))}
    assert "README.md" in where and len(where) >= 2, where


@pytest.mark.parametrize("doc,line,commands", collected())
def test_runnable_commands_exit_0(doc, line, commands, tmp_path):
    for name in LINKED:
        (tmp_path / name).symlink_to(ROOT / name, target_is_directory=True)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]), MPLBACKEND="Agg")
    for command in commands:
        done = subprocess.run(to_argv(command), cwd=tmp_path, env=env, capture_output=True,
                              text=True, timeout=300)
        tail = (done.stdout + done.stderr)[-2000:]
        assert done.returncode == 0, f"{doc.name}:{line}: `{command}` exited {done.returncode}:\n{tail}"


def anchor(heading):
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def anchors(path):
    text = re.sub(r"^```.*?^```", "", path.read_text(encoding="utf-8"), flags=re.M | re.S)
    return {anchor(m.group(1)) for m in re.finditer(r"^#+ (.+)$", text, flags=re.M)}


def test_anchor_matches_github():
    assert anchor("The app — `o3dface bench app`") == "the-app--o3dface-bench-app"
    assert anchor("Automatic correspondences: `o3dface fit`") == "automatic-correspondences-o3dface-fit"


@pytest.mark.parametrize("doc", DOCS, ids=lambda d: str(d.relative_to(ROOT)))
def test_relative_links_resolve(doc):
    text = re.sub(r"`[^`]*`", "", doc.read_text(encoding="utf-8"))   # code spans are not links
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target):
            continue
        file, _, fragment = target.partition("#")
        path = (doc.parent / file) if file else doc
        if not path.exists():
            broken.append(f"{target}: no such file")
        elif fragment and path.suffix == ".md" and fragment not in anchors(path):
            broken.append(f"{target}: no heading gives #{fragment}")
    assert not broken, f"{doc.name}: " + "; ".join(broken)


def test_readme_is_a_front_door():
    """At most 250 lines; its Quick start holds the two commands (install + open the app on the
    sample, then the tests), and it links every doc in docs/ written for users."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 250
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = [line.strip() for line in quick.splitlines() if line.startswith("    ")]
    assert len(commands) == 2, commands
    assert commands[0].startswith("apt-get update && ") and commands[0].endswith(' pip install -e ".[test]" && o3dface app')
    assert commands[1] == "python -m pytest -q"
    for doc in ("guide", "formats", "methods", "benchmarks", "reliability", "architecture"):
        assert f"](docs/{doc}.md)" in text, doc
