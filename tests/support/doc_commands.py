"""The shell commands a user is told to run: every ```sh block of README.md and docs/*.md.

A test runs each of them (``tests/test_docs_commands.py``) with small parameters, so the docs
cannot rot. Plain ``` blocks (diagrams, output, benchmarks that take minutes) are not run.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
FENCE = re.compile(r"^```(\S*)\s*$")


@dataclass(frozen=True)
class DocCommand:
    """One command line of a runnable block: where it is, and its ``&&``-separated steps."""

    source: str  # file:line
    line: str
    steps: tuple[tuple[str, ...], ...]

    def __str__(self) -> str:
        return f"{self.source}: {self.line}"


def runnable_blocks(text: str) -> list[list[tuple[int, str]]]:
    """Per ```sh block, its (line number, command) lines, backslash continuations joined."""
    blocks: list[list[tuple[int, str]]] = []
    language, pending, start = None, "", 0
    for number, line in enumerate(text.splitlines(), 1):
        fence = FENCE.match(line)
        if fence:
            language = None if language is not None else fence.group(1)
            if language == "sh":
                blocks.append([])
            continue
        if language != "sh" or (not line.strip() and not pending):
            continue
        if not pending:
            start = number
        stripped = line.rstrip()
        if stripped.endswith("\\"):
            pending += stripped[:-1] + " "
            continue
        blocks[-1].append((start, pending + stripped))
        pending = ""
    return [b for b in blocks if b]


def split_steps(line: str) -> tuple[tuple[str, ...], ...]:
    words = shlex.split(line, comments=True)
    steps, current = [], []
    for word in words:
        if word == "&&":
            steps.append(tuple(current))
            current = []
        else:
            current.append(word)
    steps.append(tuple(current))
    return tuple(s for s in steps if s)


def doc_blocks(files: list[Path] | None = None) -> list[tuple[str, list[DocCommand]]]:
    """Per ```sh block (named file:line of its first command), its commands in order: what a
    reader pastes into one shell, in one folder."""
    files = files or [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
    out = []
    for path in files:
        for block in runnable_blocks(path.read_text(encoding="utf-8")):
            name = path.relative_to(REPO)
            commands = [DocCommand(f"{name}:{n}", line.strip(), split_steps(line)) for n, line in block]
            out.append((commands[0].source, commands))
    return out
