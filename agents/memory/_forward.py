"""Batched forward algorithm: log P(x | lambda_m) for every model m in one pass (eq. 7, III-B).

Recognition scores a sequence against every exemplar and prototype. Looping hmmlearn's
``score`` costs a Python round trip and a parameter check per model; here all models' states
lie in one flat run (no padding: models of 10 and 35 states cost 45 state updates, not 70) and
each frame updates all of them at once. Transitions are stored as diagonal bands (offset k holds
A[i, i+k]); a left-to-right chain has two bands, so a step costs O(M S) instead of O(M S^2), and
an ergodic chain simply has all 2S-1 of them.

Two passes compute the same values to rounding. The compiled kernel (``_forward_kernel.c``, built
by the install) holds each forward variable as a mantissa and its own binary exponent; its header
says why that is both exact and fast. The numpy pass, for installs without a C compiler, stays in
log space as hmmlearn's own ``forward_log``: each frame is a handful of batched ``logaddexp`` calls,
a band is one shift of the flat run (contiguous slices, about 20 % faster than strided (M, S)
ones), and a state shifted past its chain's end meets a -inf band entry and adds exactly nothing
(logaddexp(y, -inf) is y). In both, a path far behind the best one is kept to full precision and
nothing underflows however long or unlikely the sequence.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from cil.agents.memory._model import GaussianHmm

try:  # built by the install when a C compiler is there (pyproject.toml); else the numpy pass
    from cil.agents.memory import _forward_kernel as _kernel
except ImportError:  # pragma: no cover - exercised by installs without a compiler
    _kernel = None

#: Emission log-probabilities held at once by one pass over several sequences (32 MB of float64).
EMISSION_BUDGET = 2**22


@dataclass(frozen=True, eq=False)
class _ScoringParts:
    """One model's share of a bank, computed once per model: recall restacks its bank after every
    change of the memory, and the factorisations and bands of the models that did not change
    were most of that cost."""

    log_start: np.ndarray
    bands: dict[int, np.ndarray]  # offset k -> log A[i, i + k] per state i, -inf where i + k leaves the chain
    precision: np.ndarray
    log_norm: np.ndarray

    @classmethod
    def of(cls, model: GaussianHmm) -> "_ScoringParts":
        s, d = model.n_states, model.n_dims
        chol_inv = np.linalg.inv(np.linalg.cholesky(model.covars))  # C = L L'
        log_det = 2.0 * np.log(np.diagonal(chol_inv, axis1=1, axis2=2)).sum(axis=1)
        with np.errstate(divide="ignore"):
            log_trans = np.log(model.transmat)
            log_start = np.log(model.startprob)
        bands = {}
        for k in range(1 - s, s):
            if np.diagonal(model.transmat, offset=k).any():
                band = np.full(s, -np.inf)
                band[max(0, -k) : s - max(0, k)] = np.diagonal(log_trans, offset=k)
                bands[k] = band
        return cls(
            log_start=log_start,
            bands=bands,
            precision=np.swapaxes(chol_inv, 1, 2) @ chol_inv,  # P = L^-T L^-1
            log_norm=0.5 * log_det - 0.5 * d * np.log(2 * np.pi),
        )

    def band(self, offset: int) -> np.ndarray:
        """log A[i, i + offset] per state; all -inf for an offset this model has no entries at."""
        found = self.bands.get(offset)
        return found if found is not None else np.full(len(self.log_start), -np.inf)


#: Each model's parts, kept as long as the model is: models are immutable.
_PARTS: "weakref.WeakKeyDictionary[GaussianHmm, _ScoringParts]" = weakref.WeakKeyDictionary()


def _scoring_parts(model: GaussianHmm) -> _ScoringParts:
    parts = _PARTS.get(model)
    if parts is None:
        parts = _PARTS[model] = _ScoringParts.of(model)
    return parts


@dataclass(frozen=True, eq=False)
class ModelBank:
    """M models' K = sum S_m states in one flat run; model m owns states bounds[m]:bounds[m + 1],
    and its states ends[m]:bounds[m + 1] may end a sequence (all of them, unless the bank was
    stacked with ``last_state_ends``)."""

    bounds: np.ndarray
    ends: np.ndarray
    log_start: np.ndarray
    offsets: tuple[int, ...]
    bands: tuple[np.ndarray, ...]
    means: np.ndarray
    precision: np.ndarray
    log_norm: np.ndarray

    @classmethod
    def stack(cls, models: Sequence[GaussianHmm], *, last_state_ends: bool = False) -> "ModelBank":
        """The bank of ``models``; with ``last_state_ends``, log P(x | lambda_m) sums only the paths
        that end in each model's last state (for left-to-right chains: the motion reached the
        model's end; see ``recall_end`` in docs/memory.md), else the paths ending in any state."""
        if not models:
            raise ValueError("ModelBank needs at least one model")
        dims = {m.n_dims for m in models}
        if len(dims) != 1:
            raise ValueError(f"all models must have the same n_dims, got {sorted(dims)}")
        parts = [_scoring_parts(m) for m in models]
        # bands[j][i] = log A[i, i + k] for offset k = offsets[j], indexed by the flat source
        # state i; -inf where i + k leaves i's chain. Self-loops (offset 0) come first: the
        # recursion starts each step from that band.
        offsets = tuple(sorted({k for part in parts for k in part.bands}, key=lambda k: (k != 0, k)))
        bounds = np.concatenate([[0], np.cumsum([m.n_states for m in models])]).astype(np.int64)
        return cls(
            bounds=bounds,
            ends=bounds[1:] - 1 if last_state_ends else bounds[:-1].copy(),
            log_start=np.concatenate([part.log_start for part in parts]),
            offsets=offsets,
            bands=tuple(np.concatenate([part.band(k) for part in parts]) for k in offsets),
            means=np.concatenate([m.means for m in models]),
            precision=np.concatenate([part.precision for part in parts]),
            log_norm=np.concatenate([part.log_norm for part in parts]),
        )

    def weighted(self, variance_scale: np.ndarray) -> "ModelBank":
        """This bank with every state's covariance read as S C S, S = diag(sqrt(variance_scale)):
        dimension d's variances times ``variance_scale[d]`` (> 0), a diagonal model's by that
        factor alone. The precision becomes S^-1 P S^-1 and each state's log-normaliser loses
        half the scales' log-sum (nothing when their geometric mean is 1)."""
        scale = np.asarray(variance_scale, dtype=float)
        if scale.shape != (self.n_dims,) or not (np.isfinite(scale) & (scale > 0)).all():
            raise ValueError(f"variance_scale must be {self.n_dims} finite positive factors, got {scale!r}")
        inv_root = 1.0 / np.sqrt(scale)
        return replace(self, precision=self.precision * inv_root[:, None] * inv_root[None, :],
                       log_norm=self.log_norm - 0.5 * np.log(scale).sum())

    def ending_anywhere(self) -> "ModelBank":
        """This bank with every state allowed to end a sequence (hmmlearn's score)."""
        return replace(self, ends=self.bounds[:-1].copy())

    @property
    def n_models(self) -> int:
        return len(self.bounds) - 1

    @property
    def n_dims(self) -> int:
        return self.means.shape[1]

    def emission_log_prob(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """log N(x_t; mu_k, C_k) for every frame and flat state k, as a (T, K) array (into ``out`` if given).

        The Gaussian log-density is linear in the features [x_i x_j, x, 1], so all models and
        states are scored by one matrix product; with diagonal covariances only the squares
        x_i^2 are needed, which keeps that product 2D + 1 wide instead of D^2 + D + 1. x and the
        means are first shifted by the mean of x: that changes no density and keeps the
        expansion's cancellation error tiny. ``out`` lets a pass over several sequences take
        the product straight into its slab: a fresh megabyte-sized array costs its page faults
        again on this VM (3 ms of a 7 ms pass).
        """
        k, d = self.means.shape
        centre = x.mean(axis=0)
        xc = x - centre
        mc = self.means - centre
        p_mu = np.einsum("kde,ke->kd", self.precision, mc)
        constant = (self.log_norm - 0.5 * np.einsum("kd,kd->k", mc, p_mu))[:, None]
        if self._diagonal:
            quadratic, products = -0.5 * np.diagonal(self.precision, axis1=1, axis2=2), xc * xc
        else:
            quadratic = -0.5 * self.precision.reshape(k, d * d)
            products = np.einsum("ti,tj->tij", xc, xc).reshape(len(x), d * d)
        weights = np.concatenate([quadratic, p_mu, constant], axis=1)
        features = np.concatenate([products, xc, np.ones((len(x), 1))], axis=1)
        return np.matmul(features, weights.T, out=out)

    @cached_property
    def _diagonal(self) -> bool:
        """True when every precision matrix is diagonal (covariance_type "diag")."""
        d = self.n_dims
        return not self.precision.reshape(len(self.precision), d * d)[:, ~np.eye(d, dtype=bool).ravel()].any()

    def log_likelihood(self, x: np.ndarray) -> np.ndarray:
        """log P(x | lambda_m) for each of the M models, as an (M,) array."""
        return self.log_likelihoods([x])[0]

    def log_likelihoods(self, xs: Sequence[np.ndarray]) -> np.ndarray:
        """log P(x_n | lambda_m) for N sequences and the M models, as an (N, M) array.

        The compiled kernel computes them when the install built it, else the numpy pass; the
        two agree to rounding (within 1e-13 relative).
        """
        if len(xs) and _kernel is not None:
            return self._compiled_likelihoods(xs)
        return self._numpy_likelihoods(xs)

    def _compiled_likelihoods(self, xs: Sequence[np.ndarray]) -> np.ndarray:
        """One sequence at a time through ``_forward_kernel.forward`` (its header says how it
        avoids logaddexp); a sequence whose log-densities the kernel flags out of range (NaN,
        or beyond 1e9 in magnitude) is scored by the numpy pass instead."""
        k = len(self.log_start)
        parts = self._kernel_parts
        slab = np.empty((max(len(x) for x in xs), k))
        out = np.empty((len(xs), self.n_models))
        for row, x in enumerate(xs):
            x = np.asarray(x, dtype=float)
            log_b = self.emission_log_prob(x, out=slab[: len(x)])
            if not _kernel.forward(log_b, *parts, self.bounds, self.ends, out[row], len(x), k, len(self.offsets),
                                   self.n_models):
                out[row] = self._numpy_likelihoods([x])[0]
        return out

    @cached_property
    def _kernel_parts(self) -> tuple[np.ndarray, ...]:
        """The kernel's start and band probabilities as mantissas and binary exponents
        (see ``_split``), and the band offsets."""
        start_m, start_e = _split(np.exp(self.log_start))
        band_m, band_e = _split(np.exp(np.stack(self.bands)) if self.bands else np.empty((0, len(self.log_start))))
        return start_m, start_e, band_m, band_e, np.array(self.offsets, dtype=np.int64)

    def _numpy_likelihoods(self, xs: Sequence[np.ndarray]) -> np.ndarray:
        """All N sequences in one numpy pass.

        The per-frame recursion costs a few numpy calls whatever the bank's size, so scoring a
        model's members for ll_min, or eq. 8's samples, one sequence at a time paid those calls
        once per sequence and frame. Here each sequence is a row of K flat states; rows are
        sorted longest first and drop out as their sequence ends, so the active rows stay a
        contiguous prefix. Each row's arithmetic is exactly that of a pass on its sequence
        alone, so the results are bit for bit the same. Every step writes into two buffers
        allocated once: fresh arrays of this size cost their page faults again on each frame.
        """
        n, k = len(xs), len(self.log_start)
        if n == 0:
            return np.zeros((0, self.n_models))
        lengths = np.array([len(x) for x in xs])
        per_chunk = max(1, EMISSION_BUDGET // (int(lengths.max()) * k))
        if n > per_chunk:
            return np.concatenate([self._numpy_likelihoods(xs[i : i + per_chunk]) for i in range(0, n, per_chunk)])
        order = np.argsort(-lengths, kind="stable")
        remaining = [int(length) for length in lengths[order]]  # frames of each row's sequence, longest first
        log_b = np.empty((int(lengths.max()), n, k))  # frames past a row's end are never read
        for row, i in enumerate(order):
            self.emission_log_prob(np.asarray(xs[i], dtype=float), out=log_b[: lengths[i], row])
        log_b = log_b.reshape(len(log_b), n * k)
        self_loops = bool(self.offsets) and self.offsets[0] == 0
        bands = [np.tile(band, n) for band in self.bands]
        moves = [(_destination(o), _source(o), band) for o, band in zip(self.offsets, bands)][int(self_loops) :]
        out = np.empty((n, self.n_models))
        alpha = np.tile(self.log_start, n) + log_b[0]
        new, moved = np.empty_like(alpha), np.empty_like(alpha)
        active = n
        for t in range(len(log_b)):
            if t:
                size = active * k
                a, step = alpha[:size], new[:size]
                if self_loops:
                    np.add(a, bands[0][:size], out=step)
                else:
                    step.fill(-np.inf)
                for dst, src, band in moves:
                    shifted = moved[:size][dst]
                    np.add(a[src], band[:size][src], out=shifted)
                    np.logaddexp(step[dst], shifted, out=step[dst])
                np.add(step, log_b[t, :size], out=step)
                alpha, new = new, alpha
            if remaining[active - 1] == t + 1:  # rows whose sequence ends at frame t: read them now
                still = active - 1
                while still and remaining[still - 1] == t + 1:
                    still -= 1
                ended = alpha[still * k : active * k].reshape(active - still, k)
                out[order[still:active]] = self._end_sums(ended)
                active = still
                if not active:
                    break
        return out

    def _end_sums(self, alpha: np.ndarray) -> np.ndarray:
        """Per row of final log forward variables (rows, K), each model's log-sum over its end states:
        reduceat over [ends[m], bounds[m + 1]) and the gaps between them, whose columns are dropped."""
        edges = np.stack([self.ends, self.bounds[1:]], axis=1).ravel()[:-1]
        return np.logaddexp.reduceat(alpha, edges, axis=1)[:, ::2]


def _split(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """p = mantissa * 2^exponent as the kernel holds it: mantissas in [0.5, 1), integer exponents
    as float64, -inf for p = 0 (so that a zero outranks no real term)."""
    mantissa, exponent = np.frexp(p)
    exponent = np.where(p == 0, -np.inf, exponent.astype(float))
    return np.ascontiguousarray(mantissa), np.ascontiguousarray(exponent)


def _destination(offset: int) -> slice:
    """Positions of the flat run of states that the band A[i, i + offset] leads to."""
    return slice(offset, None) if offset >= 0 else slice(None, offset)


def _source(offset: int) -> slice:
    """Positions of the flat run of states that leave along the band A[i, i + offset]."""
    return slice(None, -offset) if offset > 0 else slice(-offset, None)
