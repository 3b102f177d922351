"""Knowledge transfer between memories, offline: export, import, merge, refusal.

Two memories are taught one fold's training set split by concept (anger and unhappiness /
happiness, love and disgust), as the fleet's nao1 and nao2 are; the test fold is the same for all.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from cil.agents.memory import ConceptMemory, MemoryParams
from cil.agents.memory.transfer import MAX_DOCUMENT_BYTES, VERSION
from tests.support.lessons import subset_lesson
from cil.behaviours.protocol import fold_plan
from cil.experiment.synthetic import synthetic_dataset
from cil.runtime.wire import NDArray

FIRST = {"angry", "unhappy"}
JOINTS = ["RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll"]


@pytest.fixture(scope="module")
def fold():
    dataset = synthetic_dataset(per_action=10, seed=0)
    plan = fold_plan(dataset.action, 5, 0)[0]
    return dataset, plan


def _taught(fold, keep) -> ConceptMemory:
    dataset, plan = fold
    memory = ConceptMemory(seed=0)
    for i in plan.train_order:
        if keep(dataset.effect[i]):
            memory.observe(dataset.sequences[i], dataset.effect[i])
    return memory


@pytest.fixture(scope="module")
def halves(fold) -> tuple[ConceptMemory, ConceptMemory]:
    return _taught(fold, lambda e: e in FIRST), _taught(fold, lambda e: e not in FIRST)


def _accuracy(memory: ConceptMemory, fold) -> float:
    dataset, plan = fold
    return float(np.mean([memory.recognize(dataset.sequences[i]).effect == dataset.effect[i] for i in plan.test]))


def _predictions(memory: ConceptMemory, fold) -> list:
    dataset, plan = fold
    return [(r.effect, r.log_likelihood) for r in (memory.recognize(dataset.sequences[i]) for i in plan.test)]


@pytest.mark.parametrize("sequences", [False, True])
def test_round_trip_recognises_the_same(halves, fold, sequences: bool) -> None:
    first, _ = halves
    text = json.dumps(first.export_concepts(joints=JOINTS, include_sequences=sequences))
    copy = ConceptMemory(seed=5)
    result = copy.import_concepts(text, joints=JOINTS)
    assert result.added == tuple(first.effects) and result.merged == ()
    assert copy.prototypes_per_effect() == first.prototypes_per_effect()
    assert copy.exemplars_per_effect() == first.exemplars_per_effect()
    ours, theirs = _predictions(copy, fold), _predictions(first, fold)
    assert [effect for effect, _ in ours] == [effect for effect, _ in theirs]
    # With the sequences, the same members give the same recall weights (to the order of a mean)
    # and the same scores; without them, the members' summaries do (their spread and variance).
    np.testing.assert_allclose([ll for _, ll in ours], [ll for _, ll in theirs], rtol=1e-12)


def test_without_sequences_wrong_reactions_are_recalled_passed_on_and_saved_as_the_exporter_recalls_them(
        fold, tmp_path) -> None:
    """A fifth of the reactions wrong: exemplars another concept's prototype explains are left out
    of recall. Their one sequence travels (a pseudo-member drawn from an exemplar's HMM was not
    explained, and came back into recall); the prototypes' summaries give the recall weights."""
    dataset, plan = fold
    rng = np.random.default_rng(0)
    effects = sorted(set(dataset.effect))
    labels = [str(rng.choice(effects)) if rng.random() < 0.2 else e for e in dataset.effect]
    taught = ConceptMemory(seed=0)
    for i in plan.train_order:
        taught.observe(dataset.sequences[i], labels[i])
    assert len(taught.recall_candidates) < taught.wm_size + taught.ltm_size  # some exemplars are disputed
    document = taught.export_concepts()
    assert all(e["sequences"] is None and e["summary"] is not None
               for c in document["concepts"] for e in c["prototypes"])
    assert all(len(e["sequences"]) == 1 for c in document["concepts"] for e in c["exemplars"])
    imported = ConceptMemory(seed=5)
    imported.import_concepts(json.dumps(document))
    passed_on = ConceptMemory(seed=9)  # nao1 -> nao2 -> nao3: nao2 holds pseudo-members and summaries
    passed_on.import_concepts(json.dumps(imported.export_concepts(include_sequences=True)))
    saved = ConceptMemory.load(imported.save(tmp_path / "imported.npz"))
    theirs = _predictions(taught, fold)
    for memory in (imported, passed_on, saved):
        assert len(memory.recall_candidates) == len(taught.recall_candidates)
        ours = _predictions(memory, fold)
        assert [effect for effect, _ in ours] == [effect for effect, _ in theirs]
        np.testing.assert_allclose([ll for _, ll in ours], [ll for _, ll in theirs], rtol=1e-12)


def test_document_uses_the_wire_array_format(halves) -> None:
    first, _ = halves
    doc = first.export_concepts()
    assert (doc["format"], doc["version"], doc["n_dims"]) == ("cil-concepts", VERSION, 4)
    prototype = doc["concepts"][0]["prototypes"][0]
    means = NDArray.model_validate(prototype["means"]).to_numpy()
    assert means.shape[1] == 4 and prototype["sequences"] is None  # no sequences unless asked
    assert first.export_concepts(include_sequences=True)["concepts"][0]["prototypes"][0]["sequences"]


def test_merging_two_half_taught_memories_recognises_the_whole_fold(halves, fold) -> None:
    first, second = halves
    assert _accuracy(first, fold) < 0.5 and _accuracy(second, fold) < 0.7  # each knows only its concepts
    merged = first.copy()
    result = merged.import_concepts(second.export_concepts())
    assert set(result.added) == set(second.effects) and result.prototypes_imported == second.ltm_size
    assert set(merged.effects) == FIRST | set(second.effects)
    assert _accuracy(merged, fold) == 1.0


