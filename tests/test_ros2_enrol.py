"""`cil enrol` against the stand-in NAO, as a user runs it: `cil launch nao-ros2-enrol` (the lesson, the
stand-in with its scripted person, the ROS 2 body) and `cil enrol --connect` beside it, two real
processes on a free port. The person holds each face the tool asks for before the stand-in's camera;
the file the tool writes, read by perception's recogniser, reads held-out rendered faces of the
person's expressions. Real Zenoh on loopback, the real detector and Eigenfaces."""

from __future__ import annotations

import asyncio
import re
import signal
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
from tests.support.processes import STARTUP_S, CilProcess, run_cil

pytestmark = [pytest.mark.integration, pytest.mark.slow]

AGENTS = ("lesson", "robot", "body")
FRAMES = 40
HELD_OUT = 100  #: rendered faces of each expression the enrolment never saw (another seed than the person's)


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


async def test_cil_enrol_enrols_the_stand_ins_person_and_perception_reads_it(tmp_path: Path, endpoint: str) -> None:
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
                                           str(FRAMES), "--each-s", "5", "--settle-s", "1", timeout=120.0)
        took_s = time.monotonic() - began
    finally:
        if client is not None:
            await client.close()
        system.signal(signal.SIGTERM)
        code = await asyncio.to_thread(system.wait, 60.0)
    assert enrolled.returncode == 0, enrolled.stdout + enrolled.stderr
    for k, expression in enumerate(lesson.expressions, start=1):
        assert f"show {expression} ({k}/{len(lesson.expressions)}) for 6 s" in enrolled.stdout
        assert f"  {expression}: kept {FRAMES} frames" in enrolled.stdout
    assert [(p.expression, p.index, p.hold_s) for p in prompts.messages] == [
        (e, k, 6.0) for k, e in enumerate(lesson.expressions, start=1)]
    shown = re.findall(r"the person shows (\w+) \((\d)/5\)", system.output)
    assert [e for e, _ in shown] == list(lesson.expressions), system.output  # each prompt answered, in turn
    assert code == 0, system.output

    enrolment = load_enrolment(out)
    assert enrolment.expressions == lesson.expressions and enrolment.lesson == "table1"
    assert enrolment.frames == dict.fromkeys(lesson.expressions, FRAMES)
    assert PerceptionAgent.check(PerceptionParams(faces=out, lesson=Path("table1"))) == []
    recogniser = ExpressionRecogniser(enrolment.classifier, ExpressionParams(crop=CropParams(size=enrolment.crop_size)))
    accuracy = held_out_accuracy(recogniser, lesson.expressions, (320, 240))
    print(f"enrolled {FRAMES} frames x {len(lesson.expressions)} expressions in {took_s:.1f} s; "
          f"held-out rendered faces read right: {accuracy:.1%}")
    assert accuracy >= 0.95
