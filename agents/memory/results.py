"""What the memory reports back: outcomes of observe, consolidation and recognition.

Plain frozen dataclasses, so callers (the runtime agent, the experiment, tests) can log them,
compare them and send them across processes without touching the memory itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

#: What observe did with a demonstration (Fig. 3's three branches).
Outcome = Literal["new_concept", "absorbed", "new_exemplar"]


@dataclass(frozen=True)
class ClusterOutcome:
    """One complete-link cluster of a concept's HMMs (ids are stable element ids)."""

    exemplar_ids: tuple[int, ...]
    prototype_ids: tuple[int, ...]  # the prototypes it joined (none when its exemplars formed one apart)
    formed: bool  # passed the minimum-elements rule and became one prototype
    prototype_id: int | None  # id of the prototype it became (None when it stayed as it was)


@dataclass(frozen=True)
class ConsolidationResult:
    """One run of clustering over a concept's exemplars and prototypes (eqs. 8-10)."""

    effect: str
    element_ids: tuple[int, ...]  # order of the rows of ``distances``
    distances: np.ndarray  # symmetric pseudo-distances, eq. 9
    cutoff: float  # eq. 10
    clusters: tuple[ClusterOutcome, ...]
    merged: tuple[tuple[int, int], ...] = ()  # (kept id, merged id) of redundant prototype pairs

    @property
    def formed(self) -> tuple[ClusterOutcome, ...]:
        return tuple(c for c in self.clusters if c.formed)


@dataclass(frozen=True)
class ObserveResult:
    """What one demonstration did to the memory."""

    effect: str
    outcome: Outcome
    element_id: int  # the new exemplar, or the prototype that absorbed the demonstration
    prototype_index: int | None  # LTM index of the absorbing prototype (outcome "absorbed")
    log_likelihood: float | None  # winning prototype's score in ll_min units (None: no prototype)
    ll_min: float | None  # that prototype's ll_min before the demonstration
    consolidation: ConsolidationResult | None  # when the new exemplar pushed WM past Num_th


@dataclass(frozen=True)
class Recognition:
    """Recall (III-B): the concept of the most probable HMM, or None on an empty memory."""

    effect: str | None
    log_likelihood: float  # log P(x | winner), over the paths recall_end allows; -inf when nothing could score x
    element_id: int | None
    is_prototype: bool
    scores: dict[str, float]  # best log-likelihood per known effect


@dataclass(frozen=True)
class PrototypeDistances:
    """Symmetric pseudo-distances among all LTM prototypes, for classical MDS (Fig. 5)."""

    ids: tuple[int, ...]
    effects: tuple[str, ...]
    distances: np.ndarray


@dataclass(frozen=True)
class ImportResult:
    """What an import merged (ConceptMemory.import_concepts)."""

    added: tuple[str, ...]  # concepts this memory did not know, added as they were
    merged: tuple[str, ...]  # concepts both knew that got new elements, merged with the local ones
    prototypes_imported: int
    exemplars_imported: int
    duplicates: int  # elements this memory already held exactly (e.g. a copy that came back): skipped
    prototypes_before: dict[str, int]  # per concept, before the import
    prototypes_after: dict[str, int]
