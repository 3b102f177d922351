"""A user's agent, with its own message, topic and service (defined here, not in cil.messages),
attaches to a running system and is treated exactly like the project's own: `cil keys --connect`
lists its keys with their schemas, `cil call` calls its service, `cil pub` reaches it, `cil echo`
prints its topic, and recordings started before it attached (the launcher's and `cil record`'s)
hold its schema and policy."""

from __future__ import annotations

import json
import signal
import subprocess

import pytest
from pydantic import Field

from cil.runtime.agent import Agent
from cil.runtime.bag.channels import ChannelFacts
from cil.runtime.bag.mcapio import iter_messages, read_summary
from cil.runtime.schemas import Delivery, Message, Service, Topic
from tests.support.processes import STARTUP_S, CilProcess, run_cil

pytestmark = [pytest.mark.integration]

NS = "user"


class TallyState(Message):
    """The tally after each addition."""

    count: int = Field(ge=0)
    last_by: str = ""


class Add(Message):
    n: int = Field(ge=1, description="how much to add")
    by: str = ""


STATE = Topic("tally/state", TallyState, Delivery.LATEST, 4, "the tally after each addition", durable=True)
ADDS = Topic("tally/cmd", Add, Delivery.LOSSLESS, 64, "additions to make")
ADD = Service("tally/add", Add, TallyState, "add and answer with the new tally")
HELLO = Topic("tally/hello", TallyState, Delivery.LOSSLESS, 8, "the tally an agent starts from")


class TallyAgent(Agent):
    """Adds what it is told, on its topic or its service, and publishes the tally (first in setup)."""

    publishes = (STATE, HELLO)
    subscribes = (ADDS,)
    serves = (ADD,)

    async def setup(self) -> None:
        self.state = TallyState(count=0)
        self.bus.publish(STATE, self.state)  # before its token is up: the recorders must wait for its info
        self.bus.publish(HELLO, self.state)
        self.bus.subscribe(ADDS, self.on_add)
        self.bus.serve(ADD, self.add)

    async def add(self, request: Add) -> TallyState:
        self.state = TallyState(count=self.state.count + request.n, last_by=request.by)
        self.bus.publish(STATE, self.state)
        return self.state

    async def on_add(self, request: Add) -> None:
        await self.add(request)


def connect(endpoint: str) -> list[str]:
    return ["--connect", endpoint, "--namespace", NS]


def cil(*args: str) -> subprocess.CompletedProcess:
    return run_cil(*args, timeout=120)


