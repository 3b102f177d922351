"""Classical (Torgerson) multidimensional scaling of the prototypes' distances (Fig. 5).

Pseudo-distances are not Euclidean, so the double-centred matrix can have negative
eigenvalues: only positive ones give coordinates, and ``fit`` says how much of the
configuration the kept axes carry, so a plot never hides a poor embedding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MdsResult:
    coords: np.ndarray  # (N, k): the first k principal coordinates (k <= n_components)
    eigenvalues: np.ndarray  # all eigenvalues of B, descending
    fit: float  # sum of the kept eigenvalues / sum of all |eigenvalues| (1.0: exact embedding)


def classical_mds(distances: np.ndarray, n_components: int = 3) -> MdsResult:
    """Embed a symmetric (N, N) distance matrix; negative distances count as 0."""
    d = np.clip(np.asarray(distances, dtype=np.float64), 0.0, None)
    if d.ndim != 2 or d.shape[0] != d.shape[1]:
        raise ValueError(f"distances must be a square matrix, got shape {d.shape}")
    n = len(d)
    centring = np.eye(n) - np.full((n, n), 1.0 / n)
    b = -0.5 * centring @ (d**2) @ centring
    values, vectors = np.linalg.eigh((b + b.T) / 2)
    order = np.argsort(values)[::-1]
    values, vectors = values[order], vectors[:, order]
    keep = [i for i in range(min(n_components, n)) if values[i] > 0]
    coords = vectors[:, keep] * np.sqrt(values[keep])
    total = np.abs(values).sum()
    fit = float(values[keep].sum() / total) if total > 0 else 1.0
    return MdsResult(coords=coords, eigenvalues=values, fit=fit)
