"""Malformed payloads on every key the agents listen or answer on: each is refused with an
error report on the documented error key, every agent keeps answering, the memory is unchanged."""

from __future__ import annotations

import asyncio
import base64
import json
from collections import Counter

import numpy as np
import pytest
import zenoh

from cil.agents.body.agent import BodyAgent
from cil.agents.evaluator.agent import EvaluatorAgent
from cil.agents.memory.agent import MemoryAgent
from cil.agents.perception.agent import PerceptionAgent
from cil.agents.responder.agent import ResponderAgent
from cil.agents.teacher.agent import TeacherAgent
from cil.runtime.agent import Agent
from cil.messages import Keys
from cil.runtime.schemas import AgentInfo, Empty, ErrorReport, RuntimeKeys
from cil.runtime.wire import Image, NDArray
from tests.conftest import eventually

pytestmark = [pytest.mark.reliability, pytest.mark.integration, pytest.mark.slow]

RNG = np.random.default_rng(1234)
RANDOM_PER_KEY = 70


def nd(array: np.ndarray) -> dict:
    return json.loads(NDArray.from_numpy(array).model_dump_json())


def demo(sequence: dict, effect: object = "angry") -> dict:
    return {"version": 1, "demo_id": "fuzz", "source": "teacher", "sequence": sequence, "joints": ["a"] * 4,
            "effect": effect, "confidence": 0.5, "stamp_begin": 0.0, "stamp_end": 1.0}


def nan_array(shape=(50, 4)) -> dict:
    x = np.ones(shape)
    x[3, 1] = np.nan
    return nd(x)


VALID = {  # one valid payload per key, to truncate, mis-version and mis-type
    "JOINT_STATES": {"version": 1, "stamp": 0.0, "seq": 0, "names": ["a"], "positions": [0.1]},
    "MOTION": {"version": 1, "command_id": "c", "phase": "begin", "stamp": 0.0, "kind": "guided", "by": "teacher"},
    "HAND_PATH": {"version": 1, "command_id": "c", "rate_hz": 100.0, "points": nd(np.zeros((5, 3)))},
    "JOINT_TRAJECTORY": {"version": 1, "command_id": "c", "rate_hz": 50.0, "names": ["a"], "positions": nd(np.zeros((5, 1)))},
    "TOUCH": {"version": 1, "duration_s": 0.5},
    "DEMO_MARKS": {"version": 1, "demo_id": "d", "phase": "begin", "stamp": 0.0},
    "SCENE_VIEW": {"version": 1, "stamp": 0.0, "source": "s", "image": json.loads(Image.from_bgr(np.zeros((4, 4, 3), np.uint8)).model_dump_json())},
    "TACTILE": {"version": 1, "stamp": 0.0, "pressed": True},
    "DEMONSTRATIONS": demo(nd(np.zeros((50, 4)))),
    "EPISODES": {"version": 1, "episode": "e", "phase": "begin", "demos": 1},
    "SCORES": {"version": 1, "demo_id": "d", "predicted": None, "effect": None, "score": 0, "log_likelihood": None, "learned": False},
    "EVAL_LABELS": {"version": 1, "demo_id": "d", "action": "strike_right"},
    "EPISODE_REPORTS": {"version": 1, "episode": "e", "demonstrations": 0, "wm_size": 0, "ltm_size": 0, "prototypes_per_effect": {}, "prototype_effects": [], "prototype_distances": nd(np.zeros((0, 0))), "regeneration": []},
}

