"""Batched forward algorithm: log P(x | lambda_m) for every model m in one pass (eq. 7, III-B).

Recognition scores a sequence against every exemplar and prototype. Looping hmmlearn's
``score`` costs a Python round trip and a parameter check per model; here all models are
stacked (padded to the largest state count with unreachable states) and each frame is one
handful of batched ``logaddexp`` calls over all of them. Transitions are stored as diagonal
bands (offset k holds A[i, i+k]); a left-to-right chain has two bands, so a step costs
O(M S) instead of O(M S^2), and an ergodic chain simply has all 2S-1 of them. All models'
states lie in one flat run, so a band is one shift of that run: contiguous slices, about 20 %
faster than the strided (M, S) ones; a state shifted past its chain's end meets a -inf band
entry and adds exactly nothing (logaddexp(y, -inf) is y). The recursion
stays fully in log space, as hmmlearn's own ``forward_log``: a path far behind the best
one is kept exactly and nothing underflows however long or unlikely the sequence.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cil.agents.memory._model import GaussianHmm

#: Emission log-probabilities held at once by one pass over several sequences (32 MB of float64).
EMISSION_BUDGET = 2**22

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
        # bands[j][m, i] = A[m, i, i + k] for offset k = offsets[j], indexed by the source state
        # i; 0 (log: -inf) where i + k leaves the chain.
        bands = []
        for k in offsets:
            band = np.zeros((n, s))
            band[:, max(0, -k) : s - max(0, k)] = np.diagonal(trans, offset=k, axis1=1, axis2=2)
            bands.append(band)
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

    def emission_log_prob(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """log N(x_t; mu_ms, C_ms) as a (T, M, S) array, written into ``out`` ((T, M * S)) if given.

        The Gaussian log-density is linear in the features [vec(x x'), x, 1], so all models
        and states are scored by one matrix product. x and the means are first shifted by the
        mean of x: that changes no density and keeps the expansion's cancellation error tiny.
        ``out`` lets a pass over several sequences take the product straight into its slab: a
        fresh megabyte-sized array costs its page faults again on this VM (3 ms of a 7 ms pass).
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
        return np.matmul(features, weights.T, out=out).reshape(len(x), n, s)

    def log_likelihood(self, x: np.ndarray) -> np.ndarray:
        """log P(x | lambda_m) for each of the M models, as an (M,) array."""
        return self.log_likelihoods([x])[0]

    def log_likelihoods(self, xs: Sequence[np.ndarray]) -> np.ndarray:
        """log P(x_n | lambda_m) for N sequences and the M models, as an (N, M) array, in one pass.

        The per-frame recursion costs a few numpy calls whatever the bank's size, so scoring a
        model's members for ll_min, or eq. 8's samples, one sequence at a time paid those calls
        once per sequence and frame. Here each (sequence, model) pair is a row of one
        recursion; rows are sorted longest first and drop out as their sequence ends, so the
        active rows stay a contiguous prefix. Each row's arithmetic is exactly that of a pass
        on its sequence alone, so the results are bit for bit the same.
        """
        n, m, s = len(xs), self.n_models, self.log_start.shape[1]
        if n == 0:
            return np.zeros((0, m))
        lengths = np.array([len(x) for x in xs])
        per_chunk = max(1, EMISSION_BUDGET // (int(lengths.max()) * m * s))
        if n > per_chunk:
            return np.concatenate([self.log_likelihoods(xs[i : i + per_chunk]) for i in range(0, n, per_chunk)])
        order = np.argsort(-lengths, kind="stable")
        remaining = [int(length) for length in lengths[order]]  # frames of each row's sequence, longest first
        log_b = np.empty((int(lengths.max()), n, m * s))  # frames past a row's end are never read
        for row, i in enumerate(order):
            self.emission_log_prob(np.asarray(xs[i], dtype=float), out=log_b[: lengths[i], row])
        log_b = log_b.reshape(len(log_b), n * m * s)
        self_loops = bool(self.offsets) and self.offsets[0] == 0
        steps = [(_destination(k), _source(k), np.tile(band, (n, 1)).ravel()) for k, band in zip(self.offsets, self.bands)]
        rest = steps[1:] if self_loops else steps
        out = np.empty((n, m))
        alpha = np.tile(self.log_start, (n, 1)).ravel() + log_b[0]
        active = n
        for t in range(len(log_b)):
            if t:
                new = alpha + steps[0][2] if self_loops else np.full_like(alpha, -np.inf)
                for dst, src, band in rest:
                    np.logaddexp(new[dst], alpha[src] + band[src], out=new[dst])
                new += log_b[t]
                alpha = new
            if remaining[active - 1] == t + 1:  # rows whose sequence ends at frame t: read them now
                still = active - 1
                while still and remaining[still - 1] == t + 1:
                    still -= 1
                ended = alpha[still * m * s :].reshape(active - still, m, s)
                out[order[still:active]] = np.logaddexp.reduce(ended, axis=2)
                active = still
                if not active:
                    break
                alpha, log_b = alpha[: active * m * s], log_b[:, : active * m * s]
                steps = [(dst, src, band[: active * m * s]) for dst, src, band in steps]
                rest = steps[1:] if self_loops else steps
        return out


def _destination(offset: int) -> slice:
    """Positions of the flat run of states that the band A[i, i + offset] leads to."""
    return slice(offset, None) if offset >= 0 else slice(None, offset)


def _source(offset: int) -> slice:
    """Positions of the flat run of states that leave along the band A[i, i + offset]."""
    return slice(None, -offset) if offset > 0 else slice(-offset, None)
