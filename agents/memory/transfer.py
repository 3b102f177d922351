"""Knowledge transfer between memories: the concept document and how an import merges.

The paper argues for abstraction by "quick knowledge transfer from an agent to another agent"
but never builds it. A memory exports its concepts as one JSON document (format below); another
memory imports it. The document is versioned and self-contained: a client in any language can
read or write it with a JSON and a base64 library.

Document, version 1::

    {"format": "cil-concepts", "version": 1,
     "n_dims": 4,                                  # D of every model
     "joints": ["RShoulderPitch", ...] | null,      # names of the D columns, when the robot knows them
     "covariance_type": "diag", "ll_min_mode": "per_frame",
     "concepts": [{"effect": "angry",
                   "prototypes": [ELEMENT, ...],    # LTM, in LTM order
                   "exemplars":  [ELEMENT, ...]}]}  # WM, in WM order

    ELEMENT = {"startprob": NDArray (S,), "transmat": NDArray (S, S), "means": NDArray (S, D),
               "covars": NDArray (S, D, D), "ll_min": float, "members": int, "n_seen": int,
               "mean_length": int, "sequences": [NDArray (T_k, D), ...] | null,
               "summary": SUMMARY | null}            # optional; null or absent: none

    SUMMARY = {"frames": int,                        # frames of all the element's members
               "frame_mean": NDArray (D,), "frame_var": NDArray (D,),   # their mean and variance
               "spread": NDArray (D,) | null}        # variance of the members' mean frames (>= 2 members)

``NDArray`` is the wire format's array object (``runtime.wire``: dtype, shape, base64 of the
little-endian C-order bytes); covariances are always full matrices. ``members`` is how many
sequences the element encodes, ``n_seen`` how many demonstrations it ever absorbed.

A prototype's member sequences travel only when asked (``include_sequences``); an exemplar always
carries its one sequence: it is the demonstration itself, smaller than its HMM, and whether recall
consults the exemplar (``recall_scope``: does another concept's prototype explain it, and does one
of its own?) is decided on it. A pseudo-member drawn from an exemplar's HMM is noisier than the
demonstration, no rival explains it, and a mislabelled exemplar the exporter left out of recall
came back in the importer's (6 of 8 synthetic folds with 20 % wrong labels answered differently).
Retraining a prototype needs member
sequences, so an element imported without them gets ``members`` *pseudo-members* drawn from its
own HMM (of ``mean_length`` frames, seeded by the importing memory's seed and the element's new
id): the element keeps its exact HMM and ll_min until it absorbs a demonstration, and then is
retrained on the pseudo-members plus the new one. tests/test_memory_transfer.py measures that
such a prototype absorbs a later demonstration and still recognises the test fold. Pseudo-members
show neither how the teacher's repeats spread (recall's weighing of the dimensions) nor the
variance of the frames (the variance floor), so such an element travels with its members'
``summary`` and the importing memory reads those figures instead (``MemberSummary``): a memory
that imports a whole document without sequences recognises with the exporter's scores, until it
retrains an imported element. A document with sequences carries a summary only for an element
that had one (knowledge imported without sequences, passed on); the sequences are the members'
figures otherwise.

Importing merges. A concept the memory does not know is added as it is. For a concept both
know, an imported element the memory already holds exactly (the same knowledge come back by
another route: nao1's concept reaching nao3 directly and through nao2) is skipped; the other
imported prototypes join the local ones in LTM, the imported exemplars join WM, and the
concept's prototypes go through the memory's redundant-prototype merge (``merge_tolerance``),
so two copies of one gesture's prototype end as one; the exemplars wait for the concept's next
consolidation like any exemplar. Running the full clustering (eqs. 8-10) right after an import
was measured too and over-merged: two memories each taught half of one fold, merged that way,
kept one prototype of love's three gestures and recognised 89 % of the test fold (100 % with
the merge rule). With ``merge_tolerance = None`` copies stay apart until clustering joins them.
A document of another
format, version, dimension or joint set, with a non-finite or invalid number, or larger than
the limits below is refused with ValueError before anything changes.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydantic import ValidationError

from cil.agents.memory._input import as_effect, as_sequence
from cil.agents.memory._model import GaussianHmm
from cil.agents.memory._state import Element, MemberSummary, MemoryState
from cil.runtime.wire import NDArray

FORMAT = "cil-concepts"
VERSION = 1
_MODEL_ARRAYS = ("startprob", "transmat", "means", "covars")

#: Largest document accepted, in bytes of JSON (a 9-prototype memory with its sequences is ~1.5 MB).
MAX_DOCUMENT_BYTES = 32 * 1024 * 1024
#: Largest number of concepts, and of elements (prototypes + exemplars) in all, in one document.
MAX_CONCEPTS = 256
MAX_ELEMENTS = 4096
#: Largest number of HMM states, and of frames of one (pseudo-)member sequence.
MAX_STATES = 256
MAX_FRAMES = 100_000


@dataclass(frozen=True)
class ImportedElement:
    """One prototype or exemplar read from a document, not yet part of any memory."""

    effect: str
    prototype: bool
    model: GaussianHmm
    ll_min: float
    members: int
    n_seen: int
    mean_length: int
    sequences: tuple[np.ndarray, ...] | None
    summary: MemberSummary | None


@dataclass(frozen=True)
class ConceptDocument:
    """A validated document: what every field means is in the module docstring."""

    n_dims: int
    joints: tuple[str, ...] | None
    covariance_type: str
    ll_min_mode: str
    effects: tuple[str, ...]
    elements: tuple[ImportedElement, ...]


# ---------------------------------------------------------------------------- export

def _encode(array: np.ndarray) -> dict:
    return NDArray.from_numpy(np.asarray(array, dtype=np.float64)).model_dump(mode="json")


def _element_doc(e: Element, sequences: bool) -> dict:
    doc = {name: _encode(getattr(e.model, name)) for name in _MODEL_ARRAYS}
    summary = e.summary if e.summary is not None or sequences else MemberSummary.of(e.members)
    doc.update(ll_min=float(e.ll_min), members=len(e.members), n_seen=e.n_seen, mean_length=e.mean_length,
               sequences=[_encode(m) for m in e.members] if sequences else None,
               summary=None if summary is None else _summary_doc(summary))
    return doc


def _summary_doc(summary: MemberSummary) -> dict:
    return {"frames": summary.frames, "frame_mean": _encode(summary.frame_mean),
            "frame_var": _encode(summary.frame_var),
            "spread": None if summary.spread is None else _encode(summary.spread)}


def export_document(state: MemoryState, *, effects: Sequence[str] | None = None,
                    joints: Sequence[str] | None = None, include_sequences: bool = False) -> dict:
    """The JSON-ready document of ``state``'s concepts (all, or those of ``effects``)."""
    chosen = tuple(state.concepts) if effects is None else tuple(as_effect(e) for e in effects)
    unknown = [e for e in chosen if e not in state.concepts]
    if unknown:
        raise ValueError(f"unknown effects {unknown}; this memory knows {list(state.concepts)}")
    if joints is not None and state.n_dims is not None and len(joints) != state.n_dims:
        raise ValueError(f"joints names {len(joints)} columns, the memory's models have D={state.n_dims}")
    return {
        "format": FORMAT,
        "version": VERSION,
        "n_dims": state.n_dims,
        "joints": list(joints) if joints is not None else None,
        "covariance_type": state.params.covariance_type,
        "ll_min_mode": state.params.ll_min_mode,
        "concepts": [
            {"effect": c,
             "prototypes": [_element_doc(e, include_sequences) for e in state.concept_ltm(c)],
             "exemplars": [_element_doc(e, True) for e in state.concept_wm(c)]}
            for c in chosen
        ],
    }