#: Payloads that decode but mean nothing valid: refused by the agent's own checks.
SEMANTIC = {
    "JOINT_STATES": [{**VALID["JOINT_STATES"], "positions": [0.1, 0.2]}, {**VALID["JOINT_STATES"], "positions": ["NaN"]}],
    "MOTION": [{**VALID["MOTION"], "phase": "end", "command_id": f"never-began-{i}"} for i in range(3)],
    "HAND_PATH": [{**VALID["HAND_PATH"], "points": nan_array((20, 3))}, {**VALID["HAND_PATH"], "points": nd(np.zeros((5, 2)))},
                  {**VALID["HAND_PATH"], "points": nd(np.zeros((0, 3)))}],
    "JOINT_TRAJECTORY": [{**VALID["JOINT_TRAJECTORY"], "names": ["RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll"], "positions": nan_array()},
                         {**VALID["JOINT_TRAJECTORY"], "names": ["x", "y", "z", "w"], "positions": nd(np.zeros((5, 4)))}],
    "TOUCH": [{"version": 1, "duration_s": -1.0}, {"version": 1, "duration_s": 1e9}],
    "DEMO_MARKS": [{**VALID["DEMO_MARKS"], "phase": "end", "demo_id": f"never-began-{i}"} for i in range(3)],
    "SCENE_VIEW": [{**VALID["SCENE_VIEW"], "image": {"width": 64, "height": 64, "encoding": "png", "data": base64.b64encode(b"\x89PNG garbage").decode()}},
                   {**VALID["SCENE_VIEW"], "image": {"width": 4000, "height": 4000, "encoding": "bgr8", "data": "AAAA"}},
                   {**VALID["SCENE_VIEW"], "image": json.loads(Image.from_bgr(np.zeros((1200, 1200), np.uint8)).model_dump_json())}],
    "DEMONSTRATIONS": [demo(nan_array()), demo(nd(np.zeros((1, 4)))), demo(nd(np.zeros((100_000, 4)))),
                       demo(nd(np.zeros((50, 20)))), demo(nd(np.zeros(50))), demo(nd(np.zeros((50, 4))), "NOT AN EFFECT!"),
                       demo(nd(np.zeros((50, 4))), ""), demo({"dtype": "float64", "shape": [50, 4], "data": "@@@@"})],
}

#: Who must refuse what arrives on each key (other subscribers may refuse it too).
REFUSER = {"JOINT_STATES": "perception", "MOTION": "responder", "HAND_PATH": "body", "JOINT_TRAJECTORY": "body",
           "TOUCH": "body", "DEMO_MARKS": "perception", "SCENE_VIEW": "perception", "TACTILE": "perception",
           "DEMONSTRATIONS": "memory", "EPISODES": "memory", "SCORES": "evaluator", "EVAL_LABELS": "evaluator",
           "EPISODE_REPORTS": "evaluator"}


def malformed(name: str) -> list[bytes]:
    valid = json.dumps(VALID[name]).encode()
    other = json.dumps(VALID["TACTILE" if name != "TACTILE" else "TOUCH"]).encode()
    out = [RNG.bytes(int(RNG.integers(1, 300))) for _ in range(RANDOM_PER_KEY)]
    out += [valid[: int(RNG.integers(1, len(valid)))] for _ in range(5)]  # truncated JSON
    out += [json.dumps({**VALID[name], "version": v}).encode() for v in (0, 2, "1")]  # wrong version
    out += [other, b"", b"null", b"[]", b"{}", json.dumps({**VALID[name], "extra": 1}).encode()]  # wrong schema
    out += [json.dumps(p).encode() for p in SEMANTIC.get(name, [])]
    return [p for p in out if not _valid(name, p)]  # e.g. {} is a valid TouchRequest: all defaults


def _valid(name: str, payload: bytes) -> bool:
    try:
        getattr(Keys, name).message.model_validate_json(payload)
    except ValueError:
        return False
    return name not in SEMANTIC or json.loads(payload) not in SEMANTIC[name]


class Listener(Agent):
    subscribes = (RuntimeKeys.ERRORS,)
    calls = (Keys.SNAPSHOT, RuntimeKeys.AGENT_INFO)

    async def setup(self) -> None:
        self.reports: list[ErrorReport] = []
        self.bus.subscribe(RuntimeKeys.ERRORS, self._report)

    async def _report(self, report: ErrorReport) -> None:
        self.reports.append(report)


