"""Demonstration and command ids are random and say nothing of the action, effect or order."""

from __future__ import annotations

import numpy as np
import pytest

from cil.agents.teacher.schedule import build_schedule, dataset_labels
from cil.behaviours.lesson import default_lesson
from cil.behaviours.ids import ALPHABET, opaque_ids
from tests.support.ids import assert_opaque


@pytest.mark.parametrize("prefix", ["", "t2-"])
def test_schedule_ids_carry_no_label(prefix):
    table = default_lesson()
    labels = dataset_labels(table.actions, 15)
    episodes = build_schedule(labels, protocol="folds", folds=5, fold=None, seed=0, id_prefix=prefix)
    lessons = [lesson for episode in episodes for lesson in episode.lessons]
    assert len(lessons) == 5 * len(labels)
    assert_opaque([l.demo_id for l in lessons],
                  [(l.action, table.effect_of(l.action), table.concept_of(l.action), table.actions.index(l.action),
                    l.index, l.repetition, episode.name) for episode in episodes for l in episode.lessons],
                  prefix)
    # nor the order: ids sorted tell nothing of the dataset index or the schedule position
    ranks = np.argsort(np.argsort([l.demo_id for l in lessons]))
    for order in ([l.index for l in lessons], list(range(len(lessons)))):
        assert abs(np.corrcoef(ranks, order)[0, 1]) < 0.15


def test_schedule_ids_follow_the_seed_and_a_fold_alone_keeps_its_ids():
    labels = dataset_labels(default_lesson().actions, 5)
    every = build_schedule(labels, protocol="folds", folds=5, fold=None, seed=3)
    assert every == build_schedule(labels, protocol="folds", folds=5, fold=None, seed=3)
    assert build_schedule(labels, protocol="folds", folds=5, fold=2, seed=3) == (every[2],)
    other = build_schedule(labels, protocol="folds", folds=5, fold=None, seed=4)
    assert not {l.demo_id for e in every for l in e.lessons} & {l.demo_id for e in other for l in e.lessons}


def test_opaque_ids_are_distinct_spell_nothing_and_avoid_taken_ones():
    rng = np.random.default_rng(0)
    ids = opaque_ids(rng, 2000, taken=opaque_ids(np.random.default_rng(0), 10))
    assert len(set(ids)) == 2000 and not set(ids) & set(opaque_ids(np.random.default_rng(0), 10))
    assert set("".join(ids)) <= set(ALPHABET) and not set(ALPHABET) & set("aeiouy0123456789")
