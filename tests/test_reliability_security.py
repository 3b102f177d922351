"""Security: with [security] enabled, only listed identities may publish demonstrations and motor
commands. An unauthenticated peer cannot connect, an authenticated but unlisted one is refused by
the router's access control (memory unchanged, body still), an authorised `cil attach` works."""

from __future__ import annotations

import asyncio
import json
import signal

import numpy as np
import pytest

from runtime.agent import open_session
from runtime.bus import Bus
from runtime.config import ZenohSettings, credentials_extra
from runtime.schemas import DemonstrationEvent, Empty, HandPathCommand, Keys, MotionStatus
from runtime.wire import NDArray
from tests.support.processes import CilProcess
from tests.test_live_system import ACTIONS, small_config

pytestmark = [pytest.mark.reliability, pytest.mark.integration, pytest.mark.slow]

USERS = {"launcher": "l-secret", "body": "b-secret", "responder": "r-secret", "perception": "p-secret",
         "memory": "m-secret", "evaluator": "e-secret", "teacher2": "t-secret", "intruder": "i-secret",
         "observer": "o-secret"}

SECURITY = """
[security]
enabled = true
credentials = "credentials.txt"
publishers = { "perception/demonstrations" = ["perception"], "body/cmd/**" = ["teacher2", "memory", "responder"], "teacher/**" = ["teacher2"] }
"""


def secure_config(tmp_path, endpoint):
    (tmp_path / "credentials.txt").write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    text = small_config(tmp_path, endpoint, sink="off", teacher=False).read_text()
    for name in ("body", "responder", "perception", "memory", "evaluator"):
        text = text.replace(f'name = "{name}"\n', f'name = "{name}"\nuser = "{name}"\n')
    path = tmp_path / "secure.toml"
    path.write_text(text + SECURITY)
    return path


def client(endpoint: str, user: str) -> Bus:
    session = open_session(ZenohSettings(mode="client", connect=[endpoint], extra=credentials_extra(user, USERS[user])))
    return Bus(session, "small", f"test-{user}")


async def test_only_listed_identities_may_teach_or_move_the_robot(tmp_path, endpoint):
    system = CilProcess("launch", str(secure_config(tmp_path, endpoint)), "--out", str(tmp_path / "run"))
    observer = intruder = None
    try:
        system.wait_for("up: memory", 60)
        system.wait_for("up: body", 60)
        observer = client(endpoint, "observer")
        before = (await observer.request(Keys.SNAPSHOT, Empty(), timeout=10)).state

        # no credentials: the router does not even let it connect
        anonymous = CilProcess("attach", "agents.teacher.agent:TeacherAgent", "--connect", endpoint, "--mode", "client",
                               "--namespace", "small", "--param", "wait_for_agents=[]")
        assert await asyncio.to_thread(anonymous.wait, 60) != 0
        assert "Unable to connect" in anonymous.output

        # authenticated but not listed: its demonstrations and motor commands are dropped by the router
        intruder = client(endpoint, "intruder")
        motions: list[MotionStatus] = []

        async def on_motion(msg: MotionStatus) -> None:
            motions.append(msg)

        intruder.subscribe(Keys.MOTION, on_motion)
        await asyncio.sleep(0.5)
        x = np.zeros((60, 4)) + np.linspace(0, 1, 60)[:, None]
        for k in range(5):
            intruder.publish(Keys.DEMONSTRATIONS, DemonstrationEvent(
                demo_id=f"evil-{k}", source="teacher", sequence=NDArray.from_numpy(x), joints=("a", "b", "c", "d"),
                effect="angry", confidence=1.0, stamp_begin=0, stamp_end=1))
            intruder.publish(Keys.HAND_PATH, HandPathCommand(command_id=f"evil-{k}", rate_hz=100.0,
                                                             points=NDArray.from_numpy(np.full((50, 3), 0.1))))
        await asyncio.sleep(2.0)
        after = (await observer.request(Keys.SNAPSHOT, Empty(), timeout=10)).state
        assert after.demonstrations == before.demonstrations == 0
        assert motions == []

        # an authorised identity teaches, over the network, through the same router
        teacher = CilProcess("attach", "agents.teacher.agent:TeacherAgent", "--connect", endpoint, "--mode", "client",
                             "--namespace", "small", "--name", "teacher2", "--user", "teacher2",
                             "--param", "per_action=1", "--param", "protocol=train_all",
                             "--param", "announce_episodes=false", "--param", f"actions={json.dumps(ACTIONS)}",
                             env={"CIL_PASSWORD": USERS["teacher2"]})
        assert await asyncio.to_thread(teacher.wait, 120) == 0, teacher.output
        learned = (await observer.request(Keys.SNAPSHOT, Empty(), timeout=10)).state
        assert learned.demonstrations == len(ACTIONS)
        assert len(motions) == 2 * len(ACTIONS)  # begin and end of each guided demonstration
    finally:
        for bus in (observer, intruder):
            if bus is not None:
                await bus.close()
                bus.session.close()
        system.signal(signal.SIGTERM)
        system.wait(15)
