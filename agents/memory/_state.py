"""The memory's whole state as immutable values: exemplars, prototypes and concepts.

WM and LTM (eqs. 1-2) are tuples of elements; each element carries the effect of its concept,
so c^W and c^L (eqs. 4-5) are read off directly and the set of concepts Q (eq. 3) is the
tuple of effects in the order they were first seen. Because nothing here is ever mutated, a
copy of a memory is one reference: a background consolidation can work on a snapshot while
the original keeps serving recognitions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cil.agents.memory._model import GaussianHmm
from cil.agents.memory.params import MemoryParams


@dataclass(frozen=True, eq=False)
class Element:
    """One HMM in WM (exemplar) or LTM (prototype) with the sequences it encodes."""

    id: int
    effect: str
    model: GaussianHmm
    members: tuple[np.ndarray, ...]  # read-only (T_i, D) arrays, newest last
    ll_min: float  # minimum member log-likelihood, in the units of params.ll_min_mode
    n_seen: int  # demonstrations ever encoded here (members may have been capped)

    @property
    def mean_length(self) -> int:
        return max(1, round(float(np.mean([len(m) for m in self.members]))))


@dataclass(frozen=True)
class MemoryState:
    params: MemoryParams
    seed: int
    concepts: tuple[str, ...] = ()
    wm: tuple[Element, ...] = ()
    ltm: tuple[Element, ...] = ()
    next_id: int = 0
    n_dims: int | None = None

    def concept_wm(self, effect: str) -> tuple[Element, ...]:
        return tuple(e for e in self.wm if e.effect == effect)

    def concept_ltm(self, effect: str) -> tuple[Element, ...]:
        return tuple(e for e in self.ltm if e.effect == effect)
