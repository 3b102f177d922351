"""ConceptMemory's learning and recall (section III) on small crafted demonstrations."""

from __future__ import annotations

import numpy as np
import pytest

from cil.agents.memory import ConceptMemory, MemoryParams
from cil.agents.memory.memory import repeat_spread_scale
from cil.experiment.synthetic import gesture, synthetic_dataset
from cil.behaviours.lesson import Lesson
from tests.support.lessons import subset_lesson

#: One cluster for everything: the cut-off mu + 10 sigma is above every distance.
ONE_CLUSTER = MemoryParams(k_cutoff=-10.0)


def _wave(shape: str, frames: int = 120, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """Clearly different 2-D motions: a rising ramp, a full sine period, or a fast oscillation."""
    t = np.linspace(0.0, 1.0, frames)[:, None]
    base = {
        "ramp": np.hstack([t, 1 - t]),
        "sine": np.hstack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)]),
        "fast": np.hstack([np.sin(8 * np.pi * t), 0.5 * t]),
    }[shape]
    return base + noise * np.random.default_rng(seed).normal(size=base.shape)


def _memory_with_prototype(params: MemoryParams = ONE_CLUSTER) -> ConceptMemory:
    memory = ConceptMemory(params, seed=0)
    for k in range(params.num_th + 1):
        memory.observe(_wave("sine", noise=0.05, seed=k), "happy")
    assert memory.ltm_size == 1 and memory.wm_size == 0
    return memory


def test_unseen_effect_makes_an_exemplar_and_a_concept() -> None:
    memory = ConceptMemory(seed=0)
    result = memory.observe(_wave("ramp"), "angry")
    assert result.outcome == "new_concept"
    assert (memory.wm_size, memory.ltm_size, memory.effects) == (1, 0, ("angry",))
    assert memory.exemplar_concepts() == ("angry",) and memory.prototype_concepts() == ()
    second = memory.observe(_wave("ramp", noise=0.01), "angry")  # concept known, no prototype yet
    assert second.outcome == "new_exemplar" and second.log_likelihood is None
    assert memory.exemplars_per_effect() == {"angry": 2}


def test_consolidation_past_num_th_turns_exemplars_into_a_prototype() -> None:
    memory = ConceptMemory(ONE_CLUSTER, seed=0)
    results = [memory.observe(_wave("sine", noise=0.05, seed=k), "happy") for k in range(4)]
    assert all(r.consolidation is None for r in results[:3])  # 3 exemplars do not exceed Num_th = 3
    consolidation = results[3].consolidation
    assert consolidation is not None and len(consolidation.formed) == 1
    formed = consolidation.formed[0]
    assert len(formed.exemplar_ids) == 4 and formed.prototype_ids == ()
    assert memory.prototype_concepts() == ("happy",) and memory.wm_size == 0
    assert memory.snapshot()["concepts"]["happy"]["prototypes"][0]["members"] == 4


@pytest.mark.parametrize("tolerance, members", [(0.1, [4, 4]), (None, [8])])
def test_exemplars_of_another_motion_form_their_own_prototype_rather_than_blur_one(tolerance, members) -> None:
    """One cluster for everything puts fast oscillations beside a sine prototype of the same
    concept; retrained on both, that prototype would lose far more than join_tolerance of its
    ll_min, so the oscillations form a prototype of their own and the sine one stays as it was.
    The paper's rule (None) blurs the two motions into one prototype."""
    memory = _memory_with_prototype(MemoryParams(k_cutoff=-10.0, join_tolerance=tolerance))
    sine = memory.snapshot()["concepts"]["happy"]["prototypes"][0]
    results = [memory.observe(_wave("fast", noise=0.05, seed=10 + k), "happy") for k in range(4)]
    assert [r.outcome for r in results] == ["new_exemplar"] * 4  # never absorbed: another motion
    prototypes = memory.snapshot()["concepts"]["happy"]["prototypes"]
    assert [p["members"] for p in prototypes] == members and memory.wm_size == 0
    if tolerance is not None:
        assert prototypes[0] == sine and results[-1].consolidation.formed[0].prototype_ids == ()