# ---------------------------------------------------------------------------- reading

def _field(mapping: object, name: str, where: str) -> object:
    if not isinstance(mapping, dict) or name not in mapping:
        raise ValueError(f"{where}: missing field {name!r}")
    return mapping[name]


def _int(value: object, where: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"{where} must be an int in [{low}, {high}], got {value!r}")
    return value


def _array(value: object, where: str) -> np.ndarray:
    try:
        array = NDArray.model_validate(value).to_numpy().astype(np.float64)
    except (ValidationError, ValueError, TypeError) as exc:
        raise ValueError(f"{where}: not a wire-format array: {exc}") from exc
    if not np.isfinite(array).all():
        raise ValueError(f"{where} must be finite, got NaN or inf")
    return array


def _read_element(doc: object, effect: str, prototype: bool, n_dims: int, where: str) -> ImportedElement:
    arrays = {name: _array(_field(doc, name, where), f"{where}.{name}") for name in _MODEL_ARRAYS}
    if arrays["startprob"].ndim != 1 or not 1 <= len(arrays["startprob"]) <= MAX_STATES:
        raise ValueError(f"{where}.startprob must have 1 to {MAX_STATES} states, got shape "
                         f"{list(arrays['startprob'].shape)}")
    try:
        model = GaussianHmm(**arrays)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from exc
    if model.n_dims != n_dims:
        raise ValueError(f"{where}.means has D={model.n_dims} columns, the document says n_dims={n_dims}")
    ll_min = _field(doc, "ll_min", where)
    if isinstance(ll_min, bool) or not isinstance(ll_min, (int, float)) or not np.isfinite(ll_min):
        raise ValueError(f"{where}.ll_min must be a finite number, got {ll_min!r}")
    members = _int(_field(doc, "members", where), f"{where}.members", 1, MAX_ELEMENTS)
    n_seen = _int(_field(doc, "n_seen", where), f"{where}.n_seen", 1, 2**31)
    mean_length = _int(_field(doc, "mean_length", where), f"{where}.mean_length", 1, MAX_FRAMES)
    raw = doc.get("sequences") if isinstance(doc, dict) else None
    sequences = None
    if raw is not None:
        if not isinstance(raw, list) or not raw or len(raw) > MAX_ELEMENTS:
            raise ValueError(f"{where}.sequences must be null or a non-empty list of arrays")
        sequences = tuple(as_sequence(_array(s, f"{where}.sequences[{k}]"), n_dims, f"{where}.sequences[{k}]")
                          for k, s in enumerate(raw))
        if any(len(s) > MAX_FRAMES for s in sequences):
            raise ValueError(f"{where}.sequences: a sequence is longer than {MAX_FRAMES} frames")
    raw = doc.get("summary") if isinstance(doc, dict) else None
    summary = None if raw is None else _read_summary(raw, n_dims, f"{where}.summary")
    return ImportedElement(effect, prototype, model, float(ll_min), members, n_seen, mean_length, sequences, summary)


