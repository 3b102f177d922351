"""Small CSV tables a user writes by hand (labels, time ranges, demonstrations): each row with its
line number and each cell checked, so an error can send the user to the line."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from cil.datasets.errors import dataset_error, unreadable


@dataclass(frozen=True)
class Table:
    """A CSV file read whole: its header and its rows (blank lines skipped), each with its line."""

    path: Path
    header_line: int
    header: tuple[str, ...]
    rows: tuple[tuple[int, tuple[str, ...]], ...]

    def column(self, name: str) -> int | None:
        """The index of column ``name``, None when the header has none."""
        return self.header.index(name) if name in self.header else None

    def cell(self, row: tuple[str, ...], name: str) -> str:
        """``row``'s cell in column ``name``; empty when the header has no such (optional) column."""
        at = self.column(name)
        return "" if at is None else row[at]


def read_table(path: Path, required: Sequence[str] = (), optional: Sequence[str] | None = None) -> Table:
    """Read ``path``: a header row naming ``required`` columns (and, when ``optional`` is given, no
    columns beyond those two lists), then rows of as many cells as the header (optional ones at the
    end may be left off)."""
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            lines = [(reader.line_num, row) for row in reader]
    except OSError as exc:
        raise unreadable(path, exc) from exc
    except (UnicodeDecodeError, csv.Error) as exc:
        raise dataset_error(path, None, f"not a CSV text file ({exc})", "save it as UTF-8 CSV") from exc
    lines = [(n, tuple(cell.strip() for cell in row)) for n, row in lines if any(cell.strip() for cell in row)]
    if not lines:
        raise dataset_error(path, 1, "empty file, no header row",
                            f"start it with a header row ({','.join(required) or 'column names'})")
    (header_line, header), rows = lines[0], lines[1:]
    missing = [c for c in required if c not in header]
    if missing:
        raise dataset_error(path, header_line, f"header {','.join(header)} lacks column(s) {missing}",
                            f"name the columns {','.join(required)} in the first row")
    if optional is not None:
        unknown = [c for c in header if c not in (*required, *optional)]
        if unknown:
            raise dataset_error(path, header_line, f"unknown column(s) {unknown}",
                                f"use only {', '.join((*required, *optional))}")
    duplicated = sorted({c for c in header if header.count(c) > 1})
    if duplicated or "" in header:
        raise dataset_error(path, header_line, f"header names columns {duplicated or ['(empty)']} twice or not at all",
                            "give every column one name of its own")
    padded = []
    for line, row in rows:
        if len(row) < len(header) and set(header[len(row):]) <= set(optional or ()):
            row = row + ("",) * (len(header) - len(row))  # optional cells left off the end: empty
        if len(row) != len(header):
            raise dataset_error(path, line, f"{len(row)} cells, the header has {len(header)}",
                                "give every row one cell per column")
        padded.append((line, row))
    return Table(path, header_line, header, tuple(padded))


def number(path: Path, line: int | str, column: str, text: str) -> float:
    """The finite float a cell holds (any text Python's ``float`` reads, so ``repr`` round-trips)."""
    try:
        value = float(text)
    except ValueError:
        raise dataset_error(path, line, f"column {column}: {text!r} is not a number",
                            "write a decimal number such as 0.25") from None
    if not math.isfinite(value):
        raise dataset_error(path, line, f"column {column}: {text} is not finite (NaN and inf are not allowed)",
                            "fill in the value, or cut the demonstration where the values are missing")
    return value