def test_prototype_absorbs_a_likely_demonstration_and_retrains() -> None:
    memory = _memory_with_prototype()
    before = memory.snapshot()["concepts"]["happy"]["prototypes"][0]
    result = memory.observe(_wave("sine"), "happy")  # the noise-free motion beats every noisy member
    assert result.outcome == "absorbed" and result.prototype_index == 0
    assert result.log_likelihood > result.ll_min
    after = memory.snapshot()["concepts"]["happy"]["prototypes"][0]
    assert after["id"] == before["id"] and after["members"] == before["members"] + 1
    assert memory.wm_size == 0


def test_unlikely_demonstration_of_a_known_effect_becomes_an_exemplar() -> None:
    memory = _memory_with_prototype()
    result = memory.observe(_wave("fast"), "happy")  # same effect, another motion
    assert result.outcome == "new_exemplar"
    assert result.log_likelihood < result.ll_min
    assert memory.exemplar_concepts() == ("happy",) and memory.ltm_size == 1


def test_ll_min_mode_raw_compares_whole_sequence_log_likelihoods() -> None:
    memory = _memory_with_prototype(MemoryParams(k_cutoff=-10.0, ll_min_mode="raw"))
    per_frame = _memory_with_prototype()
    raw_result, frame_result = memory.observe(_wave("sine"), "happy"), per_frame.observe(_wave("sine"), "happy")
    assert raw_result.log_likelihood == pytest.approx(frame_result.log_likelihood * 120)


def test_cluster_below_minimum_elements_stays_in_wm() -> None:
    memory = ConceptMemory(seed=0)  # paper's K_cutoff: two tight pairs, far apart
    for k in range(2):
        memory.observe(_wave("ramp", noise=0.02, seed=k), "love")
        memory.observe(_wave("fast", noise=0.02, seed=10 + k), "love")
    consolidation = memory.observe(_wave("fast", noise=0.02, seed=20), "love").consolidation
    assert consolidation is not None
    sizes = sorted((len(c.exemplar_ids), c.formed) for c in consolidation.clusters)
    assert sizes == [(2, False), (3, True)]  # the ramp pair is below the 3-exemplar rule
    assert memory.wm_size == 2 and memory.ltm_size == 1
    below, cut = consolidation.distances, consolidation.cutoff
    ramp = [consolidation.element_ids.index(i) for c in consolidation.clusters if not c.formed for i in c.exemplar_ids]
    assert below[ramp[0], ramp[1]] <= cut


def test_cluster_with_two_prototypes_merges_them() -> None:
    # the paper's rule: whatever clusters with a prototype joins it (sine and fast are other motions)
    memory = ConceptMemory(MemoryParams(k_cutoff=-10.0, num_th=2, join_tolerance=None), seed=0)
    for k in range(3):
        memory.observe(_wave("sine", noise=0.05, seed=k), "happy")
    memory.observe(_wave("ramp"), "other")  # keeps ids interleaved
    first = memory.snapshot()["concepts"]["happy"]["prototypes"]
    assert len(first) == 1
    # Force a second prototype by consolidating a fresh set with consolidation off.
    for k in range(3):
        memory.observe(_wave("fast", noise=0.05, seed=k), "happy", consolidate=False)
    assert memory.needs_consolidation("happy")
    result = memory.consolidate("happy")
    assert len(result.formed) == 1 and result.formed[0].prototype_ids == (first[0]["id"],)
    assert memory.prototypes_per_effect() == {"happy": 1, "other": 0}
    assert memory.snapshot()["concepts"]["happy"]["prototypes"][0]["members"] == 6


def test_recall_picks_the_most_probable_hmm() -> None:
    memory = ConceptMemory(seed=0)
    for effect, shape in (("angry", "ramp"), ("happy", "sine"), ("love", "fast")):
        memory.observe(_wave(shape, noise=0.02), effect)
    for effect, shape in (("angry", "ramp"), ("happy", "sine"), ("love", "fast")):
        rec = memory.recognize(_wave(shape, noise=0.03, seed=5))
        assert rec.effect == effect
        assert rec.log_likelihood == max(rec.scores.values()) == rec.scores[effect]
        assert set(rec.scores) == {"angry", "happy", "love"}