def _read_summary(doc: object, n_dims: int, where: str) -> MemberSummary:
    fields = [_field(doc, name, where) for name in ("frames", "frame_mean", "frame_var", "spread")]
    fields[1:] = [None if value is None else _array(value, f"{where}.{name}")
                  for name, value in zip(("frame_mean", "frame_var", "spread"), fields[1:])]
    try:
        return MemberSummary.checked(*fields, n_dims=n_dims)
    except ValueError as exc:
        raise ValueError(f"{where}.{exc}") from exc


def read_document(doc: object) -> ConceptDocument:
    """Validate a document (a mapping, or its JSON as str/bytes); ValueError names the field."""
    if isinstance(doc, (str, bytes, bytearray)):
        if len(doc) > MAX_DOCUMENT_BYTES:
            raise ValueError(f"document is {len(doc)} bytes, larger than the limit of {MAX_DOCUMENT_BYTES}")
        try:
            doc = json.loads(doc)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"document is not JSON: {exc}") from exc
    if _field(doc, "format", "document") != FORMAT:
        raise ValueError(f"document.format must be {FORMAT!r}, got {doc['format']!r}")
    if _field(doc, "version", "document") != VERSION:
        raise ValueError(f"document.version {doc['version']!r} is not supported; this build reads version {VERSION}")
    concepts = _field(doc, "concepts", "document")
    if not isinstance(concepts, list) or len(concepts) > MAX_CONCEPTS:
        raise ValueError(f"document.concepts must be a list of at most {MAX_CONCEPTS} concepts")
    n_dims = doc.get("n_dims")
    if not concepts:
        return ConceptDocument(0, None, "", "", (), ())
    n_dims = _int(n_dims, "document.n_dims", 1, 1024)
    joints = doc.get("joints")
    if joints is not None:
        if not isinstance(joints, list) or len(joints) != n_dims or not all(isinstance(j, str) for j in joints):
            raise ValueError(f"document.joints must be null or {n_dims} names, got {joints!r}")
        joints = tuple(joints)
    n_elements = sum(len(c.get("prototypes") or []) + len(c.get("exemplars") or [])
                     for c in concepts if isinstance(c, dict))
    if n_elements > MAX_ELEMENTS:
        raise ValueError(f"document holds {n_elements} elements, more than the limit of {MAX_ELEMENTS}")
    effects, elements = [], []
    for i, concept in enumerate(concepts):
        where = f"document.concepts[{i}]"
        try:
            effect = as_effect(_field(concept, "effect", where))
        except ValueError as exc:
            raise ValueError(f"{where}.effect: {exc}") from exc
        if effect in effects:
            raise ValueError(f"{where}.effect {effect!r} appears twice")
        effects.append(effect)
        found = 0
        for kind in ("prototypes", "exemplars"):
            items = _field(concept, kind, where)
            if not isinstance(items, list):
                raise ValueError(f"{where}.{kind} must be a list")
            for k, item in enumerate(items):
                elements.append(_read_element(item, effect, kind == "prototypes", n_dims, f"{where}.{kind}[{k}]"))
            found += len(items)
        if not found:
            raise ValueError(f"{where} ({effect!r}) has no prototype and no exemplar")
    return ConceptDocument(n_dims, joints, str(doc.get("covariance_type", "")), str(doc.get("ll_min_mode", "")),
                           tuple(effects), tuple(elements))


