"""The paper's evaluation protocol: stratified k-fold split and the order of learning.

Shared by the offline experiment (``cil experiment``) and the live teacher, so that both feed
the memory the same demonstrations in the same order and their results can be compared
exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FoldPlan:
    train_order: list[int]  # dataset indices, in the order they are learned
    test: list[int]  # held-out dataset indices, sorted


def stratified_folds(actions: tuple[str, ...], folds: int, seed: int) -> list[np.ndarray]:
    """Test indices of each fold: every action's demonstrations shuffled, then dealt round-robin."""
    if folds < 2:
        raise ValueError(f"folds must be >= 2, got {folds}")
    rng = np.random.default_rng([seed, folds])
    dealt: list[list[int]] = [[] for _ in range(folds)]
    position = 0
    for action in sorted(set(actions)):
        indices = [i for i, a in enumerate(actions) if a == action]
        for i in rng.permutation(indices):
            dealt[position % folds].append(int(i))
            position += 1
    if any(not fold for fold in dealt):
        raise ValueError(f"{len(actions)} demonstrations cannot fill {folds} folds")
    return [np.array(sorted(fold)) for fold in dealt]


def fold_plan(actions: tuple[str, ...], folds: int, seed: int) -> list[FoldPlan]:
    """Per fold: the training indices in their seeded shuffled learning order, and the test set.

    ``folds == 1`` means no held-out set: every demonstration is learned.
    """
    if folds == 1:
        return [FoldPlan([int(i) for i in np.random.default_rng([seed, 0]).permutation(len(actions))], [])]
    plans = []
    for k, test_idx in enumerate(stratified_folds(actions, folds, seed)):
        train_idx = np.setdiff1d(np.arange(len(actions)), test_idx)
        order = np.random.default_rng([seed, k]).permutation(train_idx)
        plans.append(FoldPlan([int(i) for i in order], [int(i) for i in test_idx]))
    return plans
