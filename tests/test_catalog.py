"""The catalog: a system's keys are the union of what its agent classes declare and the runtime's own,
each with its schema, version and policy; the live catalog (from agents' infos) is the same as the
static one; disagreements are refused naming who; docs/wire.md is the shipped configs' catalog."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Literal

import pytest

from cil.agents.memory.agent import MemoryAgent
from cil.agents.teacher.agent import TeacherAgent
from cil.messages import Keys
from cil.runtime.agent import Agent
from cil.runtime.bag.recorder import Holding
from cil.runtime.catalog import Catalog, CatalogError, relative_key
from cil.runtime.config import read_structure, system_classes
from cil.runtime.config_files import shipped_configs
from cil.runtime.interface import Interface
from cil.runtime.schemas import AgentInfo, Delivery, Message, MessageSchema, RuntimeKeys, Service, Topic
from cil.runtime.wire_doc import render
from tests.support.agents import PING, PONG, EchoAgent, Sender

REPO = Path(__file__).resolve().parents[1]


class Count(Message):
    """A user's message, defined outside cil.messages."""

    n: int


class CountV2(Message):
    version: Literal[2] = 2
    n: int
    by: str


COUNT = Topic("user/count/{agent}", Count, Delivery.LATEST, 3, "a user's count", durable=True)
RESET = Service("user/reset", Count, Count, "a user's service")


class Counter(Agent):
    publishes = (COUNT,)
    serves = (RESET,)
    subscribes = (PING,)


def info_of(name: str, agent_cls: type) -> AgentInfo:
    """An agent's info as it serves it, through JSON (what the wire carries)."""
    info = AgentInfo(name=name, cls=f"{agent_cls.__module__}:{agent_cls.__name__}", pid=1, host="h", started_at=0,
                     uptime_s=0, declares=Interface.of(agent_cls).declarations)
    return AgentInfo.model_validate_json(info.model_dump_json())


def test_the_catalog_is_the_union_of_the_classes_declarations_and_the_runtimes_keys():
    assert {(e.kind, e.suffix) for e in Catalog().entries()} == {("topic", RuntimeKeys.ERRORS.suffix),
                                                                ("topic", RuntimeKeys.RUN_STATE.suffix),
                                                                ("service", RuntimeKeys.AGENT_INFO.suffix)}
    catalog = Catalog.of_classes([EchoAgent, Sender, Counter])
    ping = catalog.find("test/ping")
    assert ping.players == {"subscribes": ("EchoAgent", "Counter"), "publishes": ("Sender",)}
    assert catalog.find("test/echo/x", "service").players == {"serves": ("EchoAgent",), "calls": ("Sender",)}
    assert catalog.find("errors/x").players["publishes"] == ("EchoAgent", "Sender", "Counter")
    assert catalog.find("errors/x").runtime and not ping.runtime
    count = catalog.find("user/count/c1")
    assert (count.kind, count.delivery, count.depth, count.durable, count.droppable, count.doc) == (
        "topic", Delivery.LATEST, 3, True, False, "a user's count")
    assert count.message == MessageSchema(name="tests.test_catalog.Count", version=1,
                                          json_schema=Count.model_json_schema())
    reset = catalog.find("user/reset", "service")
    assert (reset.request.name, reset.reply.name) == ("tests.test_catalog.Count",) * 2
    assert catalog.find("user/reset") is None  # a service is not a topic
    assert [e.suffix for e in catalog.durable_topics()] == [RuntimeKeys.RUN_STATE.suffix, "user/count/{agent}"]


def test_a_model_carries_its_own_schema_version():
    assert MessageSchema.of(CountV2).version == CountV2.schema_version() == 2
    assert MessageSchema.of(Count).version == 1 and MessageSchema.of(AgentInfo).version == 2


