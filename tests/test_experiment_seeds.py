"""Tuning and reporting are kept apart: the defaults were chosen on seeds that no published figure uses."""

from __future__ import annotations

import re
from pathlib import Path

from cil.experiment.seeds import REPORTED_SEEDS, TUNING_SEEDS

REPO = Path(__file__).resolve().parents[1]
PUBLISHED = ("README.md", "docs/results.md")


def _span(seeds: tuple[int, ...]) -> str:
    assert list(seeds) == list(range(seeds[0], seeds[-1] + 1))
    return f"{seeds[0]}-{seeds[-1]}"


def test_reported_seeds_are_not_the_tuning_seeds() -> None:
    assert REPORTED_SEEDS and TUNING_SEEDS
    assert not set(REPORTED_SEEDS) & set(TUNING_SEEDS)


def test_published_results_come_from_the_reported_seeds() -> None:
    for name in PUBLISHED:
        text = (REPO / name).read_text(encoding="utf-8")
        commands = [tuple(int(s) for s in seeds.split())
                    for seeds in re.findall(r"cil experiment[^\n`]*?--seeds ((?:\d+ ?)+)", text)]
        assert REPORTED_SEEDS in commands, f"{name}: no `cil experiment ... --seeds 0 1 2 3 4` behind its figures"
        for seeds in commands:  # a reduced grid may use fewer seeds, never others
            assert set(seeds) <= set(REPORTED_SEEDS), f"{name}: --seeds {seeds}"
        assert f"seeds {_span(REPORTED_SEEDS)}" in text, name
        mentioned = {int(s) for s in re.findall(r"seeds? (\d+)", text)}
        assert not mentioned & set(TUNING_SEEDS), f"{name} reports on a tuning seed"


def test_the_tuning_seeds_are_named_where_the_defaults_are_explained() -> None:
    for name in ("docs/memory.md", "agents/memory/params.py"):
        assert f"{_span(TUNING_SEEDS)}" in (REPO / name).read_text(encoding="utf-8"), name
