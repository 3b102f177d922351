"""What the teacher demonstrates, in which order, and which demonstrations are held out.

Pure: a schedule is a list of episodes, each a list of lessons. The teaching protocol is the
paper's k-fold cross-validation: a fold's training demonstrations in a seeded shuffled order,
then its held-out ones, recognised but not learned. Demonstration ``i`` of the (virtual)
dataset is repetition ``i // n_actions`` of action ``i % n_actions``, exactly as
``cil record-demos`` records it, so the live teacher and the offline experiment see the same
demonstrations in the same order. Each lesson's id is opaque (``cil.behaviours.ids``): drawn from the
schedule's seed, it says nothing of the action, the effect or the position in the dataset.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from cil.behaviours.protocol import fold_plan
from cil.behaviours.ids import opaque_ids

_ID_STREAM = 14  # seeds the ids apart from the split and the order drawn from the same seed


@dataclass(frozen=True)
class Demo:
    demo_id: str
    index: int  # position in the (virtual) dataset
    action: str
    repetition: int
    learn: bool


@dataclass(frozen=True)
class Episode:
    name: str
    lessons: tuple[Demo, ...]


def dataset_labels(actions: tuple[str, ...], per_action: int) -> tuple[tuple[str, int], ...]:
    """(action, repetition) of each demonstration, in recording order (round-robin)."""
    return tuple((actions[i % len(actions)], i // len(actions)) for i in range(per_action * len(actions)))


def _lessons(ids: Iterator[str], labels: tuple[tuple[str, int], ...], order: list[int], learn: bool) -> list[Demo]:
    return [Demo(next(ids), i, labels[i][0], labels[i][1], learn) for i in order]


def build_schedule(labels: tuple[tuple[str, int], ...], *, protocol: str, folds: int, fold: int | None,
                   seed: int, id_prefix: str = "") -> tuple[Episode, ...]:
    """Episodes for ``protocol``: 'folds' (k-fold, one episode per fold, or only ``fold``) or
    'train_all' (one episode learning every demonstration in a seeded shuffled order).

    Ids are ``id_prefix`` and a random token, distinct over the whole schedule (every fold
    shows each demonstration again, under a new id)."""
    actions = tuple(a for a, _ in labels)
    if protocol not in ("folds", "train_all"):
        raise ValueError(f"Unknown protocol {protocol!r}; use 'folds' or 'train_all'")
    ids = iter(opaque_ids(np.random.default_rng([seed, _ID_STREAM]), len(labels) * folds, id_prefix))
    if protocol == "train_all":
        order = fold_plan(actions, 1, seed)[0].train_order
        return (Episode(f"{id_prefix}all", tuple(_lessons(ids, labels, order, True))),)
    episodes = []
    for k, plan in enumerate(fold_plan(actions, folds, seed)):
        # every fold draws its ids, played or not: fold k has the same ids alone or among all
        lessons = tuple(_lessons(ids, labels, plan.train_order, True) + _lessons(ids, labels, plan.test, False))
        if fold is None or k == fold:
            episodes.append(Episode(f"{id_prefix}fold{k + 1}", lessons))
    return tuple(episodes)


def only_training_of(episodes: tuple[Episode, ...], actions: set[str]) -> tuple[Episode, ...]:
    """The same episodes teaching only ``actions``' training demonstrations; every held-out one stays
    (a fleet's robots are each taught some concepts and all tested on one fold)."""
    return tuple(Episode(e.name, tuple(lesson for lesson in e.lessons if not lesson.learn or lesson.action in actions))
                 for e in episodes)