@pytest.mark.parametrize("key, found", [
    ("user/count/c1", "user/count/{agent}"),
    ("user/count/c1/more", None),  # a placeholder is one chunk
    ("user/count/", None),
    ("user/counts/c1", None),
    ("test/pong/echo-a", "test/pong/{agent}"),
    ("errors/echo-a", "errors/{agent}"),
    ("nothing/here", None),
])
def test_a_concrete_key_is_matched_by_its_suffix_pattern(key: str, found: str | None):
    entry = Catalog.of_classes([EchoAgent, Counter]).find(key)
    assert (entry.suffix if entry else None) == found
    assert relative_key(f"ns/{key}", "ns") == key and relative_key(f"other/{key}", "ns") == f"other/{key}"


def test_the_most_specific_pattern_wins():
    class Special(Agent):
        publishes = (Topic("test/pong/special", Count, Delivery.LOSSLESS, 1, "one agent's own"),)

    catalog = Catalog.of_classes([EchoAgent, Special])
    assert catalog.find("test/pong/special").message.name == "tests.test_catalog.Count"
    assert catalog.find("test/pong/other").suffix == PONG.suffix


def test_disagreeing_declarations_are_refused_naming_who():
    class OtherPing(Agent):  # the same key with another message
        publishes = (Topic(PING.suffix, Count, PING.delivery, PING.depth, PING.doc),)

    class DeeperPing(Agent):  # the same message with another policy
        publishes = (Topic(PING.suffix, PING.message, PING.delivery, PING.depth + 1, PING.doc),)

    with pytest.raises(CatalogError, match=r"test/ping: OtherPing declares tests\.test_catalog\.Count .*but "
                                           r"EchoAgent declare tests\.support\.agents\.Ping"):
        Catalog.of_classes([EchoAgent, OtherPing])
    with pytest.raises(CatalogError, match=r"test/ping: DeeperPing declares .*lossless 10001"):
        Catalog.of_classes([EchoAgent, DeeperPing])

    class Renamed(Message):  # another model under the name of Count: a changed model, same version
        n: float

    Renamed.__qualname__, Renamed.__module__ = Count.__qualname__, Count.__module__

    class Changed(Agent):
        publishes = (Topic("user/other", Renamed, Delivery.LOSSLESS, 1, "x"),)

    with pytest.raises(CatalogError, match=r"message tests\.test_catalog\.Count: Changed's model .* must declare the "
                                           "next version"):
        Catalog.of_classes([Counter, Changed])


def test_the_live_catalog_is_the_static_one():
    """What agents announce in their infos, through JSON, gives the catalog of their classes; who
    plays a role is then named by agent."""
    classes = [EchoAgent, Sender, Counter, MemoryAgent, TeacherAgent]
    static = Catalog.of_classes(classes)
    live = Catalog.of_infos([info_of(c.__name__.lower(), c) for c in classes])
    assert live.entries() == static.entries()  # players aside (compare=False)
    assert live.find("memory/scores").players == {"publishes": ("memoryagent",), "subscribes": ("teacheragent",)}
    assert live.to_json()[0]["kind"] in ("topic", "service") and not live.problems


def test_a_live_agent_that_disagrees_is_left_out_and_named():
    class OtherPing(Agent):
        subscribes = (Topic(PING.suffix, Count, PING.delivery, PING.depth, PING.doc),)

    live = Catalog.of_infos([info_of("echo", EchoAgent), info_of("zz-other", OtherPing)])
    assert live.find("test/ping").message.name == "tests.support.agents.Ping"
    assert "zz-other" not in live.find("errors/x").players["publishes"]  # none of its declarations was taken
    assert len(live.problems) == 1 and live.problems[0].startswith("agent zz-other (tests.test_catalog:OtherPing)")


