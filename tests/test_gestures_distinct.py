"""The recorded actions are recognisable: DTW nearest neighbour names them; variants differ."""

from __future__ import annotations

import numpy as np
import pytest

from cil.signals.dtw import dtw_distance, dtw_distances, leave_one_out_nearest
from cil.behaviours.gestures import draw_variation
from cil.behaviours.lesson import default_lesson
from cil.sim.nao import NaoSim
from cil.sim.recording import demo_rng, record_demonstration

VARIANTS = 5


def _naive_dtw(a: np.ndarray, b: np.ndarray) -> float:
    table = np.full((len(a) + 1, len(b) + 1), np.inf)
    table[0, 0] = 0.0
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            cost = np.linalg.norm(a[i - 1] - b[j - 1])
            table[i, j] = cost + min(table[i - 1, j - 1], table[i - 1, j], table[i, j - 1])
    return table[-1, -1] / (len(a) + len(b))


def test_dtw_matches_the_textbook_recursion() -> None:
    rng = np.random.default_rng(0)
    for _ in range(10):
        a, b = rng.normal(size=(rng.integers(1, 15), 3)), rng.normal(size=(rng.integers(1, 15), 3))
        assert dtw_distance(a, b) == pytest.approx(_naive_dtw(a, b))
    refs = [rng.normal(size=(n, 2)) for n in (3, 9, 5)]
    query = rng.normal(size=(7, 2))
    assert dtw_distances(query, refs) == pytest.approx([_naive_dtw(query, r) for r in refs])


@pytest.fixture(scope="module")
def demos() -> tuple[list[np.ndarray], list[str]]:
    sequences, labels = [], []
    with NaoSim() as sim:
        for action, gesture in default_lesson().gestures_by_action.items():
            for k in range(VARIANTS):
                sequences.append(record_demonstration(sim, gesture, draw_variation(gesture, demo_rng(11, action, k))))
                labels.append(action)
    return sequences, labels


def test_dtw_nearest_neighbour_names_the_action(demos: tuple[list[np.ndarray], list[str]]) -> None:
    sequences, labels = demos
    predicted = leave_one_out_nearest(sequences, labels)
    accuracy = np.mean([p == t for p, t in zip(predicted, labels)])
    assert accuracy >= 0.95, [(t, p) for p, t in zip(predicted, labels) if p != t]


def test_variants_of_one_action_differ(demos: tuple[list[np.ndarray], list[str]]) -> None:
    sequences, _ = demos
    for start in range(0, len(sequences), VARIANTS):
        group = sequences[start : start + VARIANTS]
        for i, query in enumerate(group):
            others = [g for j, g in enumerate(group) if j != i]
            assert dtw_distances(query, others).min() > 0.01
