"""Pseudo-distances between HMMs: eq. 8 (Juang & Rabiner 1985) and its symmetric form, eq. 9.

D(l1, l2) = (1/T) [log P(x1 | l1) - log P(x1 | l2)] with x1 sampled from l1. Every sample is
scored against all models by the batched forward pass, all N * n_samples samples in one pass
(``ModelBank.log_likelihoods``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cil.agents.memory._forward import ModelBank
from cil.agents.memory._model import GaussianHmm


def pseudo_distances(
    models: Sequence[GaussianHmm],
    lengths: Sequence[int],
    n_samples: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """(N, N) matrix with entry [i, j] = D(lambda_i, lambda_j), averaged over n_samples draws.

    ``lengths[i]`` is the length T of the sequences drawn from model i.
    """
    if len(models) != len(lengths):
        raise ValueError(f"lengths has {len(lengths)} entries, expected one per model ({len(models)})")
    samples = [model.sample(int(length), rng) for model, length in zip(models, lengths) for _ in range(n_samples)]
    lls = ModelBank.stack(models).log_likelihoods(samples).reshape(len(models), n_samples, len(models))
    out = np.zeros((len(models), len(models)))
    for i, length in enumerate(lengths):
        for ll in lls[i]:
            out[i] += (ll[i] - ll) / length
    return out / n_samples


def symmetric(distances: np.ndarray) -> np.ndarray:
    """Eq. 9: D_s = (D(l1, l2) + D(l2, l1)) / 2, zero on the diagonal and never negative.

    Eq. 8 estimates a divergence rate, which is >= 0; a negative average can only come from
    sampling noise between near-identical models, so it is read as 0 (identical).
    """
    sym = np.maximum((distances + distances.T) / 2.0, 0.0)
    np.fill_diagonal(sym, 0.0)
    return sym
