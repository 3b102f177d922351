"""`cil launch nao-ros2` as a user runs it, a real `cil launch` process: the stand-in NAO (an agent)
and its scripted person teach a small fold by hand over ROS 2 topics, nobody marking anything on
the cil bus; the robot learns it, recognises the held-out demonstrations, performs each concept
through `/joint_angles` and gets the person's reaction to it; the evaluator writes the results and
ends the run. Meanwhile the ROS 2 graph the launch made is read from the same bus."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest

from cil.runtime.ros2.endpoints import graph_tokens
from cil.runtime.ros2.names import GraphEntity, parse_token
from cil.runtime.settings import ZenohSettings
from cil.testing import Client, eventually
from tests.support.processes import STARTUP_S, CilProcess

pytestmark = [pytest.mark.integration, pytest.mark.slow]

AGENTS = ("lesson", "robot", "body", "perception", "memory", "hand", "evaluator")
#: a fold of three concepts (happiness by a face, love by a caress, anger by a face): 6 lessons, 3 questions
FOLD = ['agents.robot.params.person.actions=["fist_up_down", "heart_sign", "strike_right"]',
        "agents.robot.params.person.per_action=3", "agents.robot.params.person.folds=3",
        "agents.robot.params.person.fold=0", "agents.perception.params.per_expression=60"]


async def test_cil_launch_nao_ros2_teaches_a_fold_by_hand_and_the_robot_shows_what_it_learned(
        tmp_path: Path, endpoint: str) -> None:
    sets = [arg for setting in FOLD for arg in ("--set", setting)]
    system = CilProcess("launch", "nao-ros2", "--listen", endpoint, "--out", str(tmp_path / "run"),
                        "--set", "launch.max_run_s=300", *sets)
    client = None
    graph: list[GraphEntity] = []
    try:
        await asyncio.to_thread(system.wait_for, rf"up: ({'|'.join(AGENTS)}) ", STARTUP_S, len(AGENTS))
        client = Client(ZenohSettings(connect=[endpoint]), "cil")

        def both_nodes_listed() -> bool:  # the graph as `ros2 node list` reads it, once the router has it all
            graph[:] = [parse_token(key) for key in graph_tokens(client.session, 0, timeout_s=0.5)]
            return {"cil_body", "naoqi_driver"} <= {entity.node for entity in graph if entity.kind == "NN"}

        await eventually(both_nodes_listed, timeout=20.0, what="the body's and the stand-in's nodes in the ROS 2 graph")
        await client.close()
        client = None
        code = await asyncio.to_thread(system.wait, 300.0)  # the evaluator ends the run
    finally:
        if client is not None:
            await client.close()
        system.kill()  # only if it is still running (a failure above)
    assert code == 0 and "run completed" in system.output, system.output
    assert ("MP", "cil_body", "/joint_angles") in {(e.kind, e.node, e.topic) for e in graph}
    assert ("MP", "naoqi_driver", "/joint_states") in {(e.kind, e.node, e.topic) for e in graph}
    results = json.loads(next((tmp_path / "run").rglob("results.json")).read_text())
    fold = results["folds"][0]
    assert (fold["n_test"], fold["accuracy"]) == (3, 1.0), fold
    regeneration = results["regeneration"][0]
    assert sorted(regeneration) == ["anger", "happiness", "love"]
    assert all(r["success"] for r in regeneration.values()), regeneration
