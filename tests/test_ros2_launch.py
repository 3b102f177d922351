"""`cil launch nao-ros2`: the stand-in NAO started with the system (an agent), met by the ROS 2 body
on the launcher's router. Run as a user would run it, a real `cil launch` process; the test's client
commands a motion on the cil bus and watches the body's joint states reach its goal, and reads the
ROS 2 graph the launch made from the same bus."""

from __future__ import annotations

import asyncio
import signal
from pathlib import Path

import numpy as np
import pytest

from cil.messages import JointTrajectoryCommand, Keys
from cil.runtime.ros2.endpoints import graph_tokens
from cil.runtime.ros2.names import GraphEntity, parse_token
from cil.runtime.settings import ZenohSettings
from cil.runtime.wire import NDArray
from cil.sim.nao_model import PERCEIVED_JOINTS
from cil.testing import Client, eventually
from tests.support.processes import STARTUP_S, CilProcess

pytestmark = [pytest.mark.integration, pytest.mark.slow]

AGENTS = ("lesson", "robot", "body", "perception", "memory")


async def test_cil_launch_nao_ros2_closes_the_loop_with_the_stand_in(tmp_path: Path, endpoint: str) -> None:
    system = CilProcess("launch", "nao-ros2", "--listen", endpoint, "--out", str(tmp_path / "run"),
                        "--set", "launch.max_run_s=600")
    client = None
    try:
        await asyncio.to_thread(system.wait_for, rf"up: ({'|'.join(AGENTS)}) ", STARTUP_S, len(AGENTS))
        client = Client(ZenohSettings(connect=[endpoint]), "cil")
        states = client.subscribe(Keys.JOINT_STATES)
        rest = await states.next(timeout=30.0)
        await client.subscribed(Keys.JOINT_TRAJECTORY)
        goal = np.array([0.6, -0.6, 1.0, 0.6])
        rows = np.linspace(np.array(rest.positions), goal, 21)  # 1 s at 20 Hz
        client.publish(Keys.JOINT_TRAJECTORY, JointTrajectoryCommand(
            command_id="reach", rate_hz=20.0, names=PERCEIVED_JOINTS, positions=NDArray.from_numpy(rows)))
        reached = await states.until(lambda s: np.allclose(s.positions, goal, atol=0.05), timeout=20.0,
                                     what="the stand-in's arm at the goal")
        graph: list[GraphEntity] = []

        def both_nodes_listed() -> bool:  # the graph as `ros2 node list` reads it, once the router has it all
            graph[:] = [parse_token(key) for key in graph_tokens(client.session, 0, timeout_s=0.5)]
            return {"cil_body", "naoqi_driver"} <= {entity.node for entity in graph if entity.kind == "NN"}

        await eventually(both_nodes_listed, what="the body's and the stand-in's nodes in the ROS 2 graph")
    finally:
        if client is not None:
            await client.close()
        system.signal(signal.SIGTERM)
        code = await asyncio.to_thread(system.wait, 60.0)
    assert reached.stamp > rest.stamp
    assert ("MP", "cil_body", "/joint_angles") in {(e.kind, e.node, e.topic) for e in graph}
    assert ("MP", "naoqi_driver", "/joint_states") in {(e.kind, e.node, e.topic) for e in graph}
    assert "down: robot" in system.output and code == 0, system.output
