"""hmmlearn's own Baum-Welch, for the fits the memory's does not cover: full covariances, and the
log-space pass that takes over when a scaled pass underflows (``_train.fit_hmm``).

Imported only when such a fit comes: hmmlearn brings sklearn and scipy.stats, about 2.4 s of
imports here, which a memory of diagonal models then never pays.
"""

from __future__ import annotations

import logging

import numpy as np
from hmmlearn.hmm import GaussianHMM

from cil.agents.memory import _baum_welch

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


logging.getLogger("hmmlearn.base").addFilter(_DegenerateFitNotice())


class FlooredGaussianHMM(GaussianHMM):
    """GaussianHMM whose M-step keeps every parameter finite and every variance >= ``floor_`` (D,)
    (``_baum_welch.keep_finite``), and whose scaled E-step skips the transitions that are 0 (the
    compiled kernel, when built: hmmlearn's bits at O(T x non-zero transitions) instead of O(T S^2))."""

    floor_: np.ndarray
    #: The memory's covariance type, which the M-step keeps: "spherical" is fitted as hmmlearn's
    #: "diag" whose state variances ``keep_finite`` makes one (hmmlearn's own "spherical" floors
    #: the mean, not each dimension).
    memory_covariance_: str

    def _fit_scaling(self, X):  # noqa: ANN001, ANN202 - hmmlearn's hook signature
        if not _baum_welch.compiled():
            return super()._fit_scaling(X)
        frameprob = np.ascontiguousarray(self._compute_likelihood(X))  # the kernels read it as the lattice too
        return frameprob, *_baum_welch.passes(self.startprob_, self.transmat_, frameprob)

    def _accumulate_sufficient_statistics_scaling(self, stats, X, lattice, posteriors, fwdlattice, bwdlattice):  # noqa: ANN001, ANN202, PLR0913
        ns, _ = lattice.shape
        if not _baum_welch.compiled() or "t" not in self.params or ns <= 1:  # no transitions to count
            return super()._accumulate_sufficient_statistics_scaling(
                stats, X, lattice, posteriors, fwdlattice, bwdlattice
            )
        stats["nobs"] += 1
        if "s" in self.params:
            stats["start"] += posteriors[0]
        stats["trans"] += _baum_welch.xi_sum(fwdlattice, self.transmat_, bwdlattice, lattice)
        return None

    def _do_mstep(self, stats):  # noqa: ANN001 - hmmlearn's hook signature
        old = self.means_.copy(), self._covars_.copy(), self.transmat_.copy()
        with np.errstate(invalid="ignore", divide="ignore"):  # 0/0 of an unvisited state, replaced below
            super()._do_mstep(stats)
        self.means_, self._covars_, self.transmat_ = _baum_welch.keep_finite(
            stats["post"], old, (self.means_, self._covars_, self.transmat_), self.floor_, self.memory_covariance_
        )


def fit(x: np.ndarray, lengths: list[int], start: tuple[np.ndarray, ...], floor: np.ndarray, covariance_type: str,
        learn_start: bool, n_iter: int, tol: float, implementation: str) -> tuple[np.ndarray, ...]:
    """hmmlearn's fit from ``start`` = (startprob, transmat, means, covars); the fitted four
    (diagonal and spherical variances as (S, D)). ValueError when a scaled pass underflows."""
    hmm = FlooredGaussianHMM(
        n_components=len(start[0]),
        covariance_type="full" if covariance_type == "full" else "diag",
        min_covar=float(floor.min()),  # unused: init_params="" and the M-step floors with floor_
        n_iter=n_iter,
        tol=tol,
        init_params="",
        params="stmc" if learn_start else "tmc",
        implementation=implementation,
        covars_prior=0.0,  # the variance floor is the only regulariser: EM stays monotone
    )
    hmm.startprob_, hmm.transmat_, hmm.means_, hmm.covars_ = start
    hmm.floor_ = floor
    hmm.memory_covariance_ = covariance_type
    hmm.fit(x, lengths=lengths)
    return hmm.startprob_, hmm.transmat_, hmm.means_, hmm._covars_  # diagonal and spherical variances as (S, D)
