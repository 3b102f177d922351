"""Baum-Welch for the memory's diagonal Gaussian HMMs: hmmlearn 0.3.3's ``GaussianHMM.fit``
(``implementation="scaling"``, ``init_params=""``, ``covars_prior=0``), with hmmlearn's bits.

Every number is computed by the expression hmmlearn uses, in its order: the density (compiled,
with numpy's summation order), its ``np.exp``, the scaled forward-backward over the non-zero
transitions (``_scaling_kernel``), the posteriors' normalisation, the sufficient statistics'
matrix products, the M-step's formulas, and the convergence test. So the fitted models equal
hmmlearn's bit for bit (tests/test_memory_numerics.py fits both) while this fit skips
hmmlearn's per-call checks and its imports: hmmlearn brings sklearn and scipy.stats, 2.4 s of
a worker's start here. hmmlearn itself still fits what this does not cover (``_hmmlearn_fit``:
full covariances, and the log-space pass after an underflow), and everything when the kernel
was not built.

``keep_finite`` is the memory's own M-step rule, shared with that hmmlearn subclass: a state no
frame visited keeps its previous mean and variance, a row no transition left keeps its
previous probabilities, and every variance stays at or above the floor. A spherical model is a
diagonal one whose M-step then gives each state the mean of its floored variances.
"""

from __future__ import annotations

import numpy as np

try:  # built by the install when a C compiler is there (pyproject.toml); else hmmlearn's own passes
    from cil.agents.memory import _scaling_kernel
except ImportError:  # pragma: no cover - exercised by installs without a compiler
    _scaling_kernel = None

#: Below this posterior mass a state is treated as unvisited and keeps its previous mean and variance.
UNVISITED_MASS = 1e-10
#: hmmlearn's GaussianHMM divides a state's variance sums by at least this posterior mass.
_HMMLEARN_MIN_MASS = 1e-5
_LOG_2PI = np.log(2 * np.pi)


def compiled() -> bool:
    """Whether the install built ``_scaling_kernel`` (else hmmlearn fits everything)."""
    return _scaling_kernel is not None


def diag_log_density(x: np.ndarray, means: np.ndarray, covars: np.ndarray) -> np.ndarray:
    """hmmlearn's ``_log_multivariate_normal_density_diag``: (T, S) log-densities of x (T, D)."""
    n_states, n_dims = means.shape
    covars = np.maximum(covars, np.finfo(float).tiny)  # as hmmlearn: no log 0
    base = n_dims * _LOG_2PI + np.log(covars).sum(axis=-1)
    out = np.empty((len(x), n_states))
    _scaling_kernel.diag_log_density(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(means),
                                     np.ascontiguousarray(covars), base, out, len(x), n_states, n_dims)
    return out


