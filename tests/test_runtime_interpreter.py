"""The interpreter settings of an agent process (runtime.interpreter)."""

from __future__ import annotations

import gc
import sys

from cil.runtime import interpreter


def test_the_heap_is_frozen_while_any_agent_serves_and_collected_after():
    assert gc.get_freeze_count() == 0
    interpreter.agent_up()
    frozen = gc.get_freeze_count()
    assert frozen > 10_000  # the test process's modules and objects: out of full collections
    interpreter.agent_up()  # a second agent of the process
    interpreter.agent_down()
    assert gc.get_freeze_count() >= frozen  # one still serves
    interpreter.agent_down()
    assert gc.get_freeze_count() == 0  # back to the collector, garbage among them included


def test_the_gil_switch_interval_is_set_in_milliseconds():
    before = sys.getswitchinterval()
    try:
        interpreter.set_gil_switch(1.0)
        assert sys.getswitchinterval() == 0.001
    finally:
        sys.setswitchinterval(before)
