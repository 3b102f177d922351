"""Checks that ids carry no label (issue 14): shared by the schedule test and the live run."""

from __future__ import annotations

import os
import re
from collections import defaultdict


def label_words(*labels: str | int) -> tuple[set[str], set[int]]:
    """The words and numbers a label could leak through: names and their parts, indices."""
    words, numbers = set(), set()
    for label in labels:
        if isinstance(label, int):
            numbers.add(label)
        else:
            words.add(label.lower())
            words.update(part for part in re.split(r"[^a-z0-9]+", label.lower()) if len(part) >= 3)
    return words, numbers


def assert_opaque(ids: list[str], labels: list[tuple[str | int, ...]], prefix: str = "") -> None:
    """No id shares a prefix, suffix, word or number with its labels (first label: the group
    whose ids must share no prefix or suffix either, e.g. the action), and ids are distinct."""
    assert len(set(ids)) == len(ids), "ids repeat"
    groups = defaultdict(list)
    for ident, label in zip(ids, labels, strict=True):
        assert ident.startswith(prefix), ident
        token = ident[len(prefix):].lower()
        words, numbers = label_words(*label)
        leaked = [w for w in words if w in token]  # as prefix, suffix or anywhere
        assert not leaked, f"id {ident!r} carries {leaked} of its labels {label}"
        shared = [n for n in map(int, re.findall(r"\d+", token)) if n in numbers]
        assert not shared, f"id {ident!r} carries the number(s) {shared} of its labels {label}"
        groups[label[0]].append(token)
    for group, tokens in groups.items():
        if len(tokens) > 1:
            assert os.path.commonprefix(tokens) == "", f"ids of {group!r} share the prefix of {tokens}"
            assert os.path.commonprefix([t[::-1] for t in tokens]) == "", f"ids of {group!r} share a suffix"