# ---------------------------------------------------------------------------- import

def check_compatible(document: ConceptDocument, state: MemoryState, joints: Sequence[str] | None) -> None:
    """Refuse a document whose models cannot live beside this memory's."""
    if not document.effects:
        return
    if state.n_dims is not None and document.n_dims != state.n_dims:
        raise ValueError(f"document has D={document.n_dims} dimensions, this memory's models have D={state.n_dims}")
    if joints is not None and document.joints is not None and tuple(joints) != document.joints:
        raise ValueError(f"document's joints {list(document.joints)} are not this robot's {list(joints)}")
    if document.ll_min_mode and document.ll_min_mode != state.params.ll_min_mode:
        raise ValueError(f"document's ll_min is {document.ll_min_mode!r}, this memory compares "
                         f"{state.params.ll_min_mode!r} (params ll_min_mode)")


def pseudo_members(imported: ImportedElement, seed: int, element_id: int, max_members: int) -> tuple[np.ndarray, ...]:
    """Member sequences an element imported without its own: drawn from its HMM (module docstring)."""
    rng = np.random.default_rng([seed, element_id, 0x7EA])
    count = min(imported.members, max_members)
    out = []
    for _ in range(count):
        sample = imported.model.sample(imported.mean_length, rng)
        sample.flags.writeable = False
        out.append(sample)
    return tuple(out)


def as_element(imported: ImportedElement, element_id: int, seed: int, max_members: int) -> Element:
    members = imported.sequences or pseudo_members(imported, seed, element_id, max_members)
    return Element(id=element_id, effect=imported.effect, model=imported.model, members=members[-max_members:],
                   ll_min=imported.ll_min, n_seen=imported.n_seen, summary=imported.summary)


def already_known(imported: ImportedElement, local: Sequence[Element]) -> bool:
    """True when ``local`` holds exactly this element already (the same knowledge that came back
    by another route, e.g. nao1's concept reaching nao3 directly and through nao2)."""
    return any(e.effect == imported.effect and e.ll_min == imported.ll_min
               and all(np.array_equal(getattr(e.model, n), getattr(imported.model, n)) for n in _MODEL_ARRAYS)
               for e in local)
