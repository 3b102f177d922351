"""Concept memory of the paper (section III): HMM exemplars in WM, prototypes in LTM, concepts by effect.

Pure and synchronous: no Zenoh, no Rerun. The runtime agent wraps :class:`ConceptMemory`;
``experiment.run`` runs the paper's offline 5-fold evaluation on it.
"""

from cil.agents.memory.memory import ConceptMemory
from cil.agents.memory.params import MemoryParams
from cil.agents.memory.results import (
    ClusterOutcome,
    ConsolidationResult,
    ImportResult,
    ObserveResult,
    PrototypeDistances,
    Recognition,
)

__all__ = [
    "ClusterOutcome",
    "ConceptMemory",
    "ConsolidationResult",
    "ImportResult",
    "MemoryParams",
    "ObserveResult",
    "PrototypeDistances",
    "Recognition",
]