def test_a_users_agent_is_in_the_live_catalog_tools_and_recordings(tmp_path, endpoint):
    config = tmp_path / "system.toml"
    config.write_text(f'namespace = "{NS}"\n[zenoh]\nlisten = ["{endpoint}"]\n[rerun]\nsink = "off"\n'
                      '[launch]\nprocesses = "single"\nmax_run_s = 240\n'
                      '[[agents]]\nname = "echo"\nclass = "tests.support.agents:EchoAgent"\n')
    system = CilProcess("launch", str(config), "--record", "--out", str(tmp_path / "run"))
    recorder = tally = echo = None
    try:
        system.wait_for("up: echo", STARTUP_S)
        recorder = CilProcess("record", *connect(endpoint), "--out", str(tmp_path / "late.mcap"))
        recorder.wait_for("recording ", 60)
        before = cil("keys", *connect(endpoint))
        assert before.returncode == 0 and "tally" not in before.stdout, before.stdout + before.stderr

        tally = CilProcess("attach", f"{__name__}:TallyAgent", "--name", "tally", *connect(endpoint))
        tally.wait_for("attached: tally", 60)
        system.wait_for("up: tally", 30)

        keys = cil("keys", *connect(endpoint))
        assert keys.returncode == 0, keys.stderr
        assert (f"| `{NS}/tally/state` | TallyState | latest (4), durable | BLOCK, advanced publisher with cache | "
                "tally | - | the tally after each addition |") in keys.stdout, keys.stdout
        assert f"| `{NS}/tally/cmd` | Add | lossless (64) | BLOCK | - | tally | additions to make |" in keys.stdout
        assert f"| `{NS}/tally/add` | Add | TallyState | tally | - | add and answer" in keys.stdout
        assert "- **TallyState**: `version`: Literal[1], `count`: int, `last_by`: str" in keys.stdout
        assert f"| `{NS}/test/ping` | Ping |" in keys.stdout  # the running system's own keys beside it
        catalog = json.loads(cil("keys", *connect(endpoint), "--json").stdout)
        state = next(e for e in catalog if e["suffix"] == "tally/state")
        assert state["message"] == {"name": f"{__name__}.TallyState", "version": 1,
                                    "json_schema": TallyState.model_json_schema()}

        echo = CilProcess("echo", f"{NS}/tally/state", *connect(endpoint), "--count", "3", "--timeout", "60")
        called = cil("call", f"{NS}/tally/add", '{"n": 3, "by": "call"}', *connect(endpoint))
        assert called.returncode == 0, called.stderr
        assert json.loads(called.stdout) == {"version": 1, "count": 3, "last_by": "call"}
        refused = cil("call", f"{NS}/tally/add", '{"n": 0}', *connect(endpoint))
        assert refused.returncode == 2 and refused.stdout == "", refused.stdout
        assert f"{NS}/tally/add: not a {__name__}.Add version 1: $.n: 0 is less than the minimum of 1" in refused.stderr
        wrong = cil("pub", f"{NS}/tally/cmd", '{"n": "two"}', *connect(endpoint))
        assert wrong.returncode == 2 and "$.n: 'two' is not of type 'integer'" in wrong.stderr, wrong.stderr
        published = cil("pub", f"{NS}/tally/cmd", '{"n": 2, "by": "pub"}', *connect(endpoint))
        assert published.returncode == 0 and f"published 1 message on {NS}/tally/cmd" in published.stdout, \
            published.stdout + published.stderr
        unknown = cil("pub", f"{NS}/nobody/declares", '{"x": 1}', *connect(endpoint))
        assert unknown.returncode == 0 and f"no live agent declares {NS}/nobody/declares" in unknown.stderr
        assert echo.wait(60) == 0, echo.output
        # from the cache first (the tally of its setup), then live, one JSON per line
        assert [json.loads(line) for line in echo.lines] == [
            {"version": 1, "count": 0, "last_by": ""}, {"version": 1, "count": 3, "last_by": "call"},
            {"version": 1, "count": 5, "last_by": "pub"}]

        tally.signal(signal.SIGINT)
        assert tally.wait(30) == 0, tally.output
        recorder.signal(signal.SIGINT)
        assert recorder.wait(30) == 0, recorder.output
        system.signal(signal.SIGTERM)
        system.wait(60)
    finally:
        for proc in (echo, tally, recorder, system):
            if proc is not None:
                proc.kill()

    # both recordings began before the tally attached: the launcher's (its catalog seeded with the
    # configured classes) and cil record's (knowing nothing at first)
    for path in (tmp_path / "run" / "bus.mcap", tmp_path / "late.mcap"):
        bag = read_summary(path)
        channels = {c.topic: c for c in bag.channels.values()}
        assert f"{NS}/tally/state" in channels, (path, sorted(channels))
        channel = channels[f"{NS}/tally/state"]
        schema = bag.schemas[channel.schema_id]
        assert (schema.name, json.loads(schema.data)) == (f"{__name__}.TallyState", TallyState.model_json_schema())
        facts = ChannelFacts.read(channel.topic, dict(channel.metadata))
        assert (facts.suffix, facts.delivery, facts.depth, facts.durable) == ("tally/state", "latest", 4, True)
        assert bag.schemas[channels[f"{NS}/tally/cmd"].schema_id].name == f"{__name__}.Add"
        states = [json.loads(m.data)["count"] for c, m in iter_messages(path) if c.topic == f"{NS}/tally/state"]
        assert states == [0, 3, 5], (path, states)
        hello = channels[f"{NS}/tally/hello"]  # published in setup, before the tally's token: held, then declared
        assert bag.schemas[hello.schema_id].name == f"{__name__}.TallyState"
        assert [json.loads(m.data) for c, m in iter_messages(path) if c.topic == hello.topic] == [
            {"version": 1, "count": 0, "last_by": ""}]
        nobody = channels[f"{NS}/nobody/declares"]  # waited for a declaration, then recorded without a schema
        assert nobody.schema_id == 0 and not ChannelFacts.read(nobody.topic, dict(nobody.metadata)).declared
        assert [m.data for c, m in iter_messages(path) if c.topic == nobody.topic] == [b'{"x": 1}']