def test_knowledge_that_comes_back_twice_is_kept_once(halves, fold) -> None:
    """nao3 imports from nao1 and nao2 after they exchanged: every concept arrives twice."""
    first, second = halves
    one, two = first.copy(), second.copy()
    one.import_concepts(second.export_concepts())
    two.import_concepts(first.export_concepts())
    third = ConceptMemory(seed=3)
    third.import_concepts(one.export_concepts())
    again = third.import_concepts(two.export_concepts())
    assert again.added == again.merged == () and again.prototypes_imported == 0
    assert again.duplicates == one.ltm_size + one.wm_size
    assert third.prototypes_per_effect() == one.prototypes_per_effect()
    assert _accuracy(third, fold) == 1.0


def test_two_copies_of_one_gesture_end_as_one() -> None:
    """Two memories each taught half of one gesture's demonstrations: their prototypes merge."""
    table = subset_lesson(["cut_through"])
    dataset = synthetic_dataset(per_action=12, seed=4, table=table)
    # 10 states, as merge_tolerance was measured with: with one state per 5 frames (26 here) and a
    # floor relative to a single gesture's variance, the two halves lose 0.09 nats/frame/dim merged.
    params = MemoryParams(frames_per_state=None)
    a, b = ConceptMemory(params, seed=0), ConceptMemory(params, seed=1)
    for i in range(len(dataset)):
        (a if i % 2 else b).observe(dataset.sequences[i], "disgusted")
    assert a.prototypes_per_effect() == b.prototypes_per_effect() == {"disgusted": 1}
    result = a.import_concepts(b.export_concepts(include_sequences=True))
    assert result.merged == ("disgusted",) and result.prototypes_imported == 1
    assert result.prototypes_after == {"disgusted": 1}


@pytest.mark.parametrize("sequences", [False, True], ids=["pseudo-members", "sequences"])
def test_an_imported_prototype_absorbs_a_new_demonstration(halves, fold, sequences: bool) -> None:
    """An imported prototype decides as the original does, and retrains when it absorbs."""
    dataset, plan = fold
    _, second = halves
    memory = ConceptMemory(seed=0)
    memory.import_concepts(second.export_concepts(include_sequences=sequences))
    absorbed = 0
    for i in plan.test:
        if dataset.effect[i] not in second.effects:
            continue
        learner = memory.copy()
        outcome = learner.observe(dataset.sequences[i], dataset.effect[i])
        assert outcome.outcome == second.copy().observe(dataset.sequences[i], dataset.effect[i]).outcome
        if outcome.outcome == "absorbed":
            absorbed += 1
            prototype = learner._state.ltm[outcome.prototype_index]
            assert prototype.n_seen == memory._state.ltm[outcome.prototype_index].n_seen + 1
            assert _accuracy(learner, fold) >= _accuracy(second, fold)  # retrained, still recognises
    assert absorbed >= 3


def _refused(memory: ConceptMemory, document, match: str, **kwargs) -> None:
    before = memory.snapshot()
    with pytest.raises(ValueError, match=match):
        memory.import_concepts(document, **kwargs)
    assert memory.snapshot() == before


def test_refused_documents_leave_the_memory_unchanged(halves) -> None:
    first, second = halves
    memory = first.copy()
    good = second.export_concepts(joints=JOINTS)

    def changed(edit) -> dict:
        doc = json.loads(json.dumps(good))
        edit(doc)
        return doc

    _refused(memory, changed(lambda d: d.update(version=VERSION + 1)), "version 2 is not supported")
    _refused(memory, changed(lambda d: d.update(format="npz")), "format must be 'cil-concepts'")
    three_d = ConceptMemory(seed=0)
    three_d.observe(np.random.default_rng(0).normal(size=(40, 3)), "happy")
    _refused(memory, three_d.export_concepts(), "D=3 dimensions, this memory's models have D=4")
    _refused(memory, good, "joints", joints=["LShoulderPitch", "LShoulderRoll", "LElbowYaw", "LElbowRoll"])

    def nan_means(doc: dict) -> None:
        element = doc["concepts"][0]["prototypes"][0]
        means = NDArray.model_validate(element["means"]).to_numpy().copy()
        means[0, 0] = np.nan
        element["means"] = NDArray.from_numpy(means).model_dump(mode="json")

    _refused(memory, changed(nan_means), "means must be finite")

    def negative_variance(doc: dict) -> None:
        summary = doc["concepts"][0]["prototypes"][0]["summary"]
        summary["frame_var"] = NDArray.from_numpy(-NDArray.model_validate(summary["frame_var"]).to_numpy()).model_dump(
            mode="json")

    _refused(memory, changed(negative_variance), r"prototypes\[0\]\.summary\.frame_var is a variance")
    _refused(memory, changed(lambda d: d["concepts"][0]["prototypes"][0]["summary"].update(frames=0)),
             r"summary\.frames must be an int >= 1")
    _refused(memory, changed(lambda d: d["concepts"][0]["prototypes"][0].update(ll_min=float("nan"))),
             "ll_min must be a finite number")
    _refused(memory, " " * (MAX_DOCUMENT_BYTES + 1), "larger than the limit")
    _refused(memory, changed(lambda d: d["concepts"].extend(d["concepts"][:1] * 300)), "at most 256 concepts")
    _refused(memory, changed(lambda d: d["concepts"][0]["prototypes"][0].pop("transmat")), "missing field 'transmat'")
    _refused(memory, "{not json", "not JSON")
