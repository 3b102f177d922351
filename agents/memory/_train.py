"""Baum-Welch training of one HMM on one or several member sequences (New_W and retraining).

hmmlearn does the re-estimation (its multi-sequence formulas are those of Rabiner [13]); this
module only makes it safe for any input: a deterministic initialisation by uniform
segmentation (no k-means, no random start), fewer states when a sequence is shorter than
the chain, data centred before fitting (large offsets lose no precision), and an M-step hook
that floors variances and keeps states no frame visited, so hmmlearn never returns NaN.

The variance floor is one value per dimension (the caller decides it: in input units, or
relative to the data the memory has seen); a full covariance is floored in the coordinates
where that floor is 1, so a rescaled dimension gives the same model rescaled.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
from hmmlearn.hmm import GaussianHMM

from cil.agents.memory._model import GaussianHmm
from cil.agents.memory.params import MemoryParams

try:  # built by the install when a C compiler is there (pyproject.toml); else hmmlearn's own passes
    from cil.agents.memory import _scaling_kernel
except ImportError:  # pragma: no cover - exercised by installs without a compiler
    _scaling_kernel = None

#: hmmlearn's scaled forward-backward is about 3x faster than its log-space one but raises
#: ValueError when a frame underflows in every state; the log-space pass then takes over.
_IMPLEMENTATIONS = ("scaling", "log")
#: Below this posterior mass a state is treated as unvisited and keeps its previous mean and variance.
_UNVISITED_MASS = 1e-10

log = logging.getLogger("cil.memory")


class _DegenerateFitNotice(logging.Filter):
    """Drops hmmlearn's "Fitting a model with N free scalar parameters with only M data points
    will result in a degenerate solution" warning, and says once, at debug level, why.

    hmmlearn warns on every fit of a short or high-dimensional sequence: hundreds of lines for
    one dataset. The variance floor (``min_covar``, kept by the M-step below) is this memory's
    answer to such fits, so the warning tells the user nothing they can act on.
    """

    def __init__(self) -> None:
        super().__init__()
        self.said = False

    def filter(self, record: logging.LogRecord) -> bool:
        if "degenerate solution" not in str(record.msg):
            return True
        if not self.said:
            self.said = True
            log.debug("hmmlearn: %s; the variance floor (min_covar) keeps such fits finite",
                      record.getMessage())
        return False


_DEGENERATE_NOTICE = _DegenerateFitNotice()


class _FlooredGaussianHMM(GaussianHMM):
    """GaussianHMM whose M-step keeps every parameter finite and every variance >= ``floor_`` (D,),
    and whose scaled E-step skips the transitions that are 0 (``_scaling_kernel``: hmmlearn's
    bits at O(T x non-zero transitions) instead of O(T S^2); most of a left-to-right fit's time)
    and computes a diagonal density in one compiled pass (hmmlearn's bits too)."""

    floor_: np.ndarray

    def _compute_log_likelihood(self, X):  # noqa: ANN001, ANN202 - hmmlearn's hook signature
        """hmmlearn's diagonal log-density with its bits (``_scaling_kernel.diag_log_density``),
        without its (T, S, D) temporaries: a quarter of a fit's time in numpy."""
        if _scaling_kernel is None or self.covariance_type != "diag":
            return super()._compute_log_likelihood(X)
        n_states, n_dims = self.means_.shape
        covars = np.maximum(self._covars_, np.finfo(float).tiny)  # as hmmlearn: no log 0
        base = n_dims * np.log(2 * np.pi) + np.log(covars).sum(axis=-1)
        out = np.empty((len(X), n_states))
        _scaling_kernel.diag_log_density(np.ascontiguousarray(X, dtype=float), np.ascontiguousarray(self.means_),
                                         np.ascontiguousarray(covars), base, out, len(X), n_states, n_dims)
        return out

    def _do_estep(self, X, lengths):  # noqa: ANN001, ANN202 - hmmlearn's hook signature
        """hmmlearn's E-step, with one emission-density pass over all members (diagonal
        covariances: each row is the bits a member's own pass gives) instead of one per member."""
        if _scaling_kernel is None or self.implementation != "scaling" or self.covariance_type != "diag":
            return super()._do_estep(X, lengths)
        frameprob = np.ascontiguousarray(self._compute_likelihood(X))
        stats = self._initialize_sufficient_statistics()
        self._estep_begin()
        curr_logprob = 0
        ends = np.cumsum([len(X)] if lengths is None else lengths)
        for start, end in zip(np.concatenate([[0], ends[:-1]]), ends):
            log_prob, posteriors, fwdlattice, bwdlattice = self._scaled_passes(frameprob[start:end])
            self._accumulate_sufficient_statistics(stats, X[start:end], frameprob[start:end], posteriors, fwdlattice,
                                                   bwdlattice)
            curr_logprob += log_prob
        return stats, curr_logprob

    def _fit_scaling(self, X):  # noqa: ANN001, ANN202 - hmmlearn's hook signature
        if _scaling_kernel is None:
            return super()._fit_scaling(X)
        frameprob = np.ascontiguousarray(self._compute_likelihood(X))  # the kernels read it as the lattice too
        return frameprob, *self._scaled_passes(frameprob)

    def _scaled_passes(self, frameprob: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """hmmlearn's scaled forward and backward passes and posteriors, over non-zero transitions
        (``frameprob`` C-contiguous)."""
        ns, nc = frameprob.shape
        transmat = np.ascontiguousarray(self.transmat_, dtype=float)
        fwdlattice, scaling, bwdlattice = np.empty((ns, nc)), np.empty(ns), np.empty((ns, nc))
        log_prob = _scaling_kernel.forward_scaling(
            np.ascontiguousarray(self.startprob_, dtype=float), transmat, frameprob, fwdlattice, scaling, ns, nc
        )
        _scaling_kernel.backward_scaling(transmat, frameprob, scaling, bwdlattice, ns, nc)
        return log_prob, self._compute_posteriors_scaling(fwdlattice, bwdlattice), fwdlattice, bwdlattice

    def _accumulate_sufficient_statistics_scaling(self, stats, X, lattice, posteriors, fwdlattice, bwdlattice):  # noqa: ANN001, ANN202, PLR0913
        ns, nc = lattice.shape
        if _scaling_kernel is None or "t" not in self.params or ns <= 1:  # no transitions to count
            return super()._accumulate_sufficient_statistics_scaling(
                stats, X, lattice, posteriors, fwdlattice, bwdlattice
            )
        stats["nobs"] += 1
        if "s" in self.params:
            stats["start"] += posteriors[0]
        xi_sum = np.empty((nc, nc))
        _scaling_kernel.xi_sum(fwdlattice, np.ascontiguousarray(self.transmat_, dtype=float), bwdlattice,
                               lattice, xi_sum, ns, nc)
        stats["trans"] += xi_sum
        return None

    def _do_mstep(self, stats):  # noqa: ANN001 - hmmlearn's hook signature
        old_means, old_covars = self.means_.copy(), self._covars_.copy()
        old_transmat = self.transmat_.copy()
        with np.errstate(invalid="ignore", divide="ignore"):  # 0/0 of an unvisited state, replaced below
            super()._do_mstep(stats)
        unvisited = stats["post"] < _UNVISITED_MASS
        self.means_[unvisited] = old_means[unvisited]
        self._covars_[unvisited] = old_covars[unvisited]
        empty_rows = self.transmat_.sum(axis=1) == 0
        self.transmat_[empty_rows] = old_transmat[empty_rows]
        if self.covariance_type == "diag":
            self._covars_ = np.maximum(self._covars_, self.floor_)
        else:
            self._covars_ = np.stack([_floor_eigenvalues(c, self.floor_) for c in self._covars_])


def _floor_eigenvalues(cov: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """Eigenvalues floored at 1 in the coordinates that scale each dimension's floor to 1."""
    scale = np.sqrt(np.outer(floor, floor))
    sym = (cov + cov.T) / 2 / scale
    values, vectors = np.linalg.eigh(sym)
    return ((vectors * np.maximum(values, 1.0)) @ vectors.T) * scale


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


def _segment_statistics(sequences: Sequence[np.ndarray], n_states: int, floor: np.ndarray, full: bool):
    """Means and covariances of each state's share of every sequence, cut in n_states equal parts."""
    parts = [[] for _ in range(n_states)]
    for seq in sequences:
        for state, chunk in enumerate(np.array_split(seq, n_states)):
            parts[state].append(chunk)
    means, covars = [], []
    for chunks in parts:
        frames = np.concatenate(chunks)
        mean = frames.mean(axis=0)
        centred = frames - mean
        if full:
            cov = centred.T @ centred / len(frames) + np.diag(floor)
        else:
            cov = np.maximum((centred**2).mean(axis=0), floor)
        means.append(mean)
        covars.append(cov)
    return np.array(means), np.array(covars)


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
    full = params.covariance_type == "full"
    means, covars = _segment_statistics(centred, n_states, floor, full)
    startprob = np.zeros(n_states)
    startprob[0] = 1.0
    if params.topology == "ergodic":
        startprob[:] = 1.0 / n_states
    transmat = _initial_transmat(n_states, mean_duration, params.topology)

    lengths = [len(s) for s in centred]
    logging.getLogger("hmmlearn.base").addFilter(_DEGENERATE_NOTICE)  # idempotent
    failure: ValueError | None = None
    for implementation in _IMPLEMENTATIONS:
        hmm = _FlooredGaussianHMM(
            n_components=n_states,
            covariance_type=params.covariance_type,
            min_covar=float(floor.min()),  # unused: init_params="" and the M-step floors with floor_
            n_iter=params.n_iter,
            tol=params.tol,
            init_params="",
            params="tmc" if params.topology == "left_to_right" else "stmc",
            implementation=implementation,
            covars_prior=0.0,  # the variance floor is the only regulariser: EM stays monotone
        )
        hmm.startprob_, hmm.transmat_, hmm.means_, hmm.covars_ = startprob, transmat, means, covars
        hmm.floor_ = floor
        try:
            if params.n_iter > 0:
                hmm.fit(np.concatenate(centred), lengths=lengths)
            return GaussianHmm(
                startprob=hmm.startprob_, transmat=hmm.transmat_, means=hmm.means_ + offset, covars=hmm.covars_
            )
        except ValueError as exc:  # scaling underflowed: try the next implementation
            failure = exc
    raise ValueError(f"Baum-Welch failed on {len(sequences)} sequence(s): {failure}")
