"""Baum-Welch training of one HMM on one or several member sequences (New_W and retraining).

The re-estimation is hmmlearn's (its multi-sequence formulas are those of Rabiner [13]), run by
``_baum_welch`` for diagonal models (hmmlearn's bits without hmmlearn's imports) and by
hmmlearn itself otherwise (``_hmmlearn_fit``). This module only makes it safe for any input: a
deterministic initialisation by uniform segmentation (no k-means, no random start), fewer
states when a sequence is shorter than the chain, data centred before fitting (large offsets
lose no precision), and an M-step that floors variances and keeps states no frame visited
(``_baum_welch.keep_finite``), so a fit never returns NaN.

The variance floor is one value per dimension (the caller decides it: in input units, or
relative to the data the memory has seen); a full covariance is floored in the coordinates
where that floor is 1, so a rescaled dimension gives the same model rescaled.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cil.agents.memory import _baum_welch
from cil.agents.memory._model import GaussianHmm
from cil.agents.memory.params import MemoryParams

#: The scaled forward-backward is about 3x faster than the log-space one but raises ValueError
#: when a frame underflows in every state; hmmlearn's log-space pass then takes over.
_IMPLEMENTATIONS = ("scaling", "log")


def _initial_transmat(n_states: int, mean_duration: float, topology: str) -> np.ndarray:
    """Self-loop 1 - 1/(d+1) for an expected duration of d frames per state (> 0 even for d = 1)."""
    stay = 1.0 - 1.0 / (mean_duration + 1.0)
    if n_states == 1:
        return np.ones((1, 1))
    if topology == "left_to_right":
        transmat = np.diag(np.full(n_states, stay)) + np.diag(np.full(n_states - 1, 1.0 - stay), k=1)
        transmat[-1, -1] = 1.0
        return transmat
    transmat = np.full((n_states, n_states), (1.0 - stay) / (n_states - 1))
    np.fill_diagonal(transmat, stay)
    return transmat


def _segment_statistics(sequences: Sequence[np.ndarray], n_states: int, floor: np.ndarray, covariance_type: str):
    """Means and covariances of each state's share of every sequence, cut in n_states equal parts
    (``np.array_split``'s parts; a mean as ``ndarray.mean``'s sum / count, without its overhead);
    variances (S, D) unless full, floored as the M-step floors them (``keep_finite``)."""
    parts = [[] for _ in range(n_states)]
    for seq in sequences:
        each, extra = divmod(len(seq), n_states)
        bounds = np.cumsum([0] + [each + 1] * extra + [each] * (n_states - extra))
        for state in range(n_states):
            parts[state].append(seq[bounds[state]:bounds[state + 1]])
    means, covars = [], []
    for chunks in parts:
        frames = chunks[0] if len(chunks) == 1 else np.concatenate(chunks)
        mean = frames.sum(axis=0) / len(frames)
        centred = frames - mean
        if covariance_type == "full":
            cov = centred.T @ centred / len(frames) + np.diag(floor)
        else:
            cov = np.maximum((centred**2).sum(axis=0) / len(frames), floor)
        means.append(mean)
        covars.append(cov)
    covars = np.array(covars)
    return np.array(means), _baum_welch.spherical(covars) if covariance_type == "spherical" else covars


def state_count(sequences: Sequence[np.ndarray], params: MemoryParams) -> int:
    """``n_states``, or one state per ``frames_per_state`` frames of the mean member length;
    never more than the shortest member has frames (each state must be visited)."""
    shortest = min(len(s) for s in sequences)
    if params.frames_per_state is None:
        return min(params.n_states, shortest)
    mean_length = float(np.mean([len(s) for s in sequences]))
    return max(1, min(round(mean_length / params.frames_per_state), shortest))


def fit_hmm(sequences: Sequence[np.ndarray], params: MemoryParams, floor: np.ndarray | None = None) -> GaussianHmm:
    """Train one HMM on all ``sequences`` (each (T_i, D), already validated).

    ``floor`` is the variance floor per dimension; None: ``params.min_covar`` in input units.
    """
    if not sequences:
        raise ValueError("fit_hmm needs at least one sequence")
    n_dims = sequences[0].shape[1]
    floor = np.full(n_dims, params.min_covar) if floor is None else np.asarray(floor, dtype=float)
    n_states = state_count(sequences, params)
    offset = np.concatenate(sequences).mean(axis=0)
    centred = [s - offset for s in sequences]
    mean_duration = float(np.mean([len(s) for s in sequences])) / n_states
    means, covars = _segment_statistics(centred, n_states, floor, params.covariance_type)
    startprob = np.zeros(n_states)
    startprob[0] = 1.0
    if params.topology == "ergodic":
        startprob[:] = 1.0 / n_states
    transmat = _initial_transmat(n_states, mean_duration, params.topology)

    lengths = [len(s) for s in centred]
    x = np.concatenate(centred)
    learn_start = params.topology == "ergodic"
    failure: ValueError | None = None
    for implementation in _IMPLEMENTATIONS:
        try:
            if params.n_iter > 0:
                startprob, transmat, means, covars = _fit(x, lengths, (startprob, transmat, means, covars), floor,
                                                          params, learn_start, implementation)
        except ValueError as exc:
            if "underflow" not in str(exc):  # a mistake, not a frame no state explains: never refit it quietly
                raise
            failure = exc  # scaling underflowed: try the next implementation
            continue
        if params.covariance_type != "full":  # (S, D) variances as (S, D, D) diagonal matrices
            covars = np.einsum("sd,de->sde", covars, np.eye(n_dims))
        return GaussianHmm(startprob=startprob, transmat=transmat, means=means + offset, covars=covars)
    raise ValueError(f"Baum-Welch failed on {len(sequences)} sequence(s): {failure}")


def _fit(x: np.ndarray, lengths: list[int], start: tuple[np.ndarray, ...], floor: np.ndarray, params: MemoryParams,
         learn_start: bool, implementation: str) -> tuple[np.ndarray, ...]:
    """The fitted (startprob, transmat, means, covars; diagonal and spherical variances as (S, D)):
    by ``_baum_welch`` for a scaled diagonal or spherical fit when the kernel is built, else by
    hmmlearn (imported only then). ValueError when a scaled pass underflows."""
    if implementation == "scaling" and params.covariance_type != "full" and _baum_welch.compiled():
        return _baum_welch.fit_diagonal(x, lengths, start, floor, learn_start, params.n_iter, params.tol,
                                        params.covariance_type)
    from cil.agents.memory import _hmmlearn_fit

    return _hmmlearn_fit.fit(x, lengths, start, floor, params.covariance_type, learn_start, params.n_iter,
                             params.tol, implementation)