def test_agent_info_stays_compact_and_decodes():
    """The memory's info, the largest: every declaration with its JSON Schemas, each model once."""
    payload = info_of("memory", MemoryAgent).model_dump_json()
    size = len(payload.encode())
    declares = AgentInfo.model_validate_json(payload).declares
    names = [s.name for s in declares.schemas]
    assert len(names) == len(set(names))  # each model once, however many keys carry it
    assert {"cil.messages.perception.DemonstrationEvent", "cil.runtime.schemas.AgentInfo"} <= set(names)
    assert size < 64_000, size
    print(f"memory's AgentInfo: {size} bytes of JSON, {len(names)} schemas")


def test_system_classes_are_the_configured_and_attach_classes(tmp_path):
    secure = read_structure(shipped_configs()["secure"])  # its credentials are not read
    classes = system_classes(secure)
    assert [c.__name__ for c in classes] == ["BodyAgent", "ResponderAgent", "PerceptionAgent", "MemoryAgent",
                                             "EvaluatorAgent", "TeacherAgent"]  # teacher2's class is the teacher's
    (tmp_path / "c.toml").write_text('[security]\ncredentials = "nowhere"\nattach = { mine = '
                                     '"tests.test_catalog:Counter" }\n[[agents]]\nname = "echo"\n'
                                     'class = "tests.support.agents:EchoAgent"\n')
    assert system_classes(read_structure(tmp_path / "c.toml")) == [EchoAgent, Counter]


def shipped_catalog() -> Catalog:
    classes = [c for path in shipped_configs().values() for c in system_classes(read_structure(path))]
    return Catalog.of_classes(dict.fromkeys(classes))


def test_wire_md_is_the_catalog_of_the_shipped_configs():
    """docs/wire.md's tables are `cil keys <every shipped config>`: regenerate them with it."""
    text = (REPO / "docs" / "wire.md").read_text()
    command = "cil keys " + " ".join(shipped_configs())
    match = re.search(r"<!-- cil keys: start -->\n(.*?)\n<!-- cil keys: end -->", text, re.S)
    assert match, "docs/wire.md lost its generated section's markers"
    assert match.group(1) == render(shipped_catalog()), f"docs/wire.md is stale: paste `{command}` between its markers"
    assert command in text


def test_rendered_types_are_read_from_the_json_schemas():
    text = render(shipped_catalog())
    assert "`effect`: str matching ^[a-z][a-z0-9_-]{0,31}$ | None" in text
    assert "`hand`: tuple[float, float, float] | None" in text and "`names`: tuple[str, ...]" in text
    assert "`phase`: Literal['begin', 'end']" in text and "`document`: dict[str, Any]" in text
    assert f"| `<ns>/{Keys.DEMONSTRATIONS.suffix}` | DemonstrationEvent | lossless (4096), durable |" in text
    assert ("| `<ns>/errors/<agent>` | ErrorReport | lossless (1024) | BLOCK | every agent, on its own `<agent>` |"
            in text)


def test_held_samples_go_out_in_order_once_declared_or_given_up_on():
    holding = Holding(wait_s=2.0)
    holding.hold("a", 1, now=0.0)
    holding.hold("b", 1, now=0.5)
    holding.hold("a", 2, now=1.0)
    assert "a" in holding and len(holding) == 3
    assert holding.due(1.5, declared=lambda key: False) == []
    assert holding.due(1.6, declared=lambda key: key == "b") == [("b", [1])]
    holding.hold("a", 3, now=1.9)
    assert holding.due(2.0, declared=lambda key: False) == [("a", [1, 2, 3])]  # 2 s after its first
    assert len(holding) == 0 and holding.all() == []
    holding.hold("c", 1, now=5.0)
    assert holding.all() == [("c", [1])]


def test_keys_json_holds_whole_schemas():
    entry = json.loads(json.dumps(Catalog.of_classes([Counter]).to_json()))
    count = next(e for e in entry if e["suffix"] == "user/count/{agent}")
    assert count["message"]["json_schema"] == Count.model_json_schema() and count["durable"] is True
    assert count["players"] == {"publishes": ["Counter"]}
