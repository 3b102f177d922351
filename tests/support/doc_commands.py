"""What a page tells its reader to do: the shell commands (every ```sh block of README.md and
docs/*.md) and the files it says to save, in the page's order.

A test runs each page as a reader would (``tests/test_docs_commands.py``), with small parameters,
so the docs cannot rot. A file to save is a fenced block whose preceding line ends with the path
in backquotes and a colon (``in that folder, as `tls.toml`:``), relative to the folder the page's
commands are in at that point. Other blocks (diagrams, output, code excerpts) are not run.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
FENCE = re.compile(r"^```(\S*)\s*$")
#: the line before a file's block: "... as `path/with.suffix`:"
SAVE_AS = re.compile(r"\bas `([\w.-]+(?:/[\w.-]+)*\.\w+)`:$")


@dataclass(frozen=True)
class DocCommand:
    """One command line of a ```sh block: where it is, and its ``&&``-separated steps."""

    source: str  # file:line
    line: str
    steps: tuple[tuple[str, ...], ...]

    def __str__(self) -> str:
        return f"{self.source}: {self.line}"


@dataclass(frozen=True)
class DocFile:
    """A block the page tells its reader to save as ``path``."""

    source: str  # file:line of its first line
    path: str
    text: str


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


def page_events(path: Path) -> list[DocCommand | DocFile]:
    """The commands and files of one page, in order; backslash continuations joined."""
    name = path.relative_to(REPO)
    events: list[DocCommand | DocFile] = []
    language = None
    pending, start, body, save_as, previous = "", 0, [], None, ""
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        fence = FENCE.match(line)
        if line.startswith("```") and not fence:
            raise ValueError(f"{name}:{number}: text after a code fence (the block would run on, unseen)")
        if fence and language is None:
            language, start, body = fence.group(1), number + 1, []
            match = SAVE_AS.search(previous)
            save_as = match.group(1) if match and language != "sh" else None
            continue
        if fence:
            if save_as is not None:
                events.append(DocFile(f"{name}:{start}", save_as, "".join(body)))
            language = None
            continue
        if language is None:
            previous = line.strip() or previous
            continue
        body.append(line + "\n")
        if language != "sh" or (not line.strip() and not pending):
            continue
        if not pending:
            start = number
        stripped = line.rstrip()
        if stripped.endswith("\\"):
            pending += stripped[:-1] + " "
            continue
        command = (pending + stripped).strip()
        pending = ""
        if split_steps(command):  # not a comment alone
            events.append(DocCommand(f"{name}:{start}", command, split_steps(command)))
    if language is not None:
        raise ValueError(f"{name}: the block of line {start - 1} is never closed")
    return events


def doc_pages(files: list[Path] | None = None) -> dict[str, list[DocCommand | DocFile]]:
    """Per page (README.md, docs/*.md) with at least one command, what it tells its reader to do."""
    files = files or [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
    pages = {str(path.relative_to(REPO)): page_events(path) for path in files}
    return {name: events for name, events in pages.items() if any(isinstance(e, DocCommand) for e in events)}
