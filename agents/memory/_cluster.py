"""Consolidation's clustering: eq. 10's cut-off, complete-link clusters and the size rule.

Complete linkage merges two groups only if their farthest pair is close, so cutting the
tree at D_cutoff yields clusters whose every pair of HMMs is within D_cutoff of each other
("falling behind the maximum distance measure"). scipy does the agglomeration.
"""

from __future__ import annotations

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import squareform


def cutoff(distances: np.ndarray, k_cutoff: float) -> float:
    """Eq. 10: mu_D - K_cutoff * sigma_D over all distinct pairs of the symmetric matrix."""
    pairs = distances[np.triu_indices(len(distances), k=1)]
    if pairs.size == 0:
        raise ValueError("cutoff needs at least two models")
    return float(pairs.mean() - k_cutoff * pairs.std())


def complete_link_clusters(distances: np.ndarray, max_distance: float) -> list[tuple[int, ...]]:
    """Groups of indices whose pairwise distances are all <= max_distance, ordered by first index."""
    n = len(distances)
    if n == 1:
        return [(0,)]
    tree = linkage(squareform(distances, checks=False), method="complete")
    labels = fcluster(tree, t=max_distance, criterion="distance")
    groups: dict[int, list[int]] = {}
    for index, label in enumerate(labels):
        groups.setdefault(int(label), []).append(index)
    return sorted((tuple(g) for g in groups.values()), key=lambda g: g[0])


def qualifies(n_prototypes: int, n_exemplars: int, with_prototype: int, alone: int) -> bool:
    """The minimum-elements rule: (>= 1 prototype and >= with_prototype exemplars) or >= alone exemplars."""
    return (n_prototypes >= 1 and n_exemplars >= with_prototype) or n_exemplars >= alone
