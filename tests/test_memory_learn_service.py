"""memory/learn: a way in that cannot lose data silently. A raw zenoh-python client (no cil code on
its side of the wire) hands the memory 200 demonstrations as fast as it can, some twice, retrying
whatever got no answer: every one is acknowledged with its score and learned exactly once. The
docs' own raw example runs as written; a bad demonstration gets an error reply."""

from __future__ import annotations

import asyncio
import base64
import json
import re
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zenoh

from cil.agents.memory.agent import MemoryAgent
from cil.experiment.synthetic import gesture
from cil.messages import Keys, RecognitionScore
from cil.runtime.schemas import Empty, ErrorReport
from tests.support.agents import Observer
from tests.support.processes import REPO, child_env

pytestmark = [pytest.mark.reliability, pytest.mark.integration, pytest.mark.slow]

ACTIONS = {"strike_right": "angry", "hit_head": "unhappy", "heart_sign": "love"}


def raw_demo(k: int, x: np.ndarray, effect: str) -> bytes:
    """A DemonstrationEvent built by hand, as a client in any language would."""
    return json.dumps({
        "version": 1, "demo_id": f"raw-{k:04d}", "source": "teacher", "episode": "raw", "learn": True,
        "sequence": {"dtype": "float64", "shape": list(x.shape), "data": base64.b64encode(x.astype("<f8").tobytes()).decode()},
        "joints": ["RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll"], "effect": effect,
        "confidence": 1.0, "stamp_begin": 0.0, "stamp_end": len(x) / 50.0}).encode()


class RawLearner:
    """Sends every demonstration at once (no waiting between gets), gathers the replies."""

    def __init__(self, endpoint: str) -> None:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps("client"))
        conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        self.session = zenoh.open(conf)
        self.lock = threading.Lock()
        self.answers: dict[str, list[dict]] = {}
        self.errors: list[str] = []
        self.unanswered: set[str] = set()
        self.gets = 0

    def send(self, demo_id: str, payload: bytes, timeout: float) -> None:
        got: list[zenoh.Reply] = []

        def finished() -> None:
            with self.lock:
                answered = False
                for reply in got:
                    if reply.ok is not None:
                        self.answers.setdefault(demo_id, []).append(json.loads(reply.ok.payload.to_bytes()))
                        answered = True
                    elif reply.err.payload.to_bytes().startswith(b"{"):  # an ErrorReport: refused
                        self.errors.append(reply.err.payload.to_bytes().decode())
                        answered = True
                if not answered:  # nothing, or Zenoh's own "Timeout" error: no answer in time
                    self.unanswered.add(demo_id)

        with self.lock:
            self.gets += 1
        self.session.get("test/memory/learn", zenoh.handlers.Callback(got.append, finished), payload=payload,
                         timeout=timeout)


async def test_200_demonstrations_through_memory_learn_each_acknowledged_and_learned_once(agents, tmp_path):
    await agents.start(MemoryAgent, "memory", MemoryAgent.Params(regenerate=False, snapshot=tmp_path / "mem"))
    observer = await agents.start(Observer, "observer")
    rng = np.random.default_rng(5)
    names = list(ACTIONS)
    demos = {f"raw-{k:04d}": raw_demo(k, gesture(names[k % 3], rng), ACTIONS[names[k % 3]]) for k in range(200)}
    client = RawLearner(agents.endpoint)
    try:
        await asyncio.sleep(0.5)
        started = time.monotonic()
        # as fast as possible, with a timeout shorter than the whole takes to learn: the later ones
        # time out and are asked again (the retries); 40 are also sent twice at once
        for demo_id, payload in demos.items():
            client.send(demo_id, payload, timeout=3.0)
        for demo_id in list(demos)[:40]:
            client.send(demo_id, demos[demo_id], timeout=3.0)
        deadline = started + 240
        retries = 0
        while time.monotonic() < deadline:
            await asyncio.sleep(1.0)
            with client.lock:
                answered = set(client.answers)
                lost, client.unanswered = client.unanswered - answered, set()
            if answered == set(demos):
                break
            for demo_id in sorted(lost):  # no answer within the get's timeout: ask again
                client.send(demo_id, demos[demo_id], timeout=20.0)
                retries += 1
        elapsed = time.monotonic() - started
        assert set(client.answers) == set(demos), f"{len(client.answers)}/200 acknowledged in {elapsed:.0f} s"
        assert client.errors == []
        scores = {d: [RecognitionScore.model_validate(a) for a in answers] for d, answers in client.answers.items()}
        assert all(len({s.model_dump_json() for s in s_list}) == 1 for s_list in scores.values())  # same answer
        assert all(s_list[0].demo_id == d and s_list[0].learned for d, s_list in scores.items())
        assert retries > 0  # the retry path was taken
        state = (await observer.bus.request(Keys.SNAPSHOT, Empty(), timeout=30)).state
        assert state.demonstrations == 200  # each learned exactly once, duplicates and retries included
        assert {c.effect for c in state.concepts} == set(ACTIONS.values())
        # the same demonstrations again: answered from the record, nothing learned twice
        for demo_id in list(demos)[:5]:
            client.send(demo_id, demos[demo_id], timeout=20.0)
        await asyncio.sleep(2.0)
        assert (await observer.bus.request(Keys.SNAPSHOT, Empty(), timeout=30)).state.demonstrations == 200
        print(f"memory/learn: 200 demonstrations acknowledged in {elapsed:.1f} s ({client.gets} gets, "
              f"{retries} retries after a timeout, 40 early duplicates)")
    finally:
        client.session.close()


async def test_a_bad_demonstration_gets_an_error_reply(agents, tmp_path):
    await agents.start(MemoryAgent, "memory", MemoryAgent.Params(regenerate=False, snapshot=tmp_path / "mem"))
    observer = await agents.start(Observer, "observer")
    await asyncio.sleep(0.3)
    x = np.zeros((2, 4))
    bad = [raw_demo(0, x, "angry"),  # too short
           raw_demo(1, np.ones((50, 4)), "Not An Effect"),
           json.dumps({**json.loads(raw_demo(2, np.ones((50, 4)), "angry")), "source": "self"}).encode()]
    for payload in bad:
        replies = await observer.bus.query(Keys.MEMORY_LEARN.key("test"), payload, timeout=10)
        assert len(replies) == 1 and replies[0].err is not None
        assert ErrorReport.model_validate_json(replies[0].err.payload.to_bytes()).error
    assert (await observer.bus.request(Keys.SNAPSHOT, Empty(), timeout=10)).state.demonstrations == 0


def wire_example() -> str:
    text = (REPO / "docs" / "wire.md").read_text()
    match = re.search(r"<!-- memory/learn example -->\n```python\n(.*?)```", text, re.S)
    assert match, "docs/wire.md lost its memory/learn example"
    return match.group(1)


async def test_the_docs_raw_example_teaches_the_memory(agents, tmp_path):
    await agents.start(MemoryAgent, "memory", MemoryAgent.Params(regenerate=False, snapshot=tmp_path / "mem"))
    observer = await agents.start(Observer, "observer")
    code = wire_example()
    assert len(code.strip().splitlines()) <= 26
    code = code.replace("tcp/127.0.0.1:7447", agents.endpoint).replace('"cil/memory/learn"', '"test/memory/learn"')
    out = await asyncio.to_thread(subprocess.run, [sys.executable, "-c", code], cwd=tmp_path, env=child_env(),
                                  capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout + out.stderr
    learned = (await observer.bus.request(Keys.SNAPSHOT, Empty(), timeout=10)).state.demonstrations
    assert learned == len(out.stdout.strip().splitlines()) >= 6
