"""One Gaussian HMM as plain, immutable numpy arrays.

The memory never keeps hmmlearn objects: it keeps these frozen parameter sets, which are
cheap to share between copies of a memory, exact to save, and what the batched forward pass
stacks. Covariances are always stored as full matrices so one code path scores every
covariance type.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

#: Tolerance for "rows sum to 1", as loose as hmmlearn's own ``np.allclose`` check.
STOCHASTIC_ATOL = 1e-8


def _frozen(array: np.ndarray) -> np.ndarray:
    out = np.array(array, dtype=np.float64, copy=True)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class GaussianHmm:
    """startprob (S,), transmat (S, S), means (S, D), covars (S, D, D); validated on creation."""

    startprob: np.ndarray
    transmat: np.ndarray
    means: np.ndarray
    covars: np.ndarray

    def __post_init__(self) -> None:
        for name in ("startprob", "transmat", "means", "covars"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        s = self.startprob.shape[0] if self.startprob.ndim == 1 else -1
        d = self.means.shape[1] if self.means.ndim == 2 else -1
        expected = {
            "startprob": (s,),
            "transmat": (s, s),
            "means": (s, d),
            "covars": (s, d, d),
        }
        for name, shape in expected.items():
            value = getattr(self, name)
            if s < 1 or d < 1 or value.shape != shape:
                raise ValueError(f"{name} must have shape {shape} (n_states>=1, n_dims>=1), got {value.shape}")
            if not np.isfinite(value).all():
                raise ValueError(f"{name} must be finite")
        for name in ("startprob", "transmat"):
            value = getattr(self, name)
            if (value < 0).any() or not np.allclose(value.sum(axis=-1), 1.0, rtol=0, atol=STOCHASTIC_ATOL):
                raise ValueError(f"{name} must be non-negative and sum to 1 along its last axis")
        if not np.allclose(self.covars, np.swapaxes(self.covars, 1, 2)):
            raise ValueError("covars must be symmetric")
        try:
            np.linalg.cholesky(self.covars)
        except np.linalg.LinAlgError as exc:
            raise ValueError("covars must be positive definite") from exc

    @property
    def n_states(self) -> int:
        return self.startprob.shape[0]

    @property
    def n_dims(self) -> int:
        return self.means.shape[1]

    def sample(self, length: int, rng: np.random.Generator) -> np.ndarray:
        """Draw one (length, D) observation sequence; the pseudo-distance of eq. 8 needs these."""
        chol = np.linalg.cholesky(self.covars)
        cum_trans = np.cumsum(self.transmat, axis=1).tolist()  # lists: bisect beats numpy per step
        uniforms = rng.random(length).tolist()
        last = self.n_states - 1
        state = min(bisect.bisect_right(np.cumsum(self.startprob).tolist(), uniforms[0]), last)
        states = [state]
        for u in uniforms[1:]:
            state = min(bisect.bisect_right(cum_trans[state], u), last)
            states.append(state)
        noise = rng.standard_normal((length, self.n_dims))
        return self.means[states] + np.einsum("tde,te->td", chol[states], noise)
