"""The teacher's marks on the bus: demonstrations, episodes (folds), and the ground truth for evaluation."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from cil.runtime.schemas import Message


class DemoMark(Message):
    """The teacher marks the begin and end of each demonstration on the bus.

    ``learn`` is false for a held-out demonstration: the teacher asks "what is this?" and the
    robot recognises it without learning it (the paper's test phase). It says nothing about
    which action it is.
    """

    demo_id: str
    phase: Literal["begin", "end"]
    stamp: float
    episode: str = "default"
    learn: bool = True


class EpisodeMark(Message):
    """A teaching episode (one fold of the protocol) begins or ends: the robot starts a fresh
    memory at ``begin`` and, at ``end``, shows what it learned (regeneration)."""

    episode: str
    phase: Literal["begin", "end"]
    demos: int = Field(ge=0, description="demonstrations in the episode")


class TeachingSession(Message):
    """A person teaches the robot by hand (its arm's stiffness off): the operator says which part
    of the lesson is under way, as the teacher agent's marks say it when it plays the gestures.

    ``learn``: what is demonstrated now is learned; ``test``: it is only recognised ("what is
    this?", the paper's test phase); ``done``: the hands are off the arm, and the robot shows what
    it learned (the episode ends). While a session is ``learn`` or ``test`` the body sends no joint
    command: a person holds the arm.
    """

    episode: str = Field(min_length=1, description="the episode (fold) taught: the memory starts afresh at a new one")
    phase: Literal["learn", "test", "done"]


class TeachingProgress(Message):
    """A teacher that holds before the test phase says it has taught an episode's training set."""

    episode: str
    stage: Literal["trained"] = "trained"
    taught: int = Field(ge=0, description="training demonstrations it gave")


class ResumeRequest(Message):
    """Let a teacher that holds (``hold_before_test``) go on with the episode's test phase."""

    episode: str


class EvalLabel(Message):
    """Ground truth of a demonstration; only evaluation reads it, never the learning side."""

    demo_id: str
    action: str
    split: Literal["train", "test", "regenerate"] = "train"
