"""Dynamic time warping: how alike two joint trajectories are, whatever their tempo.

Used to check that the teacher's demonstrations are recognisable (a nearest-neighbour vote over
DTW distances must name the action) and to compare a regenerated motion with its demonstrations.
Pure numpy: each row of the cost table is computed at once, for many references together.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np


#: Query frames whose costs are computed in one matrix product (bounds the (chunk, N, L) table).
COST_CHUNK = 64


def _frame_costs(query: np.ndarray, refs: np.ndarray) -> Iterator[np.ndarray]:
    """Euclidean distance of each query frame (D,) to every frame of padded refs (N, L, D), frame by frame.

    |q - r|^2 = |q|^2 + |r|^2 - 2 q.r for a chunk of frames at once: one matrix product instead of
    an (N, L, D) difference per frame.
    """
    flat = refs.reshape(-1, refs.shape[-1])
    ref_sq = np.einsum("ij,ij->i", flat, flat)
    for start in range(0, len(query), COST_CHUNK):
        chunk = query[start : start + COST_CHUNK]
        sq = np.einsum("ij,ij->i", chunk, chunk)[:, None] + ref_sq[None, :] - 2.0 * chunk @ flat.T
        yield from np.sqrt(np.maximum(sq, 0.0)).reshape(len(chunk), *refs.shape[:2])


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
    costs = _frame_costs(query, refs)
    row = np.cumsum(next(costs), axis=1)
    inf_column = np.full((len(references), 1), np.inf)
    for cost in costs:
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