def passes(startprob: np.ndarray, transmat: np.ndarray,
           frameprob: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """hmmlearn's scaled forward and backward passes over the non-zero transitions, and the
    posteriors: (log_prob, posteriors, fwdlattice, bwdlattice). ``frameprob`` C-contiguous;
    ValueError (hmmlearn's) when a frame underflows in every state, and when the backward pass
    overflows (hmmlearn's scaled pass returns NaN posteriors there)."""
    ns, nc = frameprob.shape
    transmat = np.ascontiguousarray(transmat, dtype=float)
    fwdlattice, scaling, bwdlattice = np.empty((ns, nc)), np.empty(ns), np.empty((ns, nc))
    log_prob = _scaling_kernel.forward_scaling(
        np.ascontiguousarray(startprob, dtype=float), transmat, frameprob, fwdlattice, scaling, ns, nc
    )
    _scaling_kernel.backward_scaling(transmat, frameprob, scaling, bwdlattice, ns, nc)
    if not np.isfinite(bwdlattice).all():
        # Frames that only states the chain cannot reach yet explain make the forward scale
        # tiny; the backward pass divides by it until it overflows, and the posteriors turn NaN.
        raise ValueError("backward pass overflowed where the forward pass nearly underflowed; "
                         "consider using implementation='log' instead")
    posteriors = np.empty((ns, nc))
    _scaling_kernel.posteriors(fwdlattice, bwdlattice, posteriors, ns, nc)
    return log_prob, posteriors, fwdlattice, bwdlattice


def xi_sum(fwdlattice: np.ndarray, transmat: np.ndarray, bwdlattice: np.ndarray, frameprob: np.ndarray) -> np.ndarray:
    """hmmlearn's ``compute_scaling_xi_sum``: the expected transition counts, (S, S)."""
    ns, nc = frameprob.shape
    out = np.empty((nc, nc))
    _scaling_kernel.xi_sum(fwdlattice, np.ascontiguousarray(transmat, dtype=float), bwdlattice, frameprob, out, ns, nc)
    return out


def keep_finite(post: np.ndarray, old: tuple[np.ndarray, np.ndarray, np.ndarray],
                new: tuple[np.ndarray, np.ndarray, np.ndarray], floor: np.ndarray,
                covariance_type: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The M-step's (means, covars, transmat) ``new`` with unvisited states and empty rows
    restored from ``old`` and every variance floored (a full covariance in the coordinates
    where each dimension's floor is 1, so a rescaled dimension gives the same model rescaled;
    a spherical state's one variance is the mean of its floored per-dimension ones)."""
    means, covars, transmat = (a.copy() for a in new)
    unvisited = post < UNVISITED_MASS
    means[unvisited] = old[0][unvisited]
    covars[unvisited] = old[1][unvisited]
    empty_rows = transmat.sum(axis=1) == 0
    transmat[empty_rows] = old[2][empty_rows]
    if covariance_type == "diag":
        return means, np.maximum(covars, floor), transmat
    if covariance_type == "spherical":
        return means, spherical(np.maximum(covars, floor)), transmat
    return means, np.stack([_floor_eigenvalues(c, floor) for c in covars]), transmat


def spherical(variances: np.ndarray) -> np.ndarray:
    """(S, D) variances with each state's replaced by their mean over the dimensions."""
    return np.repeat(variances.mean(axis=1, keepdims=True), variances.shape[1], axis=1)


def fit_diagonal(x: np.ndarray, lengths: list[int], start: tuple[np.ndarray, ...], floor: np.ndarray,
                 learn_start: bool, n_iter: int, tol: float, covariance_type: str) -> tuple[np.ndarray, ...]:
    """Baum-Welch from ``start`` = (startprob, transmat, means, covars) on the members of x
    (rows split by ``lengths``); the fitted four. ``covariance_type`` "diag" or "spherical"
    (variances (S, D) either way). ValueError when a scaled pass underflows."""
    startprob, transmat, means, covars = (np.array(a, dtype=float) for a in start)
    bounds = np.cumsum([0, *lengths])
    squares = x**2
    history: list[float] = []
    for _ in range(n_iter):
        with np.errstate(under="ignore"):  # exp(-large) = 0 is a fine probability
            frameprob = np.exp(diag_log_density(x, means, covars))
        start_sum, trans = np.zeros(len(startprob)), np.zeros(transmat.shape)
        post, obs, obs2 = np.zeros(len(startprob)), np.zeros(means.shape), np.zeros(means.shape)
        log_prob = 0.0
        for first, end in zip(bounds[:-1], bounds[1:]):
            member_prob = frameprob[first:end]
            member_log_prob, posteriors, fwdlattice, bwdlattice = passes(startprob, transmat, member_prob)
            if learn_start:
                start_sum += posteriors[0]
            if end - first > 1:  # a single frame has no transition to count
                trans += xi_sum(fwdlattice, transmat, bwdlattice, member_prob)
            post += posteriors.sum(axis=0)
            obs += posteriors.T @ x[first:end]
            obs2 += posteriors.T @ squares[first:end]
            log_prob += member_log_prob
        startprob, transmat, means, covars = _maximise(startprob, transmat, means, covars, floor,
                                                       (start_sum if learn_start else None, trans, post, obs, obs2),
                                                       covariance_type)
        history.append(log_prob)
        if len(history) >= 2 and history[-1] - history[-2] < tol:  # hmmlearn's ConvergenceMonitor
            break
    return startprob, transmat, means, covars


def _maximise(startprob: np.ndarray, transmat: np.ndarray, means: np.ndarray, covars: np.ndarray, floor: np.ndarray,
              stats: tuple, covariance_type: str) -> tuple[np.ndarray, ...]:
    """hmmlearn's M-step (BaseHMM's, then GaussianHMM's for "diag", its priors at their defaults
    and covars_prior 0: each formula below is its expression with those terms' exact 0 left
    out), then ``keep_finite`` (which makes a spherical state's variances one)."""
    start_sum, trans, post, obs, obs2 = stats
    if start_sum is not None:
        startprob = np.where(startprob == 0, 0, np.maximum(start_sum, 0))
        _normalize(startprob)
    new_transmat = np.where(transmat == 0, 0, np.maximum(trans, 0))
    _normalize(new_transmat, axis=1)
    denom = post[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):  # 0/0 of an unvisited state, replaced by keep_finite
        new_means = obs / denom
        c_n = obs2 - 2 * new_means * obs + new_means**2 * denom
        new_covars = c_n / np.maximum(denom, _HMMLEARN_MIN_MASS)
    means, covars, transmat = keep_finite(post, (means, covars, transmat), (new_means, new_covars, new_transmat), floor,
                                          covariance_type)
    return startprob, transmat, means, covars


def _normalize(a: np.ndarray, axis: int | None = None) -> None:
    """hmmlearn.utils.normalize: a divided in place by its sums along ``axis`` (a zero sum by 1)."""
    a_sum = a.sum(axis)
    if axis and a.ndim > 1:
        a_sum[a_sum == 0] = 1
        a_sum.shape = [1 if i == axis else n for i, n in enumerate(a.shape)]
    a /= a_sum


def _floor_eigenvalues(cov: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """Eigenvalues floored at 1 in the coordinates that scale each dimension's floor to 1."""
    scale = np.sqrt(np.outer(floor, floor))
    sym = (cov + cov.T) / 2 / scale
    values, vectors = np.linalg.eigh(sym)
    return ((vectors * np.maximum(values, 1.0)) @ vectors.T) * scale
