"""Eigenfaces' face space and nearest-neighbour rule, on small synthetic and rendered sets."""

from __future__ import annotations

import numpy as np
import pytest

from cil.signals.confidence import margin_confidence
from cil.agents.perception.eigenfaces import RULES, EigenfaceClassifier
from cil.agents.perception.expression import build_gallery
from cil.behaviours.lesson import default_lesson

FACES = default_lesson().faces


def two_blobs(rng: np.random.Generator, n: int = 20) -> tuple[list[np.ndarray], list[str]]:
    """Two classes of 8x8 'faces': a bright left half or a bright right half, plus noise."""
    left, right = np.zeros((8, 8)), np.zeros((8, 8))
    left[:, :4], right[:, 4:] = 1.0, 1.0
    crops = [base + rng.normal(0, 0.2, base.shape) for base in (left, right) for _ in range(n)]
    return crops, ["left"] * n + ["right"] * n


@pytest.mark.parametrize("rule", sorted(RULES))
def test_separable_classes_are_told_apart(rule: str) -> None:
    crops, labels = two_blobs(np.random.default_rng(0))
    model = EigenfaceClassifier(rule).train(crops, labels, n_components=5)
    test, truth = two_blobs(np.random.default_rng(1), n=10)
    predictions = [model.predict(c) for c in test]
    assert [p for p, _ in predictions] == truth
    assert all(0.0 < conf <= 1.0 for _, conf in predictions)


def test_a_gallery_face_is_matched_with_full_confidence() -> None:
    crops, labels = two_blobs(np.random.default_rng(0))
    model = EigenfaceClassifier().train(crops, labels, n_components=10)
    label, confidence = model.predict(crops[3])
    assert label == labels[3] and confidence == pytest.approx(1.0)


def test_components_are_orthonormal_and_ordered_by_variance() -> None:
    crops, labels = two_blobs(np.random.default_rng(0))
    model = EigenfaceClassifier().train(crops, labels, n_components=6)
    assert np.allclose(model.components_ @ model.components_.T, np.eye(6))
    spread = model.project(np.stack([c.ravel() for c in crops])).var(axis=0)
    assert np.all(np.diff(spread) <= 1e-12)


def test_margin_confidence_bounds() -> None:
    assert margin_confidence(1.0, 1.0) == 0.0
    assert margin_confidence(0.0, 2.0) == 1.0
    assert margin_confidence(1.0, 3.0) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="best <= runner_up"):
        margin_confidence(2.0, 1.0)


def test_training_errors_name_the_problem() -> None:
    crops, labels = two_blobs(np.random.default_rng(0), n=3)
    with pytest.raises(ValueError, match="Unknown rule 'knn'"):
        EigenfaceClassifier("knn")
    with pytest.raises(ValueError, match="6 crops but 5 labels"):
        EigenfaceClassifier().train(crops, labels[:-1], 2)
    with pytest.raises(ValueError, match="at least 2 classes"):
        EigenfaceClassifier().train(crops, ["left"] * 6, 2)
    with pytest.raises(ValueError, match=r"n_components must be in \[1, 5\]"):
        EigenfaceClassifier().train(crops, labels, 6)
    with pytest.raises(RuntimeError, match="call train"):
        EigenfaceClassifier().predict(crops[0])


def test_gallery_is_deterministic_balanced_and_seed_dependent() -> None:
    crops_a, labels_a = build_gallery(FACES, seed=3, per_expression=2)
    crops_b, labels_b = build_gallery(FACES, seed=3, per_expression=2)
    crops_c, _ = build_gallery(FACES, seed=4, per_expression=2)
    assert labels_a == labels_b and sorted(set(labels_a)) == sorted(set(labels_a))
    assert all(labels_a.count(e) == 2 for e in set(labels_a)) and len(set(labels_a)) == 5
    assert all(np.array_equal(a, b) for a, b in zip(crops_a, crops_b))
    assert not np.array_equal(crops_a[0], crops_c[0])
