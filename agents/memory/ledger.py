"""The memory agent's ledger: every demonstration and episode mark it has processed, append-only.

To stay idempotent the memory must remember, for as long as it lives, which demonstration ids
it has learned and the score each got (a demonstration sent again is answered, not learned
twice). Rewriting that list into every snapshot made a snapshot's cost grow with the robot's
age (O(n^2) bytes over a life of n demonstrations). Here each record is one JSON line appended
once; memory holds only a byte offset per id, and a repeated id is answered by reading its line.

A snapshot records the ledger's size when it was taken (:attr:`Ledger.size`). Restoring loads
that many bytes and cuts off the rest: records appended after the snapshot describe work the
restored memory has not done, so those demonstrations are learned again, exactly once.

Line format: ``{"id": <demo id>, "score": <RecognitionScore JSON>}`` or ``{"mark": "<episode>:<phase>"}``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import BinaryIO


class Ledger:
    """Append-only record of processed demonstrations (id -> score) and episode marks."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._offsets: dict[str, int] = {}  # demonstration id -> byte offset of its line
        self.marks: set[str] = set()
        self._file: BinaryIO | None = None
        self._size = 0

    @property
    def size(self) -> int:
        """Bytes written so far: what a snapshot taken now covers."""
        return self._size

    def __len__(self) -> int:
        return len(self._offsets)

    def __contains__(self, demo_id: str) -> bool:
        return demo_id in self._offsets

    def load(self, size: int = 0) -> None:
        """Take the ledger's first ``size`` bytes (0: start empty) and drop the rest."""
        self.close()
        self._offsets.clear()
        self.marks.clear()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a+b") as fh:
            fh.seek(0, os.SEEK_END)
            if fh.tell() < size:
                raise ValueError(f"{self.path}: ledger holds {fh.tell()} bytes, the snapshot needs {size}")
            fh.truncate(size)
            fh.seek(0)
            offset = 0
            for number, line in enumerate(fh, start=1):
                try:
                    record = json.loads(line)
                    if "mark" in record:
                        self.marks.add(str(record["mark"]))
                    else:
                        self._offsets[str(record["id"])] = offset
                except (ValueError, KeyError, TypeError) as exc:
                    raise ValueError(f"{self.path}: line {number} is damaged: {exc}") from exc
                offset += len(line)
        self._size = size
        self._file = open(self.path, "ab")

    def add_score(self, demo_id: str, score_json: bytes) -> None:
        """Record that ``demo_id`` was processed with this score (RecognitionScore JSON)."""
        offset = self._append(b'{"id":' + json.dumps(demo_id).encode() + b',"score":' + score_json + b"}\n")
        self._offsets[demo_id] = offset

    def add_mark(self, mark: str) -> None:
        self._append(json.dumps({"mark": mark}).encode() + b"\n")
        self.marks.add(mark)

    def score(self, demo_id: str) -> dict:
        """The recorded score of a processed demonstration (KeyError when it is not in the ledger)."""
        with open(self.path, "rb") as fh:
            fh.seek(self._offsets[demo_id])
            return json.loads(fh.readline())["score"]

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def _append(self, line: bytes) -> int:
        if self._file is None:
            raise RuntimeError(f"{self.path}: ledger not loaded")
        offset = self._size
        self._file.write(line)
        self._file.flush()  # in the OS once we return: a SIGKILL after this keeps the line
        self._size += len(line)
        return offset
