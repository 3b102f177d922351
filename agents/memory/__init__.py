"""Concept memory of the paper (section III): HMM exemplars in WM, prototypes in LTM, concepts by effect.

Pure and synchronous: no Zenoh, no Rerun. The runtime agent wraps :class:`ConceptMemory`;
``experiment.run`` runs the paper's offline 5-fold evaluation on it.

The names below are imported on first use (PEP 562), not with the package: the memory agent's
params and its intake are read by a config check, which must not load hmmlearn and scipy.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ConceptMemory": "cil.agents.memory.memory",
    "MemoryParams": "cil.agents.memory.params",
    "ClusterOutcome": "cil.agents.memory.results",
    "ConsolidationResult": "cil.agents.memory.results",
    "ImportResult": "cil.agents.memory.results",
    "ObserveResult": "cil.agents.memory.results",
    "PrototypeDistances": "cil.agents.memory.results",
    "Recognition": "cil.agents.memory.results",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
