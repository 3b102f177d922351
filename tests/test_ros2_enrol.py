"""`cil enrol` against the stand-in NAO, as a user runs it: `cil launch nao-ros2-enrol` (the lesson, the
stand-in with its scripted person, the ROS 2 body) and `cil enrol --connect` beside it, two real
processes on a free port, first without a terminal (each expression for a fixed time), then at one
(Enter before each). The person holds each face the tool asks for before the stand-in's camera; the
file the tool writes, read by perception's recogniser, reads held-out rendered faces of the person's
expressions. Real Zenoh on loopback, the real detector and Eigenfaces."""

from __future__ import annotations

import asyncio
import os
import pty
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cil.agents.perception.agent import PerceptionAgent, PerceptionParams
from cil.agents.perception.detector import CropParams
from cil.agents.perception.enrolment import load_enrolment
from cil.agents.perception.expression import ExpressionParams, ExpressionRecogniser
from cil.behaviours.lesson import load_lesson
from cil.messages import Keys
from cil.runtime.settings import ZenohSettings
from cil.sim.faces import render_view
from cil.testing import Client
from tests.support.processes import REPO, STARTUP_S, CilProcess, child_env, run_cil

pytestmark = [pytest.mark.integration, pytest.mark.slow]

AGENTS = ("lesson", "robot", "body")
#: frames kept per expression: 20 read 98.0 % of the held-out faces (40 read 99.2 % and took 20 s more;
#: the 10 at the terminal read 93.6-95.0 %)
FRAMES = 20
#: seconds each timed expression is taken for: a view every 0.1 s, and the detector finds the rendered
#: face in 70-100 % of them (an angry face once in 34 of 49 views), so ~28 faces at the worst rate seen
EACH_S = 4
HELD_OUT = 100  #: rendered faces of each expression the enrolment never saw (another seed than the person's)


def enrol_at_a_terminal(endpoint: str, out: Path, frames: int) -> tuple[int, str]:
    """`cil enrol` with a terminal for its input (a pty), Enter pressed each time it asks: (exit code, output)."""
    controller, terminal = pty.openpty()
    child = subprocess.Popen([sys.executable, "-m", "cil.runtime.cli", "enrol", "--connect", endpoint, "--out",
                              str(out), "--frames", str(frames), "--settle-s", "1"], cwd=REPO, env=child_env(),
                             stdin=terminal, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    os.close(terminal)
    lines = []
    try:
        assert child.stdout is not None
        for line in child.stdout:
            lines.append(line)
            if line.rstrip().endswith("then press Enter"):
                os.write(controller, b"\n")
        code = child.wait(timeout=60.0)
    finally:
        os.close(controller)
        if child.poll() is None:
            child.kill()
            child.wait()
    return code, "".join(lines)


def held_out_accuracy(recogniser: ExpressionRecogniser, expressions: tuple[str, ...], size: tuple[int, int]) -> float:
    lesson = load_lesson()
    rng = np.random.default_rng(2027)
    right = total = 0
    for expression in expressions:
        for _ in range(HELD_OUT):
            frame, _ = render_view(lesson.face_shape(expression), rng, size)
            right += recogniser.recognise_expression(frame)[0] == expression
            total += 1
    return right / total


async def test_cil_enrol_enrols_the_stand_ins_person_timed_and_at_a_terminal_and_perception_reads_it(
        tmp_path: Path, endpoint: str) -> None:
    lesson = load_lesson()
    out = tmp_path / "person.npz"
    system = CilProcess("-v", "launch", "nao-ros2-enrol", "--listen", endpoint, "--out", str(tmp_path / "run"),
                        "--set", "launch.max_run_s=600")
    client = None
    try:
        await asyncio.to_thread(system.wait_for, rf"up: ({'|'.join(AGENTS)}) ", STARTUP_S, len(AGENTS))
        client = Client(ZenohSettings(connect=[endpoint]), "cil")
        prompts = client.subscribe(Keys.ENROL_PROMPT)
        await client.subscribed(Keys.ENROL_PROMPT)
        began = time.monotonic()
        enrolled = await asyncio.to_thread(run_cil, "enrol", "--connect", endpoint, "--out", str(out), "--frames",
                                           str(FRAMES), "--each-s", str(EACH_S), "--settle-s", "1", timeout=120.0)
        took_s = time.monotonic() - began
        asked, asked_output = await asyncio.to_thread(enrol_at_a_terminal, endpoint, tmp_path / "asked.npz", 10)
    finally:
        if client is not None:
            await client.close()
        system.signal(signal.SIGTERM)
        code = await asyncio.to_thread(system.wait, 60.0)
    assert enrolled.returncode == 0, enrolled.stdout + enrolled.stderr
    for k, expression in enumerate(lesson.expressions, start=1):
        assert f"show {expression} ({k}/{len(lesson.expressions)}) for {EACH_S + 1} s" in enrolled.stdout
        assert f"  {expression}: kept {FRAMES} frames" in enrolled.stdout
    assert [(p.expression, p.index, p.hold_s) for p in prompts.messages[:len(lesson.expressions)]] == [
        (e, k, EACH_S + 1.0) for k, e in enumerate(lesson.expressions, start=1)]
    asked_for = list(lesson.expressions) * 2  # timed, then at the terminal
    assert re.findall(r"the person shows (\w+) \(\d/5\)", system.output) == asked_for, system.output
    # each hold ended by the next prompt, a new view every 0.1 s of the robot's: dozens of them (the last
    # one, 61 s long, was still held when the system stopped)
    shown = re.findall(r"the person showed (\w+) \(\d/5\) in (\d+) views", system.output)
    assert [e for e, _ in shown] == asked_for[:-1] and all(int(views) >= 10 for _, views in shown), system.output
    assert code == 0, system.output
    assert asked == 0, asked_output  # at a terminal: each expression after Enter, the first 10 frames with a face
    for k, expression in enumerate(lesson.expressions, start=1):
        assert f"show {expression} ({k}/{len(lesson.expressions)}), then press Enter" in asked_output
        assert f"  {expression}: kept 10 frames (10 with a face of " in asked_output
    assert [p.hold_s for p in prompts.messages[len(lesson.expressions):]] == [61.0] * len(lesson.expressions)
    assert load_enrolment(tmp_path / "asked.npz").frames == dict.fromkeys(lesson.expressions, 10)

    enrolment = load_enrolment(out)
    assert enrolment.expressions == lesson.expressions and enrolment.lesson == "table1"
    assert enrolment.frames == dict.fromkeys(lesson.expressions, FRAMES)
    assert PerceptionAgent.check(PerceptionParams(faces=out, lesson=Path("table1"))) == []
    recogniser = ExpressionRecogniser(enrolment.classifier, ExpressionParams(crop=CropParams(size=enrolment.crop_size)))
    accuracy = held_out_accuracy(recogniser, lesson.expressions, (320, 240))
    at_terminal = load_enrolment(tmp_path / "asked.npz")
    little = held_out_accuracy(ExpressionRecogniser(at_terminal.classifier), lesson.expressions, (320, 240))
    print(f"enrolled {FRAMES} frames x {len(lesson.expressions)} expressions in {took_s:.1f} s; "
          f"held-out rendered faces read right: {accuracy:.1%} (10 frames each, at the terminal: {little:.1%})")
    assert accuracy >= 0.95
