"""The memory's intake, without Zenoh: the teacher's order restored from any order of arrival, and
each demonstration learned once (the agent around it: tests/test_memory_marks_order.py,
tests/test_memory_learn_service.py, tests/test_memory_agent.py)."""

from __future__ import annotations

import numpy as np

from cil.agents.memory.intake import Demonstration, Intake, Mark, Step
from cil.messages import DemonstrationEvent, EpisodeMark
from cil.runtime.wire import NDArray

X = np.zeros((5, 4))


def demo(demo_id: str, episode: str = "e1") -> DemonstrationEvent:
    return DemonstrationEvent(demo_id=demo_id, source="teacher", episode=episode, sequence=NDArray.from_numpy(X),
                              joints=("a", "b", "c", "d"), effect="angry", confidence=1.0, stamp_begin=0, stamp_end=1)


def begin(episode: str, demos: int) -> EpisodeMark:
    return EpisodeMark(episode=episode, phase="begin", demos=demos)


def end(episode: str, demos: int) -> EpisodeMark:
    return EpisodeMark(episode=episode, phase="end", demos=demos)


class Learner:
    """The intake with a ledger as the agent keeps one (ids processed, marks done), and what it queued."""

    def __init__(self, episode: str = "default") -> None:
        self.processed: set[str] = set()
        self.marks: set[str] = set()
        self.intake: Intake[str] = Intake(self.processed, self.marks, episode)
        self.queued: list[str] = []  # demo ids, "<episode>:<phase>" and jobs, in the order queued
        self.waits: list[str] = []
        self.repeats: list[str] = []

    def take(self, step: Step[str]) -> Step[str]:
        for item in step.work:
            self.queued.append(item.event.demo_id if isinstance(item, Demonstration) else
                               f"{item.mark.episode}:{item.mark.phase}" if isinstance(item, Mark) else item)
        self.waits += [f"begin {e}" for e in step.wait_begin] + [f"end {m.episode}" for m in step.wait_end]
        self.repeats += [step.repeat] if step.repeat else []
        return step

    def demo(self, demo_id: str, episode: str = "e1") -> Step[str]:
        return self.take(self.intake.demonstration(demo(demo_id, episode), X))

    def mark(self, mark: EpisodeMark) -> Step[str]:
        return self.take(self.intake.episode(mark))

    def learn_all(self) -> None:
        """The learner works through what was queued: each demonstration into the ledger."""
        for item in self.queued:
            if ":" in item:
                self.marks.add(item)
            elif not item.startswith("job"):
                self.processed.add(item)
                self.intake.processed(item)


def test_in_order_arrivals_go_straight_to_the_learner() -> None:
    learner = Learner()
    learner.mark(begin("e1", 2))
    learner.demo("a")
    learner.demo("b")
    learner.mark(end("e1", 2))
    assert learner.queued == ["e1:begin", "a", "b", "e1:end"] and learner.waits == []


def test_demonstrations_before_their_begin_wait_for_it() -> None:
    learner = Learner()
    learner.demo("a")
    learner.demo("b")
    assert learner.queued == [] and learner.waits == ["begin e1"]  # one wait for the episode
    learner.mark(begin("e1", 3))
    learner.demo("c")
    assert learner.queued == ["e1:begin", "a", "b", "c"]


def test_an_unannounced_episode_is_learned_when_its_begin_wait_ends() -> None:
    learner = Learner()
    learner.demo("a", "t2-all")
    learner.take(learner.intake.begin_overdue("t2-all"))
    learner.demo("b", "t2-all")
    assert learner.queued == ["a", "b"]


def test_an_end_waits_for_its_demonstrations_and_the_next_episode_waits_behind_it() -> None:
    learner = Learner()
    learner.mark(begin("e1", 3))
    learner.demo("a")
    learner.mark(end("e1", 3))  # before its last two demonstrations
    assert learner.waits == ["end e1"]
    learner.mark(begin("e2", 1))
    learner.demo("x", "e2")
    learner.take(learner.intake.job("job export"))  # asked after all of that
    assert learner.queued == ["e1:begin", "a"]
    learner.demo("b")  # e1's own demonstrations go ahead of its end
    assert learner.queued == ["e1:begin", "a", "b"]
    learner.demo("c")
    assert learner.queued == ["e1:begin", "a", "b", "c", "e1:end", "e2:begin", "x", "job export"]


def test_an_end_whose_wait_ended_goes_without_what_did_not_come() -> None:
    learner = Learner()
    learner.mark(begin("e1", 3))
    learner.demo("a")
    learner.mark(end("e1", 3))
    learner.mark(begin("e2", 1))
    assert learner.intake.missing(end("e1", 3)) == 2
    learner.take(learner.intake.end_overdue(end("e1", 3)))
    assert learner.queued == ["e1:begin", "a", "e1:end", "e2:begin"]
    learner.demo("b")  # late: learned after all, in the episode now running
    assert learner.queued[-1] == "b"


def test_a_mark_of_an_episode_lets_its_waiting_demonstrations_go_first() -> None:
    learner = Learner()
    learner.demo("a")
    learner.mark(end("e1", 1))  # its begin lost: the end counts as the episode's start
    assert learner.queued == ["a", "e1:end"]


def test_each_demonstration_once_and_each_mark_once() -> None:
    learner = Learner()
    learner.mark(begin("e1", 2))
    learner.demo("a")
    assert learner.demo("a") == Step()  # a copy of one still waiting: dropped
    learner.learn_all()
    learner.demo("a")  # processed: answered again from the ledger, not queued
    assert learner.repeats == ["a"] and learner.queued == ["e1:begin", "a"]
    learner.mark(begin("e1", 2))  # a mark done before (history recovered after a restart)
    assert learner.queued == ["e1:begin", "a"]


def test_a_repeat_can_be_the_demonstration_an_end_waited_for() -> None:
    learner = Learner()
    learner.processed.add("a")  # learned before a restart; its episode's end was not
    learner.mark(begin("e1", 2))
    learner.mark(end("e1", 2))
    learner.demo("b")
    assert learner.queued == ["e1:begin", "b"]
    learner.demo("a")
    assert learner.repeats == ["a"] and learner.queued == ["e1:begin", "b", "e1:end"]


def test_the_episode_a_memory_was_restored_in_has_begun() -> None:
    learner = Learner(episode="fold2")
    learner.demo("a", "fold2")
    assert learner.queued == ["a"] and learner.waits == []


def test_a_job_with_nothing_held_goes_at_once() -> None:
    learner = Learner()
    assert learner.take(learner.intake.job("job import")).work == ["job import"]
