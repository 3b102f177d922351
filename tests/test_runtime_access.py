"""The router's access control is generated from the agent classes' declarations: deny by default,
each identity exactly its class's keys, nothing outside the namespace; security config errors say
what to fix."""

from __future__ import annotations

from pathlib import Path

import pytest

from cil.agents.evaluator.agent import EvaluatorAgent
from cil.agents.memory.agent import MemoryAgent
from cil.agents.teacher.agent import TeacherAgent
from cil.runtime.access import Grant, access_control
from cil.runtime.config import ConfigError, load_config, read_structure, system_classes
from cil.runtime.config_files import shipped_configs
from cil.runtime.interface import Interface
from tests.support.agents import EchoAgent
from cil.runtime.schemas import RuntimeKeys


def allowed(acl: dict, user: str, flow: str, message: str) -> set[str]:
    policy = next((p for p in acl["policies"] if p["subjects"] == [f"user-{user}"]), None)
    if policy is None:
        return set()
    rules = {r["id"]: r for r in acl["rules"]}
    return {k for rid in policy["rules"] for k in rules[rid]["key_exprs"]
            if rules[rid]["flows"] == [flow] and rules[rid]["messages"] == [message]}


def test_each_identity_may_do_exactly_what_its_class_declares():
    acl = access_control([Grant("t", "teacher", Interface.of(TeacherAgent)),
                          Grant("m", "memory", Interface.of(MemoryAgent))], ["rec"], "cil")
    assert acl["default_permission"] == "deny"
    assert all(r["permission"] == "allow" for r in acl["rules"])
    assert all(k.startswith("cil/") for r in acl["rules"] for k in r["key_exprs"])
    teacher_puts = allowed(acl, "t", "ingress", "put")
    assert "cil/teacher/marks" in teacher_puts and "cil/body/cmd/hand_path" in teacher_puts
    assert "cil/memory/scores" not in teacher_puts and "cil/errors/teacher" in teacher_puts
    assert "cil/memory/scores" in allowed(acl, "m", "ingress", "put")
    assert "cil/memory/scores" in allowed(acl, "t", "egress", "put")  # the teacher reads scores
    teacher_serves = allowed(acl, "t", "ingress", "declare_queryable")
    assert {"cil/agents/teacher", "cil/eval/labels/@adv/pub/**"} <= teacher_serves  # its info, its labels' cache
    assert not {"cil/memory/recognize", "cil/memory/learn", "cil/agents/memory"} & teacher_serves
    assert "cil/memory/recognize" in allowed(acl, "m", "ingress", "declare_queryable")
    assert allowed(acl, "t", "ingress", "liveliness_token") >= {"cil/agents/teacher"}
    assert "cil/agents/memory" not in allowed(acl, "t", "ingress", "liveliness_token")
    # a reader reads every topic and writes nothing; an unknown identity gets no rule at all
    assert "cil/**" in allowed(acl, "rec", "egress", "put")  # every topic, the user's too
    assert "cil/**" in allowed(acl, "rec", "ingress", "declare_subscriber")  # cil record's subscription
    assert allowed(acl, "rec", "ingress", "query") & {"cil/memory/learn", "cil/memory/import", "cil/**"} == set()
    assert allowed(acl, "rec", "ingress", "put") == set() and allowed(acl, "rec", "ingress", "reply") == set()
    assert allowed(acl, "nobody", "egress", "put") == set()


def shipped_classes() -> list[type]:
    return list(dict.fromkeys(c for path in shipped_configs().values() for c in system_classes(read_structure(path))))


def test_every_shipped_agent_class_declares_its_keys():
    assert {c.__name__ for c in shipped_classes()} >= {"BodyAgent", "MemoryAgent", "PerceptionAgent",
                                                      "ResponderAgent", "TeacherAgent", "EvaluatorAgent", "FleetAgent"}
    for cls in shipped_classes():
        face = Interface.of(cls)
        assert face.subscribes and RuntimeKeys.ERRORS in face.publishes and RuntimeKeys.AGENT_INFO in face.serves, cls


def test_a_reader_recovers_the_durable_topics_of_the_granted_classes_only():
    """The generated rules take the configured and attach classes: a reader may ask for the history
    of the durable topics they declare, and of no other."""
    def history(grants: list[Grant]) -> set[str]:
        return {k for k in allowed(access_control(grants, ["rec"], "cil"), "rec", "ingress", "query")
                if "@adv" in k}

    evaluator = {f"cil/{k}/@adv/pub/**" for k in ("eval/labels", "memory/scores", "memory/episodes",
                                                   "run/state")}  # the last: every agent follows the run's state
    assert history([Grant("e", "evaluator", Interface.of(EvaluatorAgent))]) == evaluator  # what it subscribes to
    with_teacher = history([Grant("e", "evaluator", Interface.of(EvaluatorAgent)),
                            Grant("t", "teacher", Interface.of(TeacherAgent))])
    assert with_teacher - evaluator == {"cil/teacher/episodes/@adv/pub/**", "cil/teacher/progress/@adv/pub/**",
                                        "cil/perception/demonstrations/@adv/pub/**"}  # the teacher's own
    assert history([Grant("e", "echo", Interface.of(EchoAgent))]) == {"cil/run/state/@adv/pub/**"}  # the runtime's


SECURE = """
[security]
enabled = true
credentials = "cred.txt"
{extra}
[[agents]]
name = "echo"
class = "tests.support.agents:EchoAgent"
user = "echo"
"""


@pytest.mark.parametrize("extra, match", [
    ('publishers = { "x" = ["echo"] }', "security.publishers is gone.*security.attach"),
    ('attach = { ghost = "cil.agents.teacher.agent:TeacherAgent" }', "security.attach.ghost: no such user"),
    ('attach = { echo = "cil.runtime.config:ZenohSettings" }', "is not an agent class"),
    ('attach = { echo = "cil.agents.teacher.agent:Nope" }', "security.attach.echo: .*no class 'Nope'"),
    ('readers = ["ghost"]', "security.readers: 'ghost' is not in"),
    ('tls = { ca = "ca.pem" }', "security.tls needs cert and key"),
    ('tls = { ca = "ca.pem", cert = "c.pem" }', "tls needs both cert and key"),
])
def test_security_config_errors_name_the_fix(tmp_path: Path, extra: str, match: str):
    (tmp_path / "cred.txt").write_text("launcher:l\necho:e\n")
    path = tmp_path / "secure.toml"
    path.write_text(SECURE.format(extra=extra))
    with pytest.raises(ConfigError, match=match):
        load_config(path)


def test_tls_needs_tls_endpoints_and_paths_are_relative_to_the_config(tmp_path: Path):
    (tmp_path / "cred.txt").write_text("launcher:l\necho:e\n")
    path = tmp_path / "secure.toml"
    tls = 'tls = { ca = "ca.pem", cert = "router.pem", key = "router.key" }'
    path.write_text('[zenoh]\nlisten = ["tcp/127.0.0.1:0"]\n' + SECURE.format(extra=tls))
    with pytest.raises(ConfigError, match=r"with security.tls every endpoint must be tls/"):
        load_config(path)
    path.write_text('[zenoh]\nlisten = ["tls/127.0.0.1:0"]\n' + SECURE.format(extra=tls))
    cfg = load_config(path)
    assert cfg.security.tls is not None and cfg.security.tls.ca == tmp_path / "ca.pem"