def test_recall_scores_a_chain_by_the_paths_that_reach_its_end() -> None:
    """``recall_end = "last_state"`` (the default): a model whose first half is the motion shown
    explains it only by ending half-way, which hmmlearn's score (any state may end) counts and
    last-state recall does not; a model the motion goes all through keeps its score (less the
    paths that end short of its last state)."""
    prefix, longer = _wave("ramp", noise=0.02), np.concatenate([_wave("ramp", noise=0.02, seed=1), _wave("fast", seed=1)])
    shown = _wave("ramp", noise=0.03, seed=5)
    scores = {}
    for end in ("any_state", "last_state"):
        memory = ConceptMemory(MemoryParams(recall_end=end), seed=0)
        memory.observe(prefix, "angry")
        memory.observe(longer, "happy")
        rec = memory.recognize(shown)
        assert rec.effect == "angry"
        scores[end] = rec.scores
    assert scores["last_state"]["angry"] == pytest.approx(scores["any_state"]["angry"], abs=0.1)
    assert scores["any_state"]["happy"] > scores["any_state"]["angry"] - 100  # half of "happy" is a ramp
    assert scores["last_state"]["happy"] < scores["any_state"]["happy"] - 300


def test_a_motion_shorter_than_every_chain_is_scored_by_any_end_state() -> None:
    """No path of 2 frames reaches the end of a 24-state chain: recall falls back to hmmlearn's
    score rather than answer with every model at -inf."""
    memory = ConceptMemory(seed=0)
    for effect, shape in (("angry", "ramp"), ("happy", "fast")):
        memory.observe(_wave(shape, noise=0.02), effect)
    rec = memory.recognize(_wave("fast", noise=0.02, seed=3)[60:62])
    assert rec.effect == "happy" and np.isfinite(rec.log_likelihood)


def test_ltm_only_recall_ignores_exemplars() -> None:
    memory = ConceptMemory(MemoryParams(recall_scope="ltm"), seed=0)
    memory.observe(_wave("ramp"), "angry")
    rec = memory.recognize(_wave("ramp"))
    assert rec.effect is None and rec.log_likelihood == float("-inf")


@pytest.mark.parametrize("rule", ["undisputed", "own_or_undisputed"])
def test_undisputed_recall_leaves_out_an_exemplar_another_concept_would_absorb(rule: str) -> None:
    """A sine filed under 'angry' (a wrong reaction) stops winning recall once 'happy' has a sine prototype."""
    def learned(scope: str) -> ConceptMemory:
        memory = _memory_with_prototype(ONE_CLUSTER.model_copy(update={"recall_scope": scope, "min_covar": 0.03}))
        memory.observe(_wave("sine", noise=0.05, seed=9), "angry")  # the mislabelled one
        memory.observe(_wave("ramp", noise=0.05, seed=10), "love")  # a young concept: no prototype
        assert memory.wm_size == 2 and memory.ltm_size == 1
        return memory

    probe = _wave("sine", noise=0.05, seed=9)  # the wrongly labelled motion itself, shown again
    assert learned("concept").recognize(probe).effect == "angry"
    undisputed = learned(rule)
    assert undisputed.recognize(probe).effect == "happy"
    assert [e.effect for e in undisputed.recall_candidates] == ["happy", "love"]
    assert undisputed.recognize(_wave("ramp", noise=0.05, seed=11)).effect == "love"


def test_an_exemplar_its_own_concepts_prototype_explains_too_is_recalled() -> None:
    """Two concepts whose prototypes both explain a motion (both learned sines): a sine of 'angry'
    that neither absorbs is no wrong reaction, and only "undisputed" leaves it out of recall."""
    def learned(scope: str) -> ConceptMemory:
        memory = _memory_with_prototype(ONE_CLUSTER.model_copy(update={"recall_scope": scope, "min_covar": 0.03}))
        for k in range(4):
            memory.observe(_wave("sine", noise=0.05, seed=20 + k), "angry")
        assert memory.observe(_wave("sine", noise=0.07, seed=40), "angry").outcome == "new_exemplar"
        assert memory.prototypes_per_effect() == {"happy": 1, "angry": 1} and memory.wm_size == 1
        return memory

    assert [e.effect for e in learned("undisputed").recall_candidates] == ["happy", "angry"]
    assert [e.effect for e in learned("own_or_undisputed").recall_candidates] == ["happy", "angry", "angry"]


