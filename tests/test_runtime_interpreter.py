"""The interpreter policy of a process that serves agents (runtime.interpreter)."""

from __future__ import annotations

import gc
import pickle
import sys

from cil.runtime.config import LaunchSettings
from cil.runtime.interpreter import InterpreterPolicy


def test_the_policy_comes_from_the_launch_table_and_crosses_spawn():
    policy = InterpreterPolicy.of(LaunchSettings(gil_switch_ms=2.5, freeze_heap=False))
    assert policy == InterpreterPolicy(gil_switch_ms=2.5, freeze_heap=False)
    assert pickle.loads(pickle.dumps(policy)) == policy  # what a launcher hands a spawned process


def test_the_switch_interval_holds_inside_and_is_restored():
    before = sys.getswitchinterval()
    with InterpreterPolicy(gil_switch_ms=1.0, freeze_heap=True).applied():
        assert sys.getswitchinterval() == 0.001
    assert sys.getswitchinterval() == before


def test_the_heap_is_frozen_once_an_agent_is_up_and_collected_after():
    assert gc.get_freeze_count() == 0
    with InterpreterPolicy(gil_switch_ms=1.0, freeze_heap=True).applied() as ready:
        assert gc.get_freeze_count() == 0  # start-up: nothing frozen yet
        ready(object())  # an agent is up
        frozen = gc.get_freeze_count()
        assert frozen > 10_000  # the test process's modules and objects: out of full collections
        ready(object())  # a second agent of the process
        assert gc.get_freeze_count() >= frozen
    assert gc.get_freeze_count() == 0  # back to the collector, garbage among them included


def test_a_policy_without_the_freeze_freezes_nothing():
    with InterpreterPolicy(gil_switch_ms=1.0, freeze_heap=False).applied() as ready:
        ready(object())
        assert gc.get_freeze_count() == 0
