"""Dynamic time warping: how alike two joint trajectories are, whatever their tempo.

Used to check that the teacher's demonstrations are recognisable (a nearest-neighbour vote over
DTW distances must name the action) and to compare a regenerated motion with its demonstrations.
Pure numpy: each row of the cost table is computed at once, for many references together.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _frame_costs(query_row: np.ndarray, refs: np.ndarray) -> np.ndarray:
    """Euclidean distance of one query frame (D,) to every frame of padded refs (N, L, D)."""
    return np.linalg.norm(refs - query_row, axis=-1)


def dtw_distances(query: np.ndarray, references: Sequence[np.ndarray]) -> np.ndarray:
    """DTW distance of query (T, D) to each reference (T_i, D), divided by T + T_i.

    Row i of the table is D[i, j] = c[i, j] + min(D[i-1, j-1], D[i-1, j], D[i, j-1]). The
    in-row term unrolls to a running minimum: with S the row's cumulative cost and
    m[j] = c[i, j] + min(D[i-1, j-1], D[i-1, j]), D[i, j] = S[j] + min_{k<=j}(m[k] - S[k]).
    References are padded to one length; padding lies after each reference's end cell, so it
    never reaches the cell that is read.
    """
    query = np.asarray(query, dtype=float)
    lengths = np.array([len(r) for r in references])
    if query.ndim != 2 or len(query) == 0 or lengths.min(initial=1) == 0:
        raise ValueError("dtw_distances: sequences must be non-empty (T, D) arrays")
    width = int(lengths.max())
    refs = np.zeros((len(references), width, query.shape[1]))
    for i, r in enumerate(references):
        refs[i, : len(r)] = r
    cost = _frame_costs(query[0], refs)
    row = np.cumsum(cost, axis=1)
    inf_column = np.full((len(references), 1), np.inf)
    for frame in query[1:]:
        cost = _frame_costs(frame, refs)
        diagonal = np.concatenate([inf_column, row[:, :-1]], axis=1)
        m = cost + np.minimum(diagonal, row)
        running = np.cumsum(cost, axis=1)
        row = running + np.minimum.accumulate(m - running, axis=1)
    end = row[np.arange(len(references)), lengths - 1]
    return end / (len(query) + lengths)


def dtw_distance(a: np.ndarray, b: np.ndarray) -> float:
    """DTW distance between two (T, D) sequences, divided by the sum of their lengths."""
    return float(dtw_distances(a, [b])[0])


def leave_one_out_nearest(sequences: Sequence[np.ndarray], labels: Sequence[str]) -> list[str]:
    """For each sequence, the label of its DTW-nearest other sequence."""
    if len(sequences) != len(labels) or len(sequences) < 2:
        raise ValueError("leave_one_out_nearest: need >= 2 sequences, one label each")
    predicted = []
    for i, query in enumerate(sequences):
        distances = dtw_distances(query, sequences)
        distances[i] = np.inf
        predicted.append(labels[int(np.argmin(distances))])
    return predicted