@pytest.mark.parametrize("rule", ["undisputed", "own_or_undisputed"])
def test_undisputed_recall_remembered_per_pair_equals_recall_worked_out_afresh(rule: str) -> None:
    """Recall keeps which prototype explains which exemplar between changes (and hands it to copies);
    after every observation, with wrong labels among them, it picks what a memory asked afresh picks."""
    rng = np.random.default_rng(4)
    memory = ConceptMemory(ONE_CLUSTER.model_copy(update={"recall_scope": rule, "min_covar": 0.03}), seed=0)
    shapes = {"sine": "happy", "ramp": "love"}
    for k in range(14):
        shape = ("sine", "ramp")[k % 2]
        effect = shapes[shape] if k % 5 != 3 else "angry"  # every fifth a wrong reaction
        memory.observe(_wave(shape, noise=0.05, seed=int(rng.integers(1000))), effect)
        afresh = ConceptMemory._from_state(memory._state)
        assert [e.id for e in memory.recall_candidates] == [e.id for e in afresh.recall_candidates]
        memory = memory.copy()
    assert memory.ltm_size >= 2 and "angry" in memory.effects
    assert len(memory.recall_candidates) < memory.ltm_size + memory.wm_size  # the rule left something out


def test_empty_memory_recognises_nothing() -> None:
    rec = ConceptMemory(seed=0).recognize(np.zeros((10, 3)))
    assert rec.effect is None and rec.log_likelihood == float("-inf") and rec.scores == {}


