"""A lesson of one's own, live: a new gesture (wave) and a new face (surprised) given as a file run
through the whole system, no Python edited; the lesson agent serves it, and an agent that joins
without being told teaches by it."""

from __future__ import annotations

import asyncio
import json
import logging

import pytest
import zenoh

from cil.agents.lesson.agent import LessonAgent
from cil.behaviours.lesson import load_lesson
from cil.behaviours.lesson_source import lesson_in_force
from cil.messages import Keys, LessonReply
from cil.runtime.agent import Agent
from tests.support.processes import REPO, CilProcess
from tests.test_live_system import FOLDS, PER_ACTION, foreign_lines, small_config

WAVE = REPO / "examples" / "lessons" / "wave.toml"
ACTIONS = ["strike_right", "heart_sign", "wave"]  # anger, love (a touch) and the new surprise (a new face)


class Joiner(Agent):
    """A user's agent that joins a running system and teaches by whatever lesson it serves."""

    calls = (Keys.LESSON,)

    async def setup(self) -> None:
        self.lesson = await lesson_in_force(self.bus, None, self.log)


@pytest.mark.integration
async def test_the_lesson_agent_serves_the_lesson_to_a_raw_client_and_to_an_agent_that_joins(agents, endpoint):
    await agents.start(LessonAgent, "lesson", {"lesson": str(WAVE)})
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(conf) as session:  # no cil code on this side of the wire; off the loop the agent answers on
        replies = await asyncio.to_thread(lambda: list(session.get(Keys.LESSON.key(agents.namespace), payload=b"{}",
                                                                    timeout=5)))
    assert len(replies) == 1 and replies[0].ok is not None
    raw = json.loads(replies[0].ok.payload.to_bytes())
    assert raw["source"] == str(WAVE) and raw["lesson"]["concept"][-1]["name"] == "surprise"
    assert raw["lesson"]["gesture"]["wave"]["times"][0] == 0.8 and raw["lesson"]["face"]["surprised"]["mouth_open"] == 0.3
    assert LessonReply.model_validate(raw).lesson == load_lesson(WAVE)
    joiner = await agents.start(Joiner, "joiner")
    assert joiner.lesson == load_lesson(WAVE)


@pytest.mark.integration
async def test_an_agent_that_finds_no_lesson_served_teaches_table_i(agents, caplog):
    with caplog.at_level(logging.INFO):
        joiner = await agents.start(Joiner, "joiner")
    assert joiner.lesson == load_lesson("table1")
    assert any("no lesson served on the bus" in r.getMessage() for r in caplog.records)


@pytest.mark.integration
@pytest.mark.slow
def test_a_new_gesture_and_face_from_a_lesson_file_are_learned_reproduced_and_recognised(tmp_path, endpoint):
    run_dir = tmp_path / "run"
    config = small_config(tmp_path, endpoint, sink="off", actions=ACTIONS, lesson=WAVE)
    proc = CilProcess("launch", str(config), "--out", str(run_dir))
    try:
        assert proc.wait(200) == 0, proc.output
    finally:
        proc.kill()
    assert not foreign_lines(proc.lines), proc.output
    fold = json.loads((run_dir / "results.json").read_text())["folds"][0]
    assert fold["accuracy"] == 1.0 and fold["n_test"] == len(ACTIONS) * PER_ACTION // FOLDS
    # every concept, the new one included, performed by the robot and recognised by the third agent
    assert set(fold["regeneration"]) == {"anger", "love", "surprise"}
    assert all(r["success"] for r in fold["regeneration"].values()), fold["regeneration"]
    # The new concept is one the memory knows (recognised and performed above). Whether its six
    # training demonstrations already form a prototype is a chance of the data: the cut-off
    # mu - K sigma must leave three exemplars in one cluster (on synthetic gestures, six of one action
    # gave no prototype in 1 of 6 seeds with the defaults before issue 22 and after it).
    assert "surprise" in fold["prototypes_per_concept"]
