"""The command-line face of the readers: the options every command that reads a user's recordings
takes (``cil experiment --dataset``, ``cil teach``), and their errors as the CLI reports them.

Every ``cil`` command line registers these options, so this module imports no reader (and no
lesson) until a recording is read.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cil.behaviours.dataset import DemoDataset
    from cil.behaviours.lesson import Lesson
    from cil.datasets.assemble import ConceptOfEffect



def add_reader_args(p: argparse.ArgumentParser) -> None:
    """``--labels``, ``--joints``, ``--topic`` (a bag's), ``--rate`` and ``--lesson``."""
    p.add_argument("--labels", type=Path, metavar="CSV", help="a ROS 2 bag's demonstrations: a CSV of "
                   "start,end,effect[,action] in seconds from the bag's first message (or Unix times)")
    p.add_argument("--joints", nargs="+", metavar="JOINT", help="a bag's joints to read, in this order (default: "
                   "the four arm joints cil record-demos records)")
    p.add_argument("--topic", help="a bag's sensor_msgs/msg/JointState topic (default: /joint_states)")
    p.add_argument("--rate", type=float, dest="rate_hz", metavar="HZ", help="the recordings' rate when they do "
                   "not say it (CSV without a t column: 50; .ts: 1; a bag: its messages' median spacing)")
    p.add_argument("--lesson", default="table1", metavar="FILE", help="the lesson whose concepts the effects are "
                   "filed under, and whose actions are recorded when no --dataset is given (default: table1; "
                   "docs/lessons.md)")


def lesson_concepts(lesson: Lesson) -> ConceptOfEffect:
    """The concept a lesson gives an effect (KeyError for an effect it does not name)."""
    return lambda effect: lesson.entry_for_effect(effect).name


def lesson_from_args(args: argparse.Namespace) -> Lesson:
    """``--lesson``, read and checked; a bad one is a ``ConfigError`` naming the file, the entry and the fix."""
    from cil.behaviours.lesson import LessonError, load_lesson
    from cil.runtime.config import ConfigError

    try:
        return load_lesson(args.lesson)
    except LessonError as exc:
        raise ConfigError(f"--lesson: {exc}") from exc


def read_from_args(path: str | Path, args: argparse.Namespace) -> DemoDataset:
    """``read_dataset`` with ``add_reader_args``' options, concepts from ``--lesson``;
    a recording that cannot be read is a ``ConfigError``: the CLI prints it (file, line, fix), no traceback."""
    from cil.datasets.errors import DatasetError
    from cil.datasets.read import read_dataset
    from cil.runtime.config import ConfigError

    try:
        return read_dataset(path, labels=args.labels, joints=args.joints, rate_hz=args.rate_hz, topic=args.topic,
                            concept_of_effect=lesson_concepts(lesson_from_args(args)))
    except DatasetError as exc:
        raise ConfigError(str(exc)) from exc
