"""ConceptMemory: the learning and recall phases of section III as one synchronous object.

Learning (III-A, Fig. 3): a demonstration with an unseen effect becomes an exemplar and a
new concept (New_W, New_C); otherwise the concept's most probable prototype (eq. 7) absorbs
it when its score beats that prototype's ll_min, else it becomes a new exemplar, and once
the concept's exemplars exceed Num_th its exemplars and prototypes are clustered (eqs. 8-10)
into new or retrained prototypes. Recall (III-B): the effect of the most probable HMM.

Every change builds a new immutable :class:`MemoryState` and swaps it in at the end, so a
rejected input leaves the memory untouched and :meth:`copy` costs one reference. All
randomness (only eq. 8's sampling) is seeded from the memory's seed and the ids of the HMMs
involved, so the same demonstrations in the same order give the same memory.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from cil.agents.memory import _storage, transfer
from cil.agents.memory._blas import single_blas_thread
from cil.agents.memory._cluster import complete_link_clusters, cutoff, qualifies
from cil.agents.memory._distance import pseudo_distances, symmetric
from cil.agents.memory._forward import ModelBank
from cil.agents.memory._generate import generate_motion
from cil.agents.memory._input import as_effect, as_sequence
from cil.agents.memory._state import Element, MemberSummary, MemoryState, mean_frame_spread
from cil.agents.memory._train import fit_hmm
from cil.agents.memory.params import MemoryParams
from cil.agents.memory.results import (
    ClusterOutcome,
    ConsolidationResult,
    ImportResult,
    ObserveResult,
    PrototypeDistances,
    Recognition,
)


class ConceptMemory:
    """Exemplars in WM, prototypes in LTM, concepts keyed by effect; see the module docstring."""

    def __init__(self, params: MemoryParams | None = None, seed: int = 0) -> None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        self._state = MemoryState(params=params or MemoryParams(), seed=int(seed))
        self._bank: tuple[MemoryState, ModelBank | None, tuple[Element, ...]] | None = None
        self._explains: Explained = {}
        self._spreads: Spreads = {}

    @classmethod
    def _from_state(cls, state: MemoryState) -> "ConceptMemory":
        memory = cls(state.params, state.seed)
        memory._state = state
        return memory

    # ----- views -----

    @property
    def params(self) -> MemoryParams:
        return self._state.params

    @property
    def seed(self) -> int:
        return self._state.seed

    @property
    def wm_size(self) -> int:
        return len(self._state.wm)

    @property
    def ltm_size(self) -> int:
        return len(self._state.ltm)

    @property
    def effects(self) -> tuple[str, ...]:
        """Q (eq. 3): one concept per effect, in the order first seen."""
        return self._state.concepts

    @property
    def n_dims(self) -> int | None:
        """D of every model, fixed by the first demonstration (None while empty)."""
        return self._state.n_dims

    def exemplar_concepts(self) -> tuple[str, ...]:
        """c^W (eq. 4): the effect of WM exemplar m, for each index m."""
        return tuple(e.effect for e in self._state.wm)

    def prototype_concepts(self) -> tuple[str, ...]:
        """c^L (eq. 5): the effect of LTM prototype m, for each index m."""
        return tuple(e.effect for e in self._state.ltm)

    def prototypes_per_effect(self) -> dict[str, int]:
        return {c: len(self._state.concept_ltm(c)) for c in self._state.concepts}

    def exemplars_per_effect(self) -> dict[str, int]:
        return {c: len(self._state.concept_wm(c)) for c in self._state.concepts}

    def snapshot(self) -> dict:
        """JSON-ready summary: per concept its exemplars and prototypes with member counts."""

        def describe(elements: Sequence[Element]) -> list[dict]:
            return [{"id": e.id, "members": len(e.members), "seen": e.n_seen} for e in elements]

        s = self._state
        return {
            "n_dims": s.n_dims,
            "wm_size": len(s.wm),
            "ltm_size": len(s.ltm),
            "concepts": {
                c: {"exemplars": describe(s.concept_wm(c)), "prototypes": describe(s.concept_ltm(c))}
                for c in s.concepts
            },
        }

    def copy(self) -> "ConceptMemory":
        """An independent memory with the same state (O(1): the state is immutable).

        The copy starts from this memory's answers of which prototype explains which exemplar
        (recall's "undisputed" rule): the agent learns each demonstration on a copy.
        """
        memory = self._from_state(self._state)
        memory._explains, memory._spreads = self._explains, self._spreads
        return memory

    # ----- learning (III-A) -----

    @single_blas_thread
    def observe(self, x: object, effect: str, *, consolidate: bool = True) -> ObserveResult:
        """Learn one demonstration ``x`` (T, D) whose perceived effect is ``effect``.

        ``consolidate=False`` skips clustering even past Num_th (for a caller that runs
        :meth:`consolidate` itself, e.g. in a background executor on a :meth:`copy`).
        """
        s = self._state
        x = as_sequence(x, s.n_dims)
        effect = as_effect(effect)
        if effect not in s.concepts:  # New_C(New_W(x))
            element = self._new_element(s.next_id, effect, (x,), n_seen=1)
            self._state = replace(
                s, concepts=s.concepts + (effect,), wm=s.wm + (element,), next_id=s.next_id + 1, n_dims=x.shape[1]
            )
            return ObserveResult(effect, "new_concept", element.id, None, None, None, None)

        indices = [i for i, e in enumerate(s.ltm) if e.effect == effect]
        score = ll_min = None
        if indices:
            lls = ModelBank.stack([s.ltm[i].model for i in indices]).log_likelihood(x)
            best = int(np.argmax(lls))  # eq. 7
            winner_index, winner = indices[best], s.ltm[indices[best]]
            score, ll_min = self._in_ll_min_units(float(lls[best]), len(x)), winner.ll_min
            if score > ll_min:
                absorbed = self._new_element(winner.id, effect, winner.members + (x,), winner.n_seen + 1)
                ltm = s.ltm[:winner_index] + (absorbed,) + s.ltm[winner_index + 1 :]
                self._state = replace(s, ltm=ltm)
                return ObserveResult(effect, "absorbed", winner.id, winner_index, score, ll_min, None)

        element = self._new_element(s.next_id, effect, (x,), n_seen=1)
        # held before clustering: the prototypes it trains take their floor from what the memory
        # holds, this exemplar included, as a later consolidate() (the agent's background one) does
        self._state = replace(s, wm=s.wm + (element,), next_id=s.next_id + 1)
        consolidation = None
        if consolidate and self.needs_consolidation(effect):
            self._state, consolidation = _consolidated(self._state, effect, self._new_element)
        return ObserveResult(effect, "new_exemplar", element.id, None, score, ll_min, consolidation)

    @single_blas_thread
    def consolidate(self, effect: str) -> ConsolidationResult | None:
        """Cluster one concept's exemplars and prototypes now (None: fewer than two HMMs)."""
        effect = as_effect(effect)
        self._require_concept(effect)
        self._state, result = _consolidated(self._state, effect, self._new_element)
        return result

    def needs_consolidation(self, effect: str) -> bool:
        """True when the concept's exemplars exceed Num_th (what observe would cluster on)."""
        return len(self._state.concept_wm(as_effect(effect))) > self._state.params.num_th

    # ----- recall (III-B) -----

    @single_blas_thread
    def recognize(self, x: object) -> Recognition:
        """The effect of the most probable HMM for ``x``; effect None and -inf on an empty memory."""
        s = self._state
        x = as_sequence(x, s.n_dims)
        candidates, bank = self._recall()
        if bank is None:
            return Recognition(None, float("-inf"), None, False, {})
        lls = bank.log_likelihood(x)
        if not np.isfinite(lls).any():  # shorter than every chain: no path reaches a last state
            lls = bank.ending_anywhere().log_likelihood(x)
        best = int(np.argmax(lls))
        scores: dict[str, float] = {}
        for element, ll in zip(candidates, lls):
            scores[element.effect] = max(scores.get(element.effect, float("-inf")), float(ll))
        winner = candidates[best]
        return Recognition(winner.effect, float(lls[best]), winner.id, best < len(s.ltm), scores)

    @property
    def recall_candidates(self) -> tuple[Element, ...]:
        """The HMMs recall consults, LTM first, as ``recall_scope`` picks them."""
        return self._recall()[0]

    def _recall(self) -> tuple[tuple[Element, ...], ModelBank | None]:
        """Recall's candidates and their bank (None: no HMM), built once per state."""
        s = self._state
        if self._bank is None or self._bank[0] is not s:
            recalled, self._explains = _recalled_exemplars(s, self._in_ll_min_units, self._explains)
            candidates = s.ltm + recalled
            last_state = s.params.recall_end == "last_state" and s.params.topology == "left_to_right"
            bank = ModelBank.stack([e.model for e in candidates], last_state_ends=last_state) if candidates else None
            if bank is not None and s.params.recall_weights == "repeat_spread":
                self._spreads = member_spreads(s.ltm, self._spreads)
                scale = repeat_spread_scale(s, self._spreads)
                if scale is not None:
                    bank = bank.weighted(scale)
            self._bank = (s, bank, candidates)
        return self._bank[2], self._bank[1]

    @single_blas_thread
    def generate(self, effect: str, prototype: int | None = None) -> np.ndarray:
        """A smooth (T', D) motion for ``effect`` from one of its prototypes.

        ``prototype`` indexes the concept's prototypes in LTM order; by default the one with
        the most members (the most general). A concept not consolidated yet uses its exemplar
        with the most members instead, so every known effect can be shown.
        """
        effect = as_effect(effect)
        self._require_concept(effect)
        prototypes = self._state.concept_ltm(effect)
        if prototype is not None:
            if not 0 <= prototype < len(prototypes):
                raise ValueError(f"prototype must be in [0, {len(prototypes)}) for effect {effect!r}, got {prototype}")
            chosen = prototypes[prototype]
        else:
            pool = prototypes or self._state.concept_wm(effect)
            chosen = max(pool, key=lambda e: len(e.members))
        return generate_motion(chosen.model, chosen.members, self._state.params.generation_smoothing)

    @single_blas_thread
    def prototype_distances(self) -> PrototypeDistances:
        """Eq. 9 among all LTM prototypes (seeded by their ids), for classical MDS."""
        s = self._state
        if not s.ltm:
            return PrototypeDistances((), (), np.zeros((0, 0)))
        return PrototypeDistances(
            ids=tuple(e.id for e in s.ltm),
            effects=tuple(e.effect for e in s.ltm),
            distances=_distance_matrix(s, s.ltm),
        )

    # ----- persistence -----

    def save(self, path: str | Path) -> Path:
        """Write the memory to one .npz file (format in agents/memory/_storage.py)."""
        return _storage.write(Path(path), self._state)

    @classmethod
    def load(cls, path: str | Path) -> "ConceptMemory":
        """Read a file written by :meth:`save`; damaged or foreign files raise ValueError."""
        return cls._from_state(_storage.read(Path(path)))

    # ----- knowledge transfer (format and merge rules in agents/memory/transfer.py) -----

    def export_concepts(self, effects: Sequence[str] | None = None, *, joints: Sequence[str] | None = None,
                        include_sequences: bool = False) -> dict:
        """The JSON-ready concept document of every concept (or of ``effects``).

        ``joints`` names the D columns (the memory itself does not know them); a prototype's member
        sequences travel only with ``include_sequences`` (its members' summary otherwise), an
        exemplar's one sequence always.
        """
        return transfer.export_document(self._state, effects=effects, joints=joints,
                                        include_sequences=include_sequences)

    @single_blas_thread
    def import_concepts(self, document: object, *, joints: Sequence[str] | None = None) -> ImportResult:
        """Merge a concept document (a mapping or its JSON) into this memory.

        Unknown concepts are added as they are. For a concept both know, elements this memory
        already holds exactly are skipped, the other imported prototypes and exemplars join
        the local ones, and the concept's prototypes go through the redundant-prototype merge
        (two copies of one gesture end as one); the exemplars are clustered at the concept's
        next consolidation, as any exemplar. A document that does not fit (format, version, D,
        ``joints``, limits, non-finite numbers) raises ValueError and leaves the memory unchanged.
        """
        doc = transfer.read_document(document)
        s = self._state
        transfer.check_compatible(doc, s, joints)
        before = self.prototypes_per_effect()
        wm, ltm, next_id = list(s.wm), list(s.ltm), s.next_id
        fresh = [e for e in doc.elements if not transfer.already_known(e, ltm if e.prototype else wm)]
        for imported in fresh:
            element = transfer.as_element(imported, next_id, s.seed, s.params.max_members)
            (ltm if imported.prototype else wm).append(element)
            next_id += 1
        added = tuple(e for e in doc.effects if e not in s.concepts)
        merged = tuple(e for e in doc.effects if e in s.concepts and any(f.effect == e for f in fresh))
        state = replace(s, concepts=s.concepts + added, wm=tuple(wm), ltm=tuple(ltm), next_id=next_id,
                        n_dims=s.n_dims if s.n_dims is not None else (doc.n_dims or None))
        if s.params.merge_tolerance is not None:
            ltm = list(state.ltm)
            for effect in merged:
                ltm, _ = _merge_redundant(ltm, effect, self._new_element, s.params)
            state = replace(state, ltm=tuple(ltm))
        self._state = state
        n_protos = sum(e.prototype for e in fresh)
        return ImportResult(added=added, merged=merged, prototypes_imported=n_protos,
                            exemplars_imported=len(fresh) - n_protos, duplicates=len(doc.elements) - len(fresh),
                            prototypes_before=before, prototypes_after=self.prototypes_per_effect())

    # ----- helpers -----

    def _require_concept(self, effect: str) -> None:
        if effect not in self._state.concepts:
            raise ValueError(f"unknown effect {effect!r}; known: {list(self._state.concepts)}")

    def _in_ll_min_units(self, ll: float, length: int) -> float:
        return ll / length if self._state.params.ll_min_mode == "per_frame" else ll

    def _variance_floor(self, members: Sequence[np.ndarray]) -> np.ndarray | None:
        """The floor per dimension for a model of ``members``; None: ``min_covar`` in input units."""
        p = self._state.params
        if p.covar_floor == "input_units":
            return None
        return p.min_covar * _seen_variance(self._state, members)

    def _new_element(self, element_id: int, effect: str, members: tuple[np.ndarray, ...], n_seen: int) -> Element:
        """Train an HMM on (the newest max_members of) ``members`` and set its ll_min."""
        members = members[-self._state.params.max_members :]
        model = fit_hmm(members, self._state.params, self._variance_floor(members))
        lls = ModelBank.stack([model]).log_likelihoods(members)[:, 0]
        ll_min = min(self._in_ll_min_units(float(ll), len(m)) for ll, m in zip(lls, members))
        return Element(id=element_id, effect=effect, model=model, members=members, ll_min=ll_min, n_seen=n_seen)


def _seen_variance(state: MemoryState, extra: Sequence[np.ndarray]) -> np.ndarray:
    """Each dimension's variance over every sequence the memory holds and ``extra``: the data's own scale.

    A dimension that has not varied yet borrows the largest variance of the others; data that
    never varied at all get a floor far below any value's resolution.
    """
    elements = state.wm + state.ltm
    held = [m for e in elements for m in e.members]
    known = {id(m) for m in held}
    extra = [m for m in extra if id(m) not in known]
    summaries = [e.summary for e in elements if e.summary is not None]
    if summaries:  # pseudo-members stand in for some: their elements' own frames count instead
        own = [m for e in elements if e.summary is None for m in e.members] + extra
        variance, mean = _pooled_variance(summaries + ([MemberSummary.of(tuple(own))] if own else []))
    else:
        frames = np.concatenate(held + extra)
        variance, mean = frames.var(axis=0), None
    if variance.max() > 0:
        return np.where(variance > 0, variance, variance.max())
    mean = frames.mean(axis=0) if mean is None else mean  # every frame is this mean
    return np.full_like(variance, 1e-12 * max(1.0, float(np.mean(mean**2))))


def _pooled_variance(parts: Sequence[MemberSummary]) -> tuple[np.ndarray, np.ndarray]:
    """The variance and mean of the frames of all ``parts`` together, from each part's own."""
    counts = np.array([p.frames for p in parts], dtype=float)[:, None]
    means = np.array([p.frame_mean for p in parts])
    mean = (counts * means).sum(axis=0) / counts.sum()
    variance = (counts * (np.array([p.frame_var for p in parts]) + (means - mean) ** 2)).sum(axis=0) / counts.sum()
    return variance, mean


#: Each prototype's spread of its members' mean frames, per id(prototype): (prototype, spread).
Spreads = dict[int, tuple[Element, np.ndarray]]


def member_spreads(prototypes: Sequence[Element], known: Spreads) -> Spreads:
    """The variance of the mean frames of each prototype's members, for those with two or more,
    in LTM order. Recall is rebuilt after every change of the memory, which changes one or two
    prototypes, so the spreads of the others come from ``known`` (never changed: a copy of the
    memory may start from it on another thread), as ``_recalled_exemplars`` does its answers."""
    out: Spreads = {}
    for prototype in prototypes:
        hit = known.get(id(prototype))
        if hit is None or hit[0] is not prototype:
            spread = _member_spread(prototype)
            if spread is None:
                continue
            hit = (prototype, spread)
        out[id(prototype)] = hit
    return out


def _member_spread(prototype: Element) -> np.ndarray | None:
    """The variance of the member sequences' mean frames; None with one member. Pseudo-members
    (an element imported without its sequences) do not show it: their element's summary does."""
    return prototype.summary.spread if prototype.summary is not None else mean_frame_spread(prototype.members)


def repeat_spread_scale(state: MemoryState, spreads: Spreads | None = None) -> np.ndarray | None:
    """The factor recall multiplies each dimension's variances by (``recall_weights``), or None
    while no prototype has two members (or their repeats agree in every dimension), and for data
    of one dimension, which has no other to be weighed against.

    A teacher does not repeat a motion exactly: on the NAO the elbow is held up to 0.15 rad
    differently each time, an offset that lasts the whole demonstration, where the shoulder,
    which moves most, repeats closely. A diagonal state divides each dimension by its own
    spread, so a dimension that moves little weighs as much as one that moves most, and a test
    demonstration's offsets there cost as much as a different motion. The prototypes measure
    how far repeats differ: for each dimension, the variance of their members' mean frames over
    the variance the memory has seen. A dimension where that share is larger is weaker
    evidence, and its variances are read that many times wider, relative to the others (the
    shares' geometric mean is 1, so a model's total normaliser is unchanged). Both variances
    are in the dimension's own unit, so the factor has none: rescaling a dimension changes
    nothing. Shares below 1/``MAX_WEIGHT_RATIO`` of the largest are raised to it, so a dimension
    whose repeats agree exactly weighs at most that many times another. ``spreads``: the
    prototypes' (``member_spreads``), when the caller keeps them.
    """
    spreads = member_spreads(state.ltm, {}) if spreads is None else spreads
    if not spreads or state.n_dims == 1:
        return None
    share = np.mean([spread for _, spread in spreads.values()], axis=0) / _seen_variance(state, ())
    if not share.max() > 0:
        return None
    share = np.maximum(share, share.max() / MAX_WEIGHT_RATIO)
    return share / np.exp(np.log(share).mean())


#: With ``recall_weights = "repeat_spread"``, no dimension weighs more than this many times another.
MAX_WEIGHT_RATIO = 100.0


#: Whether a prototype explains an exemplar, per (id(exemplar), id(prototype)): (exemplar, prototype, answer).
Explained = dict[tuple[int, int], tuple[Element, Element, bool]]


def _recalled_exemplars(
    state: MemoryState,
    in_units: Callable[[float, int], float],
    known: Explained,
) -> tuple[tuple[Element, ...], Explained]:
    """The exemplars recall consults besides LTM, and the pairs of ``known`` that are still current.

    ``"undisputed"`` leaves out an exemplar that a prototype of *another* concept explains: its
    members score, on the mean, no more than ``dispute_tolerance`` (nats per frame and dimension)
    below that prototype's ll_min. The motion is one the memory already files elsewhere, so its
    own label is most likely a wrong reaction, and as a lone exemplar it would win recall for
    every repeat of that motion. Exemplars no other prototype explains (a concept too young to
    consolidate, a variant of its own) stay, so recall before consolidation works as with
    ``"concept"``. The tolerance is relative to each prototype's own ll_min, so it does not
    depend on the data's units.

    ``"own_or_undisputed"`` (the default) keeps a disputed exemplar when a prototype of its own
    concept explains it too: then the rival's is no evidence of a wrong reaction, only of
    prototypes broad enough to explain both concepts' motions (a model of two leaf outlines, or
    of Trace's step with and without its spike), and the exemplar is the sharper of the models.
    A mislabelled motion is explained by its true concept's prototype and not by those of the
    concept it was filed under, so it is still left out.

    Recall is rebuilt after every change of the memory, and each rebuild would score every
    exemplar's members against every prototype again although one observation changes one or
    two elements. Elements are immutable, so whether a prototype explains an exemplar is
    answered once per pair (keyed by the two objects' ids, which the kept objects hold) and the
    answers for the elements still held are returned; ``known`` itself is never changed, so a
    copy of the memory may start from it on another thread.
    """
    params = state.params
    if params.recall_scope == "ltm":
        return (), {}
    if params.recall_scope == "concept" or not state.ltm:
        return state.wm, {}
    answers: Explained = {}

    def explained(exemplar: Element, prototypes: Sequence[Element]) -> bool:
        """Does any of ``prototypes`` explain ``exemplar``? (each pair answered once, in ``answers``)"""
        pairs = {(id(exemplar), id(p)): p for p in prototypes}
        answers.update((key, known[key]) for key in pairs if key in known)
        unknown = [key for key in pairs if key not in answers]
        if unknown:
            verdicts = _explained_by(state, exemplar, [pairs[key] for key in unknown], in_units)
            answers.update((key, (exemplar, pairs[key], verdict)) for key, verdict in zip(unknown, verdicts))
        return any(answers[key][2] for key in pairs)

    kept = []
    for exemplar in state.wm:
        disputed = explained(exemplar, [p for p in state.ltm if p.effect != exemplar.effect])
        if disputed and params.recall_scope == "own_or_undisputed":
            disputed = not explained(exemplar, [p for p in state.ltm if p.effect == exemplar.effect])
        if not disputed:
            kept.append(exemplar)
    return tuple(kept), answers


def _explained_by(
    state: MemoryState, exemplar: Element, prototypes: Sequence[Element], in_units: Callable[[float, int], float]
) -> list[bool]:
    """For each prototype: do the exemplar's members score, on the mean, within ``dispute_tolerance`` of its ll_min?"""
    params = state.params
    lls = ModelBank.stack([p.model for p in prototypes]).log_likelihoods(exemplar.members)
    scales = [state.n_dims * (1 if params.ll_min_mode == "per_frame" else len(m)) for m in exemplar.members]
    return [
        bool(np.mean([(prototype.ll_min - in_units(float(lls[i, j]), len(m))) / scale
                      for i, (m, scale) in enumerate(zip(exemplar.members, scales))]) <= params.dispute_tolerance)
        for j, prototype in enumerate(prototypes)
    ]


def _distance_matrix(state: MemoryState, elements: Sequence[Element]) -> np.ndarray:
    rng = np.random.default_rng([state.seed, *(e.id for e in elements)])
    lengths = [state.params.distance_length or e.mean_length for e in elements]
    return symmetric(pseudo_distances([e.model for e in elements], lengths, state.params.distance_samples, rng))


#: Trains an element: (id, effect, members, n_seen) -> Element (ConceptMemory._new_element).
ElementFactory = Callable[[int, str, tuple[np.ndarray, ...], int], Element]


def _consolidated(
    state: MemoryState, effect: str, new_element: ElementFactory
) -> tuple[MemoryState, ConsolidationResult | None]:
    """Cluster the concept's prototypes and exemplars; qualifying clusters become one prototype.

    A qualifying cluster with one prototype retrains it (same id); with two or more it merges
    them into one (the smallest id survives), since complete linkage has just judged them
    all within the cut-off of each other. Unless the retrained prototype shows that its
    exemplars are another motion (``_joins``): then the prototypes stay as they were and the
    exemplars form a prototype of their own if they qualify alone, else wait in WM.
    """
    p = state.params
    prototypes, exemplars = state.concept_ltm(effect), state.concept_wm(effect)
    elements = prototypes + exemplars
    if len(elements) < 2:
        return state, None
    distances = _distance_matrix(state, elements)
    limit = cutoff(distances, p.k_cutoff)
    wm, ltm, next_id = list(state.wm), list(state.ltm), state.next_id
    outcomes = []
    for group in complete_link_clusters(distances, limit):
        protos = [elements[i] for i in group if i < len(prototypes)]
        exems = [elements[i] for i in group if i >= len(prototypes)]
        prototype = None
        if protos and qualifies(len(protos), len(exems), p.min_exemplars_with_prototype, p.min_exemplars_alone):
            prototype = new_element(min(e.id for e in protos), effect, _members(protos + exems), _seen(protos + exems))
            if exems and not _joins(protos, prototype, p):
                prototype, protos = None, []
        if prototype is None and not protos and qualifies(0, len(exems), p.min_exemplars_with_prototype,
                                                          p.min_exemplars_alone):
            prototype, next_id = new_element(next_id, effect, _members(exems), _seen(exems)), next_id + 1
        ids = (tuple(e.id for e in exems), tuple(e.id for e in protos))
        if prototype is None:
            outcomes.append(ClusterOutcome(*ids, formed=False, prototype_id=None))
            continue
        gone = {e.id for e in protos + exems}
        slot = next((i for i, e in enumerate(ltm) if e.id in gone), len(ltm))
        wm = [e for e in wm if e.id not in gone]
        ltm = [e for e in ltm[:slot] if e.id not in gone] + [prototype] + [e for e in ltm[slot:] if e.id not in gone]
        outcomes.append(ClusterOutcome(*ids, formed=True, prototype_id=prototype.id))
    merged: list[tuple[int, int]] = []
    if p.merge_tolerance is not None:
        ltm, merged = _merge_redundant(ltm, effect, new_element, p)
    result = ConsolidationResult(
        effect=effect,
        element_ids=tuple(e.id for e in elements),
        distances=distances,
        cutoff=limit,
        clusters=tuple(outcomes),
        merged=tuple(merged),
    )
    return replace(state, wm=tuple(wm), ltm=tuple(ltm), next_id=next_id), result


def _members(elements: Sequence[Element]) -> tuple[np.ndarray, ...]:
    return tuple(m for e in elements for m in e.members)


def _seen(elements: Sequence[Element]) -> int:
    return sum(e.n_seen for e in elements)


def _joins(prototypes: Sequence[Element], union: Element, params: MemoryParams) -> bool:
    """Whether a cluster's exemplars join its prototypes: the prototype retrained on all of them
    (``union``) keeps its ll_min within ``join_tolerance`` (per frame and dimension) of theirs.

    Clustering judges HMMs by sampled sequences, and when a concept's actions vary widely an
    exemplar of one action falls within the cut-off of another action's prototype; joined, the
    prototype becomes a blur of both, its ll_min drops, and it absorbs still more of either
    (on the teacher's x2 variation the love concept's prototype came to hold all three of its
    actions). A lower ll_min is what such a blur costs, as in ``_merge_redundant``: duplicates
    lose about 0.03 nats/frame/dim, distinct actions 0.2 or more.
    """
    if params.join_tolerance is None:
        return True
    scale = union.model.n_dims * (1 if params.ll_min_mode == "per_frame" else union.mean_length)
    return (min(e.ll_min for e in prototypes) - union.ll_min) / scale <= params.join_tolerance


def _merge_redundant(
    ltm: list[Element], effect: str, new_element: ElementFactory, params: MemoryParams
) -> tuple[list[Element], list[tuple[int, int]]]:
    """Merge pairs of the concept's prototypes that one HMM explains about as well as two.

    Clustering sees only a snapshot of the concept, so one motion whose demonstrations came in
    two bursts can end up as two prototypes. For each pair an HMM is trained on both members;
    if its ll_min (its worst member) is at most ``merge_tolerance`` (per frame and dimension)
    below the worse of the pair's ll_mins, the two are one perceptual variant. Measured on the
    simulated NAO data, such duplicates lose about 0.03 nats/frame/dim, distinct actions 0.2 or more.
    Best pair first, until no pair qualifies.
    """
    merged: list[tuple[int, int]] = []
    while True:
        protos = sorted((e for e in ltm if e.effect == effect), key=lambda e: e.id)
        best = None
        for i, a in enumerate(protos):
            for b in protos[i + 1 :]:
                union = new_element(a.id, effect, a.members + b.members, a.n_seen + b.n_seen)
                scale = a.model.n_dims * (1 if params.ll_min_mode == "per_frame" else union.mean_length)
                loss = (min(a.ll_min, b.ll_min) - union.ll_min) / scale
                if loss <= params.merge_tolerance and (best is None or loss < best[0]):
                    best = (loss, a, b, union)
        if best is None:
            return ltm, merged
        _, keep, gone, union = best
        ltm = [union if e is keep else e for e in ltm if e is not gone]
        merged.append((keep.id, gone.id))
