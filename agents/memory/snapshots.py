"""Crash-safe snapshots of the memory agent: the memory and its bookkeeping, switched atomically.

A snapshot is a generation folder ``gen-<n>/`` holding ``memory.npz`` (``ConceptMemory.save``:
JSON + arrays, never pickle) and ``state.json`` (the agent's counters and how many bytes of its
append-only ledger of processed demonstrations the snapshot covers, ``agents/memory/ledger.py``;
so its size does not grow with the number of demonstrations learned). A generation is written under a temporary name, renamed when complete, and only
then named in ``CURRENT`` (replaced atomically). A crash at any moment leaves the previous
generation current; older generations beyond ``keep`` are removed.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from cil.agents.memory.memory import ConceptMemory

CURRENT = "CURRENT"


class SnapshotStore:
    def __init__(self, folder: Path, keep: int = 2) -> None:
        self.folder = Path(folder)
        self.keep = keep

    def exists(self) -> bool:
        return (self.folder / CURRENT).exists()

    def current(self) -> Path:
        return self.folder / (self.folder / CURRENT).read_text(encoding="utf-8").strip()

    def write(self, memory: ConceptMemory, state: dict) -> Path:
        self.folder.mkdir(parents=True, exist_ok=True)
        generations = self._generations()
        number = int(generations[-1].name.removeprefix("gen-")) + 1 if generations else 1
        final = self.folder / f"gen-{number:06d}"
        staging = self.folder / f".{final.name}.tmp"
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir()
        memory.save(staging / "memory.npz")
        (staging / "state.json").write_text(json.dumps(state), encoding="utf-8")
        os.replace(staging, final)
        pointer = self.folder / f".{CURRENT}.tmp"
        pointer.write_text(final.name, encoding="utf-8")
        os.replace(pointer, self.folder / CURRENT)
        for old in self._generations()[: -self.keep]:
            shutil.rmtree(old, ignore_errors=True)
        return final

    def read(self, generation: Path | None = None) -> tuple[ConceptMemory, dict]:
        """The current generation (or the one given); ValueError naming the file when it is damaged."""
        generation = generation or self.current()
        try:
            state = json.loads((generation / "state.json").read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ValueError(f"{generation / 'state.json'}: damaged snapshot: {exc}") from exc
        return ConceptMemory.load(generation / "memory.npz"), state

    def _generations(self) -> list[Path]:
        return sorted(p for p in self.folder.glob("gen-*") if p.is_dir())