@pytest.mark.parametrize("frames", [1, 3])
def test_short_sequences_learn_and_recognise(frames: int) -> None:
    memory = ConceptMemory(ONE_CLUSTER, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(4):
        memory.observe(rng.normal(size=(frames, 4)), "short")
    assert memory.ltm_size == 1
    rec = memory.recognize(rng.normal(size=(frames, 4)))
    assert rec.effect == "short" and np.isfinite(rec.log_likelihood)


def test_constant_signals_consolidate_into_a_valid_prototype() -> None:
    memory = ConceptMemory(ONE_CLUSTER, seed=0)
    for k in range(4):
        memory.observe(np.full((60, 4), 0.5 + 1e-3 * k), "still")
    assert memory.ltm_size == 1
    assert np.isfinite(memory.recognize(np.full((60, 4), 0.5)).log_likelihood)
    assert np.isfinite(memory.generate("still")).all()


def test_generation_is_smooth_and_inside_the_observed_range() -> None:
    rng = np.random.default_rng(0)
    demos = [gesture("heart_sign", rng) for _ in range(4)]
    memory = ConceptMemory(ONE_CLUSTER, seed=0)
    for x in demos:
        memory.observe(x, "love")
    y = memory.generate("love")
    frames = np.concatenate(demos)
    assert y.shape[1] == 4 and 0.5 * min(map(len, demos)) <= len(y) <= 1.5 * max(map(len, demos))
    assert (y >= frames.min(axis=0)).all() and (y <= frames.max(axis=0)).all()
    assert np.abs(np.diff(y, axis=0)).max() < 0.1  # rad per frame at 50 Hz: no jumps between states
    assert memory.recognize(y).effect == "love"
    with pytest.raises(ValueError, match="unknown effect 'angry'"):
        memory.generate("angry")
    with pytest.raises(ValueError, match=r"prototype must be in \[0, 1\)"):
        memory.generate("love", prototype=1)


def test_copy_is_independent() -> None:
    memory = _memory_with_prototype()
    snapshot = memory.copy()
    memory.observe(_wave("fast"), "happy")
    assert snapshot.wm_size == 0 and memory.wm_size == 1


def _learn(dataset, order) -> ConceptMemory:
    memory = ConceptMemory(seed=0)
    for i in order:
        memory.observe(dataset.sequences[i], dataset.effect[i])
    return memory


def test_same_order_gives_an_identical_memory() -> None:
    dataset = synthetic_dataset(per_action=4, seed=1, table=_small_table())
    order = np.random.default_rng(0).permutation(len(dataset))
    a, b = _learn(dataset, order), _learn(dataset, order)
    assert a.snapshot() == b.snapshot()
    probe = dataset.sequences[0]
    assert a.recognize(probe) == b.recognize(probe)


def _small_table() -> Lesson:
    return subset_lesson(["strike_right", "strike_left", "fist_up_down"])


@pytest.mark.parametrize("order_seed", [1, 2])
def test_order_invariance_on_a_small_table(order_seed: int) -> None:
    dataset = synthetic_dataset(per_action=8, seed=2, table=_small_table())
    reference = _learn(dataset, range(len(dataset)))
    shuffled = _learn(dataset, np.random.default_rng(order_seed).permutation(len(dataset)))
    assert set(shuffled.effects) == set(reference.effects)
    for effect, count in reference.prototypes_per_effect().items():
        assert abs(shuffled.prototypes_per_effect()[effect] - count) <= 1


@pytest.mark.slow
def test_order_invariance_on_table_one() -> None:
    dataset = synthetic_dataset(per_action=8, seed=3)
    reference = _learn(dataset, range(len(dataset)))
    for order_seed in (1, 2):
        shuffled = _learn(dataset, np.random.default_rng(order_seed).permutation(len(dataset)))
        assert set(shuffled.effects) == set(reference.effects)
        for effect, count in reference.prototypes_per_effect().items():
            assert abs(shuffled.prototypes_per_effect()[effect] - count) <= 1, (effect, order_seed)


def test_redundant_prototypes_merge_but_distinct_motions_stay_apart() -> None:
    from cil.agents.memory.memory import _merge_redundant

    memory = ConceptMemory(seed=0)
    build = memory._new_element
    first = build(0, "happy", tuple(_wave("sine", noise=0.05, seed=k) for k in range(4)), 4)
    second = build(1, "happy", tuple(_wave("sine", noise=0.05, seed=10 + k) for k in range(4)), 4)
    other = build(2, "happy", tuple(_wave("fast", noise=0.05, seed=k) for k in range(4)), 4)
    ltm, merged = _merge_redundant([first, second, other], "happy", build, memory.params)
    assert merged == [(0, 1)]
    assert [(e.id, len(e.members)) for e in ltm] == [(0, 8), (2, 4)]
    strict = MemoryParams(merge_tolerance=0.0)
    assert _merge_redundant([first, other], "happy", build, strict)[1] == []


def test_recall_weighs_down_a_dimension_the_teacher_sets_differently_each_time() -> None:
    """``recall_weights = "repeat_spread"`` (the default): when every demonstration holds the elbow
    roll at an offset of its own (0.3 rad while teaching, 0.6 in the tests), the prototypes'
    members spread most in that joint, recall reads its variances widest, and more of the sloppy
    test demonstrations are recognised than with every model read as trained. Before any
    prototype has two members there is nothing to measure, and with one dimension nothing to
    weigh it against: no weighting."""
    actions = ["strike_right", "hit_head", "heart_sign", "cut_through"]
    correct = {"repeat_spread": 0, "none": 0}
    for seed in range(4):
        rng = np.random.default_rng(seed)

        def demo(action: str, offset: float) -> np.ndarray:
            x = gesture(action, rng)
            x[:, 3] += rng.normal(0.0, offset)
            return x

        train = [(demo(a, 0.3), a) for _ in range(6) for a in actions]
        test = [(demo(a, 0.6), a) for _ in range(10) for a in actions]
        for weights in correct:
            memory = ConceptMemory(MemoryParams(recall_weights=weights), seed=0)
            memory.observe(*train[0])
            assert repeat_spread_scale(memory._state) is None
            for x, action in train[1:]:
                memory.observe(x, action)
            correct[weights] += sum(memory.recognize(x).effect == action for x, action in test)
        scale = repeat_spread_scale(memory._state)
        assert int(np.argmax(scale)) == 3 and np.isclose(np.log(scale).mean(), 0.0)
    assert correct["repeat_spread"] > correct["none"]
    one_joint = ConceptMemory(seed=0)
    for x, action in train:
        one_joint.observe(x[:, :1], action)
    assert one_joint.ltm_size and repeat_spread_scale(one_joint._state) is None  # nothing to weigh it against
