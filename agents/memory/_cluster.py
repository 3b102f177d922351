"""Consolidation's clustering: eq. 10's cut-off, complete-link clusters and the size rule.

Complete linkage merges two groups only if their farthest pair is close, so cutting the
tree at D_cutoff yields clusters whose every pair of HMMs is within D_cutoff of each other
("falling behind the maximum distance measure"). A concept holds tens of models, so the
agglomeration is the plain one, closest pair first, in numpy: it gives scipy's
``fcluster(linkage(..., "complete"), t, "distance")`` clusters (without scipy.cluster's 0.7 s of
imports), which could differ only where two merges tie exactly.
"""

from __future__ import annotations

import numpy as np


def cutoff(distances: np.ndarray, k_cutoff: float) -> float:
    """Eq. 10: mu_D - K_cutoff * sigma_D over all distinct pairs of the symmetric matrix."""
    pairs = distances[np.triu_indices(len(distances), k=1)]
    if pairs.size == 0:
        raise ValueError("cutoff needs at least two models")
    return float(pairs.mean() - k_cutoff * pairs.std())


def complete_link_clusters(distances: np.ndarray, max_distance: float) -> list[tuple[int, ...]]:
    """Groups of indices whose pairwise distances are all <= max_distance, ordered by first index."""
    upper = np.triu(np.asarray(distances, dtype=float), k=1)  # as scipy's squareform: the upper triangle
    if not np.isfinite(upper).all():  # as scipy's linkage: no cut-off tells where an inf or NaN belongs
        raise ValueError("complete_link_clusters needs finite distances")
    between = upper + upper.T  # complete-link distance between the groups, by group
    np.fill_diagonal(between, np.inf)
    groups = [[i] for i in range(len(distances))]
    while len(groups) > 1:
        a, b = sorted(divmod(int(np.argmin(between)), len(groups)))
        if not between[a, b] <= max_distance:
            break
        merged = np.maximum(between[a], between[b])
        between[a], between[:, a] = merged, merged
        between[a, a] = np.inf
        between = np.delete(np.delete(between, b, axis=0), b, axis=1)
        groups[a] += groups.pop(b)
    return sorted(tuple(sorted(group)) for group in groups)


def qualifies(n_prototypes: int, n_exemplars: int, with_prototype: int, alone: int) -> bool:
    """The minimum-elements rule: (>= 1 prototype and >= with_prototype exemplars) or >= alone exemplars."""
    return (n_prototypes >= 1 and n_exemplars >= with_prototype) or n_exemplars >= alone
