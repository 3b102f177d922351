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
class MemberSummary:
    """What the memory reads of an element's member sequences besides retraining on them.

    Recall weighs the dimensions by the spread of the prototypes' members' mean frames, and the
    variance floor is a share of the variance of every frame the memory holds. An element
    imported without its sequences (``transfer``) holds pseudo-members drawn from its HMM, which
    show neither; it carries its own members' figures instead, so it is recalled, and sets the
    floor, as it was where it was learned, until it is retrained.
    """

    frames: int  # frames of all members
    frame_mean: np.ndarray  # (D,) their mean
    frame_var: np.ndarray  # (D,) their variance (population)
    spread: np.ndarray | None  # (D,) variance of the members' mean frames; None with one member

    @classmethod
    def checked(cls, frames: object, frame_mean: object, frame_var: object, spread: object,
                n_dims: int) -> "MemberSummary":
        """A summary read from a file or a document: ValueError names the field that is wrong."""
        if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
            raise ValueError(f"frames must be an int >= 1, got {frames!r}")
        vectors = {}
        for name, value in (("frame_mean", frame_mean), ("frame_var", frame_var), ("spread", spread)):
            if value is None and name == "spread":
                vectors[name] = None
                continue
            vectors[name] = vector = np.asarray(value, dtype=np.float64)
            if vector.shape != (n_dims,) or not np.isfinite(vector).all():
                raise ValueError(f"{name} must be {n_dims} finite numbers, got shape {list(vector.shape)}")
            if name != "frame_mean" and (vector < 0).any():
                raise ValueError(f"{name} is a variance: it must be >= 0")
        return cls(int(frames), vectors["frame_mean"], vectors["frame_var"], vectors["spread"])

    @classmethod
    def of(cls, members: tuple[np.ndarray, ...]) -> "MemberSummary":
        frames = np.concatenate(members)
        return cls(len(frames), frames.mean(axis=0), frames.var(axis=0), mean_frame_spread(members))


def mean_frame_spread(members: tuple[np.ndarray, ...]) -> np.ndarray | None:
    """The variance of the members' mean frames, how far repeats of one motion differ; None with one member."""
    return np.var([m.mean(axis=0) for m in members], axis=0) if len(members) >= 2 else None


@dataclass(frozen=True, eq=False)
class Element:
    """One HMM in WM (exemplar) or LTM (prototype) with the sequences it encodes."""

    id: int
    effect: str
    model: GaussianHmm
    members: tuple[np.ndarray, ...]  # read-only (T_i, D) arrays, newest last
    ll_min: float  # minimum member log-likelihood, in the units of params.ll_min_mode
    n_seen: int  # demonstrations ever encoded here (members may have been capped)
    #: the members' figures when ``members`` are pseudo-members (imported without sequences); else None
    summary: MemberSummary | None = None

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
