"""The memory agent's ledger of processed demonstrations: append-only, cut back to what a snapshot
covers, and a snapshot whose size does not grow with the number of demonstrations learned."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cil.agents.memory.ledger import Ledger
from cil.agents.memory.memory import ConceptMemory
from cil.agents.memory.snapshots import SnapshotStore


def score(demo_id: str, value: int) -> bytes:
    return json.dumps({"demo_id": demo_id, "score": value}).encode()


def test_records_survive_a_reload_and_records_after_the_snapshot_are_cut(tmp_path: Path) -> None:
    ledger = Ledger(tmp_path / "ledger.jsonl")
    ledger.load(0)
    ledger.add_score("a", score("a", 1))
    ledger.add_mark("e1:begin")
    ledger.add_score("b", score("b", -1))
    covered = ledger.size  # a snapshot taken here
    ledger.add_score("c", score("c", 1))  # learned, but killed before the next snapshot
    ledger.close()

    restored = Ledger(tmp_path / "ledger.jsonl")
    restored.load(covered)
    assert "a" in restored and "b" in restored and "c" not in restored and len(restored) == 2
    assert restored.marks == {"e1:begin"}
    assert restored.score("b") == {"demo_id": "b", "score": -1}
    restored.add_score("c", score("c", -1))  # learned again, once: the new line is the only one
    assert restored.score("c") == {"demo_id": "c", "score": -1}
    restored.close()
    assert (tmp_path / "ledger.jsonl").read_bytes().count(b'"id":"c"') == 1


def test_starting_afresh_empties_an_old_ledger(tmp_path: Path) -> None:
    ledger = Ledger(tmp_path / "ledger.jsonl")
    ledger.load(0)
    ledger.add_score("a", score("a", 1))
    ledger.load(0)
    assert "a" not in ledger and ledger.size == 0 and (tmp_path / "ledger.jsonl").stat().st_size == 0
    ledger.close()


def test_damaged_or_short_ledger_is_refused_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "ledger.jsonl"
    path.write_bytes(b'{"id": "a", "score": {}}\nnot json\n')
    with pytest.raises(ValueError, match=r"ledger.jsonl: line 2 is damaged"):
        Ledger(path).load(path.stat().st_size)
    with pytest.raises(ValueError, match=r"ledger.jsonl: ledger holds \d+ bytes, the snapshot needs 9999"):
        Ledger(path).load(9999)


def test_snapshot_size_does_not_grow_with_the_demonstrations_recorded(tmp_path: Path) -> None:
    store = SnapshotStore(tmp_path / "memory")
    ledger = Ledger(tmp_path / "memory" / "ledger.jsonl")
    ledger.load(0)
    sizes = []
    for n in (10, 5000):
        while len(ledger) < n:
            ledger.add_score(f"d{len(ledger):06d}", score(f"d{len(ledger):06d}", 1))
        generation = store.write(ConceptMemory(), {"demonstrations": n, "ledger_bytes": ledger.size})
        sizes.append(sum(f.stat().st_size for f in generation.iterdir()))
    ledger.close()
    assert sizes[1] - sizes[0] < 16  # a few more digits, nothing per demonstration
