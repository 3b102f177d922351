"""The body lends its arm to one teacher at a time; the others wait in turn (agents/body/arm.py,
without Zenoh; two teachers live: tests/test_live_system.py)."""

from __future__ import annotations

from cil.agents.body.arm import Arm, Turn


def test_one_holder_at_a_time_and_the_others_wait_in_turn() -> None:
    arm = Arm()
    assert arm.take("teacher", 0.0) == Turn(True, "teacher", ())
    assert arm.take("teacher", 0.1) == Turn(True, "teacher", ())  # asking again keeps it
    assert arm.take("teacher2", 0.1) == Turn(False, "teacher", ("teacher2",))
    assert arm.take("teacher3", 0.2) == Turn(False, "teacher", ("teacher2", "teacher3"))
    assert arm.take("teacher2", 0.3) == Turn(False, "teacher", ("teacher2", "teacher3"))  # its place kept
    assert arm.give_back("teacher") == Turn(False, None, ("teacher2", "teacher3"))


def test_the_arm_goes_to_the_first_in_line_so_teachers_alternate() -> None:
    arm = Arm()
    arm.take("teacher", 0.0)
    arm.take("teacher2", 0.0)
    arm.give_back("teacher")
    # the first teacher's next lesson asks first, but the one that waited goes before it
    assert arm.take("teacher", 0.1) == Turn(False, None, ("teacher2", "teacher"))
    assert arm.take("teacher2", 0.1) == Turn(True, "teacher2", ("teacher",))
    arm.give_back("teacher2")
    assert arm.take("teacher2", 0.2).granted is False
    assert arm.take("teacher", 0.2) == Turn(True, "teacher", ("teacher2",))


def test_a_waiter_that_stopped_asking_loses_its_turn() -> None:
    arm = Arm(patience_s=2.0)
    arm.take("teacher", 0.0)
    arm.take("teacher2", 0.0)  # then gives up (its lesson timed out) and asks no more
    arm.give_back("teacher")
    assert arm.take("teacher", 1.0).granted is False  # teacher2 may still be coming
    assert arm.take("teacher", 2.5) == Turn(True, "teacher", ())


def test_a_teacher_that_is_gone_neither_holds_nor_waits() -> None:
    arm = Arm()
    arm.take("teacher", 0.0)
    arm.take("teacher2", 0.0)
    arm.take("teacher3", 0.0)
    arm.gone("teacher")  # killed mid-lesson: its liveliness token went
    arm.gone("teacher2")
    assert arm.take("teacher3", 0.1) == Turn(True, "teacher3", ())


def test_giving_back_an_arm_one_does_not_hold_changes_nothing() -> None:
    arm = Arm()
    arm.take("teacher", 0.0)
    assert arm.give_back("teacher2") == Turn(False, "teacher", ())