async def test_fuzzed_payloads_are_refused_and_nothing_changes(agents, tmp_path):
    listener = await agents.start(Listener, "fuzzer")
    await agents.start(BodyAgent, "body")
    await agents.start(ResponderAgent, "responder", ResponderAgent.Params(templates_per_action=1))
    await agents.start(PerceptionAgent, "perception", PerceptionAgent.Params(per_expression=20))
    await agents.start(MemoryAgent, "memory", MemoryAgent.Params(snapshot=tmp_path / "mem.npz", regenerate=False))
    await agents.start(EvaluatorAgent, "evaluator")
    await agents.start(TeacherAgent, "teacher", TeacherAgent.Params(wait_for_agents=["nobody"], startup_timeout_s=600))
    before = await listener.bus.request(Keys.SNAPSHOT, Empty(), timeout=10)
    await asyncio.sleep(0.5)

    # Zenoh's default put is congestion control DROP: under load some payloads never left this
    # process, and "every payload refused" waited for them in vain. BLOCK, as any lossless sender.
    sent: Counter[str] = Counter()
    for name in REFUSER:
        key = getattr(Keys, name).key("test")
        publisher = listener.bus.declare(listener.bus.session.declare_publisher(
            key, congestion_control=zenoh.CongestionControl.BLOCK))
        for payload in malformed(name):
            publisher.put(payload)
            sent[key] += 1

    refused_queries = 0
    service_payloads = [RNG.bytes(64) for _ in range(10)] + [b'{"version": 2}', b'{"sequence": 1}']
    services = [(Keys.RECOGNIZE.key("test"), service_payloads + [
                    json.dumps({"version": 1, "sequence": nan_array()}).encode(),
                    json.dumps({"version": 1, "sequence": nd(np.zeros((1, 4)))}).encode()]),
                (Keys.GENERATE.key("test"), service_payloads + [b'{"version": 1, "effect": "nosuch"}',
                                                                b'{"version": 1, "effect": "Bad Effect"}']),
                (Keys.SNAPSHOT.key("test"), service_payloads),
                (Keys.MEMORY_LEARN.key("test"), service_payloads + [json.dumps(p).encode() for p in SEMANTIC["DEMONSTRATIONS"]]),
                (Keys.CAMERA_SNAPSHOT.key("test"), service_payloads + [b'{"version": 1, "width": 100000}']),
                (Keys.ARM.key("test"), service_payloads + [b'{"version": 1, "holder": "", "take": true}']),
                (RuntimeKeys.AGENT_INFO.key("test", agent="memory"), service_payloads)]
    for key, payloads in services:
        for payload in payloads:
            replies = await listener.bus.query(key, payload, timeout=10)
            assert replies and replies[0].err is not None, (key, payload[:60])
            error = ErrorReport.model_validate_json(replies[0].err.payload.to_bytes())
            assert error.error and error.key == key
            refused_queries += 1
            sent[key] += 1

    def refused_by(agent: str, key: str) -> int:
        return sum(1 for r in listener.reports if r.agent == agent and r.key == key)

    def missing() -> dict[str, tuple[int, int]]:
        return {n: (refused_by(a, getattr(Keys, n).key("test")), sent[getattr(Keys, n).key("test")])
                for n, a in REFUSER.items() if refused_by(a, getattr(Keys, n).key("test")) < sent[getattr(Keys, n).key("test")]}

    try:
        await eventually(lambda: not missing(), timeout=60, what="every payload refused")
    except AssertionError:
        raise AssertionError(f"refused/sent per key: {missing()}") from None
    total = sum(sent.values())
    assert total >= 1000
    for name, agent in REFUSER.items():
        key = getattr(Keys, name).key("test")
        assert refused_by(agent, key) == sent[key], (name, refused_by(agent, key), sent[key])
    assert all(r.error for r in listener.reports)

    for name in ("body", "responder", "perception", "memory", "evaluator", "teacher"):
        info = await listener.bus.request(RuntimeKeys.AGENT_INFO, Empty(), agent=name, timeout=5)
        assert isinstance(info, AgentInfo) and info.name == name
    after = await listener.bus.request(Keys.SNAPSHOT, Empty(), timeout=10)
    assert after.state.model_copy(update={"last_event": ""}) == before.state.model_copy(update={"last_event": ""})
    assert after.state.demonstrations == 0 and after.state.concepts == ()
    print(f"fuzz: {total} payloads ({refused_queries} queries) refused, {len(listener.reports)} error reports")
