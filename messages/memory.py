"""The concept memory's messages: scores, its state, episode reports, and its services' requests and replies."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from cil.messages.perception import EffectLabel
from cil.runtime.schemas import Message, Namespace
from cil.runtime.wire import NDArray


class RecognitionScore(Message):
    """The paper's score: a demonstration recognised before it is learned (+1 / -1)."""

    demo_id: str
    episode: str = "default"
    predicted: str | None
    effect: str | None
    score: Literal[-1, 0, 1] = Field(description="+1 right, -1 wrong, 0 when the effect is unknown")
    log_likelihood: float | None
    learned: bool
    outcome: str = Field(default="", description="what learning did: new concept, absorbed, ...")


class ConceptState(Message):
    effect: str
    exemplars: int
    prototypes: int


class MemoryState(Message):
    """Published after every change of the memory."""

    demonstrations: int
    wm_size: int
    ltm_size: int
    concepts: tuple[ConceptState, ...]
    c_w: tuple[str, ...] = Field(description="concept (effect) of each exemplar, WM order")
    c_l: tuple[str, ...] = Field(description="concept (effect) of each prototype, LTM order")
    last_event: str
    consolidating: bool


class RegenerationResult(Message):
    """The robot performed a motion generated for ``effect``; did the third agent react so?"""

    episode: str
    effect: str
    command_id: str
    produced: str | None
    success: bool


class EpisodeReport(Message):
    """The memory at the end of an episode, after regeneration: what evaluation reads."""

    episode: str
    demonstrations: int
    wm_size: int
    ltm_size: int
    prototypes_per_effect: dict[str, int]
    prototype_effects: tuple[str, ...] = Field(description="effect of each prototype, row order of distances")
    prototype_distances: NDArray = Field(description="(P, P) symmetric pseudo-distances between prototypes")
    regeneration: tuple[RegenerationResult, ...]


class RecognizeRequest(Message):
    sequence: NDArray


class RecognizeReply(Message):
    effect: str | None
    log_likelihood: float | None


class GenerateRequest(Message):
    effect: EffectLabel


class GenerateReply(Message):
    effect: str
    rate_hz: float
    joints: tuple[str, ...]
    positions: NDArray


class SnapshotReply(Message):
    state: MemoryState
    path: str = Field(description="where the snapshot on disk is")


class ExportRequest(Message):
    """Ask a memory for its concepts (knowledge transfer to another robot)."""

    effects: tuple[EffectLabel, ...] | None = Field(default=None, max_length=256,
                                                    description="concepts to export; default every one")
    sequences: bool = Field(default=False, description="include every prototype's member sequences (larger; an "
                            "importer otherwise samples pseudo-members from its HMM to retrain it); an exemplar "
                            "always carries its one sequence")


class ExportReply(Message):
    document: dict[str, Any] = Field(description="concept document: format 'cil-concepts', version 1, per concept "
                                     "its prototypes and exemplars as HMM parameters (docs/memory.md#transfer)")
    prototypes_per_effect: dict[str, int] = Field(description="what the document holds, per concept")


class ImportRequest(Message):
    """Merge concepts into a memory: a document, or the namespace of a robot to fetch them from."""

    document: dict[str, Any] | None = Field(default=None, description="a concept document (ExportReply.document)")
    source: Namespace | None = Field(default=None, description="fetch the document from <source>/memory/export")
    effects: tuple[EffectLabel, ...] | None = Field(default=None, max_length=256,
                                                    description="with source: only these concepts")
    sequences: bool = Field(default=False, description="with source: ask for member sequences too")

    @model_validator(mode="after")
    def _one_origin(self) -> "ImportRequest":
        if (self.document is None) == (self.source is None):
            raise ValueError("give exactly one of document and source")
        return self


class ImportReply(Message):
    """What an import merged: concepts added and merged, prototypes per concept before and after."""

    source: str | None = Field(description="namespace the document came from (None: sent in the request)")
    added: tuple[str, ...] = Field(description="concepts the memory did not know")
    merged: tuple[str, ...] = Field(description="concepts both knew, merged with the local ones")
    prototypes_imported: int
    exemplars_imported: int
    duplicates: int = Field(description="elements the memory already held exactly, skipped")
    prototypes_before: dict[str, int]
    prototypes_after: dict[str, int]
    wm_size: int
    ltm_size: int
