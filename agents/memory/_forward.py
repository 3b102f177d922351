"""Batched forward algorithm: log P(x | lambda_m) for every model m in one pass (eq. 7, III-B).

Recognition scores a sequence against every exemplar and prototype. Looping hmmlearn's
``score`` costs a Python round trip and a parameter check per model; here all models are
stacked (padded to the largest state count with unreachable states) and each frame is one
handful of batched ``logaddexp`` calls over all of them. Transitions are stored as diagonal
bands (offset k holds A[i, i+k]); a left-to-right chain has two bands, so a step costs
O(M S) instead of O(M S^2), and an ergodic chain simply has all 2S-1 of them. The recursion
stays fully in log space, as hmmlearn's own ``forward_log``: a path far behind the best
one is kept exactly and nothing underflows however long or unlikely the sequence.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cil.agents.memory._model import GaussianHmm

@dataclass(frozen=True, eq=False)
class ModelBank:
    """M models stacked to S = max states; padded states have zero start and transition mass."""

    log_start: np.ndarray
    offsets: tuple[int, ...]
    bands: tuple[np.ndarray, ...]
    means: np.ndarray
    precision: np.ndarray
    log_norm: np.ndarray

    @classmethod
    def stack(cls, models: Sequence[GaussianHmm]) -> "ModelBank":
        if not models:
            raise ValueError("ModelBank needs at least one model")
        dims = {m.n_dims for m in models}
        if len(dims) != 1:
            raise ValueError(f"all models must have the same n_dims, got {sorted(dims)}")
        (d,) = dims
        n, s = len(models), max(m.n_states for m in models)
        start = np.zeros((n, s))
        trans = np.zeros((n, s, s))
        means = np.zeros((n, s, d))
        precision = np.tile(np.eye(d), (n, s, 1, 1))
        log_det = np.zeros((n, s))
        for i, model in enumerate(models):
            k = model.n_states
            start[i, :k] = model.startprob
            trans[i, :k, :k] = model.transmat
            means[i, :k] = model.means
            chol_inv = np.linalg.inv(np.linalg.cholesky(model.covars))  # C = L L', P = L^-T L^-1
            precision[i, :k] = np.swapaxes(chol_inv, 1, 2) @ chol_inv
            log_det[i, :k] = 2.0 * np.log(np.diagonal(chol_inv, axis1=1, axis2=2)).sum(axis=1)
        log_norm = 0.5 * log_det - 0.5 * d * np.log(2 * np.pi)
        # Self-loops (offset 0) first: the recursion starts each step from that band.
        offsets = tuple(
            sorted(
                (k for k in range(1 - s, s) if np.diagonal(trans, offset=k, axis1=1, axis2=2).any()),
                key=lambda k: (k != 0, k),
            )
        )
        # bands[j][m, n] = A[m, i, i + k] for the n-th source state i of offset k = offsets[j].
        bands = [np.diagonal(trans, offset=k, axis1=1, axis2=2) for k in offsets]
        with np.errstate(divide="ignore"):
            log_start = np.log(start)
            log_bands = tuple(np.log(b) for b in bands)
        return cls(log_start=log_start, offsets=offsets, bands=log_bands, means=means, precision=precision, log_norm=log_norm)

    @property
    def n_models(self) -> int:
        return self.log_start.shape[0]

    @property
    def n_dims(self) -> int:
        return self.means.shape[2]

    def emission_log_prob(self, x: np.ndarray) -> np.ndarray:
        """log N(x_t; mu_ms, C_ms) as a (T, M, S) array.

        The Gaussian log-density is linear in the features [vec(x x'), x, 1], so all models
        and states are scored by one matrix product. x and the means are first shifted by the
        mean of x: that changes no density and keeps the expansion's cancellation error tiny.
        """
        n, s, d = self.means.shape
        centre = x.mean(axis=0)
        xc = x - centre
        mc = (self.means - centre).reshape(n * s, d)
        prec = self.precision.reshape(n * s, d, d)
        p_mu = np.einsum("kde,ke->kd", prec, mc)
        weights = np.concatenate(
            [
                -0.5 * prec.reshape(n * s, d * d),
                p_mu,
                (self.log_norm.reshape(n * s) - 0.5 * np.einsum("kd,kd->k", mc, p_mu))[:, None],
            ],
            axis=1,
        )
        features = np.concatenate(
            [np.einsum("ti,tj->tij", xc, xc).reshape(len(x), d * d), xc, np.ones((len(x), 1))], axis=1
        )
        return (features @ weights.T).reshape(len(x), n, s)

    def log_likelihood(self, x: np.ndarray) -> np.ndarray:
        """log P(x | lambda_m) for each of the M models, as an (M,) array."""
        log_b = self.emission_log_prob(x)
        s = self.log_start.shape[1]
        steps = [(_destination(k, s), _source(k, s), band) for k, band in zip(self.offsets, self.bands)]
        self_loops = bool(self.offsets) and self.offsets[0] == 0
        alpha = self.log_start + log_b[0]
        for t in range(1, len(x)):
            new = alpha + steps[0][2] if self_loops else np.full_like(alpha, -np.inf)
            for dst, src, band in steps[1:] if self_loops else steps:
                np.logaddexp(new[:, dst], alpha[:, src] + band, out=new[:, dst])
            new += log_b[t]
            alpha = new
        return np.logaddexp.reduce(alpha, axis=1)


def _destination(offset: int, n_states: int) -> slice:
    """States j reached by the band A[i, i + offset]."""
    return slice(offset, None) if offset >= 0 else slice(0, n_states + offset)


def _source(offset: int, n_states: int) -> slice:
    """States i leaving along the band A[i, i + offset]."""
    return slice(0, n_states - offset) if offset >= 0 else slice(-offset, None)
