"""Recording and replay of the bus: a real launched run recorded to MCAP (`cil launch --record`) holds
on every lossless key exactly what its publishers sent, every message decodes as its channel's
model, `cil bag info` says so; replayed into `config/replay.toml` it is learned again to the same
results; `--speed 1` keeps the original gaps; damaged files are refused."""

from __future__ import annotations

import asyncio
import json
import re
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
import zenoh
import zenoh.ext

from cil.runtime.agent import Agent, open_session
from cil.runtime.bag.channels import METADATA_LOSS, METADATA_RUN, ChannelFacts
from cil.runtime.bag.mcapio import iter_messages, read_summary
from cil.runtime.bus import Bus, declare_topic_publisher
from cil.runtime.catalog import Catalog, Entry, relative_key
from cil.runtime.config import ZenohSettings, parse_config, system_classes
from cil.runtime.interface import Interface
from cil.runtime.launcher import launch
from cil.messages import EvalLabel, Keys, TactileEvent
from cil.runtime.schemas import AgentInfo, MessageSchema, RunState, RuntimeKeys
from tests.support.processes import REPO, CilProcess, child_env

pytestmark = [pytest.mark.integration]

ACTIONS = ["strike_right", "hit_head", "heart_sign"]
PER_ACTION = 9


def tiny_config(endpoint: str, namespace: str = "tiny") -> dict:
    """Three actions, nine demonstrations each, one fold of three: 18 learned, 9 held out, 3 regenerated."""
    agents = [
        {"name": "body", "class": "cil.agents.body.agent:BodyAgent"},
        {"name": "responder", "class": "cil.agents.responder.agent:ResponderAgent",
         "params": {"delay_s": [0, 0]}},  # reacts at once: a human's timing is tested in test_live_reactions
        {"name": "perception", "class": "cil.agents.perception.agent:PerceptionAgent", "params": {"per_expression": 80}},
        {"name": "memory", "class": "cil.agents.memory.agent:MemoryAgent"},
        {"name": "evaluator", "class": "cil.agents.evaluator.agent:EvaluatorAgent", "ends_run": True},
        {"name": "teacher", "class": "cil.agents.teacher.agent:TeacherAgent",
         "params": {"per_action": PER_ACTION, "seed": 0, "protocol": "folds", "folds": 3, "fold": 0, "actions": ACTIONS}},
    ]
    return {"namespace": namespace, "zenoh": {"listen": [endpoint]}, "rerun": {"sink": "off"},
            "launch": {"max_run_s": 240, "processes": "single"}, "record": {"enabled": True}, "agents": agents}


#: what the tiny run's classes declare: what its recording must say of each key
CATALOG = Catalog.of_classes(system_classes(parse_config(tiny_config("tcp/127.0.0.1:7447"), "tiny")))


def entry_of(key: str) -> Entry:
    entry = CATALOG.find(relative_key(key, "tiny"))
    assert entry is not None, f"{key}: recorded, but no class of the run declares it"
    return entry


def model_of(schema_name: str) -> type:
    """The message class a recorded schema names (module.Class)."""
    import importlib

    module, _, name = schema_name.rpartition(".")
    return getattr(importlib.import_module(module), name)


def free_endpoint() -> str:
    from tests.conftest import free_port

    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory) -> tuple[Path, Counter]:
    """A launched tiny run with ``[record] enabled``; what every agent's bus published, counted at
    ``Bus.publish`` (all agents run in this process: ``launch.processes = "single"``)."""
    run_dir = tmp_path_factory.mktemp("recorded") / "A"
    published: Counter[str] = Counter()
    original = Bus.publish

    def counting(self, topic, message, **fields):
        published[topic.key(self.namespace, **fields)] += 1
        return original(self, topic, message, **fields)

    Bus.publish = counting
    try:
        lines: list[str] = []
        result = asyncio.run(launch(parse_config(tiny_config(free_endpoint()), "tiny"), run_dir, out=lines.append))
    finally:
        Bus.publish = original
    assert result.exit_code == 0, "\n".join(lines)
    assert any(line.startswith("record: ") and "dropped: none" in line for line in lines), lines
    return run_dir, published


def test_every_lossless_key_holds_exactly_what_was_published(recorded_run):
    run_dir, published = recorded_run
    recorded = Counter(channel.topic for channel, _ in iter_messages(run_dir / "bus.mcap"))
    lossless = {key: n for key, n in published.items() if not entry_of(key).droppable}
    assert lossless[Keys.DEMONSTRATIONS.key("tiny")] == len(ACTIONS) * PER_ACTION + 3  # taught + regenerated
    assert {key: recorded[key] for key in lossless} == lossless
    assert set(recorded) <= set(published)  # nothing recorded that nobody sent
    loss = read_summary(run_dir / "bus.mcap").metadata[METADATA_LOSS]
    assert json.loads(loss["dropped"]) == {}
    assert json.loads(loss["recorded"]) == dict(recorded)


def test_channels_carry_jsonschema_and_every_message_decodes_as_its_model(recorded_run):
    run_dir, _ = recorded_run
    bag = read_summary(run_dir / "bus.mcap")
    assert bag.summary.chunk_indexes and all(c.compression == "zstd" for c in bag.summary.chunk_indexes)
    for channel in bag.channels.values():
        schema = bag.schemas[channel.schema_id]
        entry = entry_of(channel.topic)
        assert (channel.message_encoding, schema.encoding) == ("json", "jsonschema")
        model = model_of(schema.name)
        assert schema.name == entry.message.name == f"{model.__module__}.{model.__name__}"
        assert json.loads(schema.data) == entry.message.json_schema == model.model_json_schema()
        facts = ChannelFacts.read(channel.topic, dict(channel.metadata))  # what replay and bag info read back
        assert (facts.suffix, facts.delivery, facts.depth, facts.durable, facts.droppable, facts.schema_version) == (
            entry.suffix, entry.delivery.value, entry.depth, entry.durable, entry.droppable, entry.message.version)
    decoded = 0
    for channel, message in iter_messages(run_dir / "bus.mcap"):
        model_of(bag.schemas[channel.schema_id].name).model_validate_json(message.data)
        assert message.publish_time > 0 and abs(message.log_time - message.publish_time) < 5e9
        decoded += 1
    assert decoded == bag.summary.statistics.message_count > 0
    run = bag.metadata[METADATA_RUN]
    assert run["namespace"] == "tiny" and run["version"] == "0.1.0"
    assert parse_config(json.loads(run["config"]), "recorded").agents[-1].name == "teacher"


def test_bag_info_lists_every_key_with_type_count_rate_and_bytes(recorded_run):
    run_dir, _ = recorded_run
    proc = subprocess.run([sys.executable, "-m", "cil.runtime.cli", "bag", "info", str(run_dir / "bus.mcap")],
                          capture_output=True, text=True, cwd=REPO, env=child_env(), timeout=60)
    assert proc.returncode == 0, proc.stderr
    counts = Counter(channel.topic for channel, _ in iter_messages(run_dir / "bus.mcap"))
    out = proc.stdout
    assert "namespace:   tiny" in out and "dropped:     none" in out
    duration = float(out.split("duration:")[1].split()[0])
    assert 0 < duration < 240
    rows = {line.split()[0]: line.split() for line in out.splitlines() if line.startswith("tiny/")}
    assert set(rows) == set(counts)
    for key, row in rows.items():
        entry = entry_of(key)
        assert row[1] == entry.message.name
        assert int(row[2]) == counts[key] and float(row[3]) >= 0 and int(row[4]) > 0
        assert row[5] == f"{entry.delivery.value}({entry.depth})" + (",may-drop" if entry.droppable else "") + (
            ",durable" if entry.durable else "")
    assert f"messages:    {sum(counts.values())} on {len(counts)} channels" in out


def test_bag_info_into_a_closed_pipe_ends_quietly(recorded_run):
    """`cil bag info FILE | head`: no BrokenPipeError traceback."""
    proc = subprocess.Popen([sys.executable, "-m", "cil.runtime.cli", "bag", "info", str(recorded_run[0] / "bus.mcap")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, env=child_env())
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(60) == 141 and err == "", err


@pytest.mark.parametrize("damage", ["truncated", "not mcap", "flipped chunk", "empty"])
def test_damaged_file_is_refused_with_a_clear_message(recorded_run, tmp_path, damage):
    data = (recorded_run[0] / "bus.mcap").read_bytes()
    bad = tmp_path / "bad.mcap"
    if damage == "truncated":
        bad.write_bytes(data[: len(data) // 2])
    elif damage == "not mcap":
        bad.write_bytes(b"{\"not\": \"an mcap file\"}\n" * 10)
    elif damage == "flipped chunk":
        middle = len(data) // 3
        bad.write_bytes(data[:middle] + bytes(b ^ 0xFF for b in data[middle:middle + 64]) + data[middle + 64:])
    else:
        bad.write_bytes(b"")
    proc = subprocess.run([sys.executable, "-m", "cil.runtime.cli", "bag", "info", str(bad)],
                          capture_output=True, text=True, cwd=REPO, env=child_env(), timeout=60)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr + proc.stdout
    assert proc.stderr.startswith(f"cil bag: {bad}: ")
    expected = {"truncated": "truncated", "not mcap": "not an MCAP file", "flipped chunk": "corrupt",
                "empty": "not an MCAP file"}[damage]
    assert expected in proc.stderr, proc.stderr


class LabelSource(Agent):
    """What the late test's raw publisher says it declares, in the info it serves."""

    publishes = (Keys.EVAL_LABELS, Keys.TACTILE)


def test_cil_record_joins_late_and_records_durable_history(tmp_path, endpoint):
    """A durable topic's history reaches a recorder that joins after it was published (it learns that
    the key is durable from its publisher's info); a plain key is recorded from the moment the
    recorder is up; --until-finished ends when the run's launcher says it finished (its durable
    run/state, recorded too). (Live samples of the durable key are left out: published while the
    history query is still on its way, under load, they would make the advanced subscriber skip the
    older history.)"""
    router = open_session(ZenohSettings(mode="router", listen=[endpoint]))
    publisher_session = open_session(ZenohSettings(connect=[endpoint]))
    info = AgentInfo(name="teacher", cls="tests:LabelSource", pid=0, host="h", started_at=0, uptime_s=0,
                     declares=Interface.of(LabelSource).declarations)  # what it declares: the recorder asks
    answer = publisher_session.declare_queryable(RuntimeKeys.AGENT_INFO.key("late", agent="teacher"),
                                                 lambda q: q.reply(q.key_expr, info.model_dump_json()))
    token = publisher_session.liveliness().declare_token("late/" + RuntimeKeys.LIVELINESS.format(agent="teacher"))
    run_state = declare_topic_publisher(publisher_session, RuntimeKeys.RUN_STATE, RuntimeKeys.RUN_STATE.key("late"))
    run_state.put(RunState(phase="running", run="r1").model_dump_json())
    labels = zenoh.ext.declare_advanced_publisher(
        publisher_session, Keys.EVAL_LABELS.key("late"), cache=zenoh.ext.CacheConfig(max_samples=100),
        publisher_detection=True, congestion_control=zenoh.CongestionControl.BLOCK,
        sample_miss_detection=zenoh.ext.MissDetectionConfig(heartbeat=0.5))
    out = tmp_path / "late.mcap"
    recorder = None
    try:
        for i in range(5):
            labels.put(EvalLabel(demo_id=f"d{i}", action="air_kiss").model_dump_json())
        recorder = CilProcess("record", "--connect", endpoint, "--namespace", "late", "--out", str(out),
                              "--until-finished")
        recorder.wait_for("recording late/", 60)
        time.sleep(1.0)
        publisher_session.put(Keys.TACTILE.key("late"), b'{"version":1,"stamp":1.0,"pressed":true}',
                              congestion_control=zenoh.CongestionControl.BLOCK)
        time.sleep(0.5)
        run_state.put(RunState(phase="running", run="r2").model_dump_json())  # another run's (a replay): not ours
        time.sleep(1.0)
        assert recorder.proc.poll() is None, recorder.output
        run_state.put(RunState(phase="finished", run="r1", reason="completed").model_dump_json())
        assert recorder.wait(30) == 0, recorder.output
    finally:
        if recorder is not None:
            recorder.kill()
        labels.undeclare()
        run_state.undeclare()
        answer.undeclare()
        token.undeclare()
        publisher_session.close()
        router.close()
    assert "record: 9 messages on 3 keys" in recorder.output, recorder.output
    bag = read_summary(out)
    assert {c.topic: bag.schemas[c.schema_id].name for c in bag.channels.values()} == {
        "late/eval/labels": MessageSchema.of(EvalLabel).name, "late/body/tactile": MessageSchema.of(TactileEvent).name,
        "late/run/state": MessageSchema.of(RunState).name}
    ids = [json.loads(m.data)["demo_id"] for c, m in iter_messages(out) if c.topic == "late/eval/labels"]
    assert ids == [f"d{i}" for i in range(5)]
    states = [RunState.model_validate_json(m.data) for c, m in iter_messages(out) if c.topic == "late/run/state"]
    assert [(s.phase, s.run) for s in states] == [("running", "r1"), ("running", "r2"), ("finished", "r1")]


def test_replay_into_replay_config_learns_the_recorded_run_again(recorded_run, tmp_path):
    """`cil replay A/bus.mcap --launch config/replay.toml --keys ... --fast`: the memory and the evaluator
    alone, fed the recorded demonstrations, episodes and labels (into another namespace, cil), reach the
    recorded run's scores, WM, LTM and prototypes per concept."""
    run_dir, _ = recorded_run
    out = tmp_path / "B"
    proc = CilProcess("replay", str(run_dir / "bus.mcap"), "--launch", "config/replay.toml", "--keys",
                      "perception/demonstrations", "teacher/episodes", "eval/labels", "--fast", "--out", str(out))
    try:
        assert proc.wait(300) == 0, proc.output
    finally:
        proc.kill()
    taught = len(ACTIONS) * PER_ACTION
    assert f"replay: replayed {taught + 3 + taught + 2} messages on 3 keys" in proc.output, proc.output
    recorded = json.loads((run_dir / "results.json").read_text())
    replayed = json.loads((out / "results.json").read_text())
    assert recorded["folds"][0]["ltm_size"] >= 1  # consolidation happened: prototypes are compared
    for name in ("accuracy", "wm_size", "ltm_size", "prototypes_per_concept", "scores", "prototype_effects",
                 "prototype_distances"):
        assert [f[name] for f in replayed["folds"]] == [f[name] for f in recorded["folds"]], name
    assert replayed["accuracy_mean"] == recorded["accuracy_mean"]


def test_replay_at_speed_one_keeps_the_original_gaps(recorded_run, endpoint):
    """Every recorded message, replayed with --speed 1 into a raw subscriber: the gaps between
    consecutive arrivals stay within 5 ms of the recorded gaps (p95)."""
    import numpy as np

    run_dir, _ = recorded_run
    original = [m.log_time for c, m in iter_messages(run_dir / "bus.mcap") if c.topic != "tiny/run/state"]
    router = open_session(ZenohSettings(mode="router", listen=[endpoint]))
    arrivals: list[int] = []
    subscriber = router.declare_subscriber("again/**", lambda s: arrivals.append(time.perf_counter_ns()))
    proc = CilProcess("replay", str(run_dir / "bus.mcap"), "--connect", endpoint, "--namespace", "again",
                      "--speed", "1")
    try:
        assert proc.wait(120) == 0, proc.output
        time.sleep(0.5)
    finally:
        proc.kill()
        subscriber.undeclare()
        router.close()
    assert len(arrivals) == len(original), proc.output
    stats = read_summary(run_dir / "bus.mcap").summary.statistics
    recorded_s = (stats.message_end_time - stats.message_start_time) / 1e9
    assert f"{len(original)} messages, at speed 1, up to {recorded_s:.0f} s" in proc.output, proc.output  # what it does
    if (original[-1] - original[0]) / 1e9 > 12:  # and how far it is, every 10 s
        assert re.search(rf"replay: \d+/{len(original)} messages \(\d+ %\) in 1\d s", proc.output), proc.output
    error_ms = np.abs(np.diff(arrivals) - np.diff(original)) / 1e6
    assert np.percentile(error_ms, 95) < 5.0, (np.percentile(error_ms, [50, 95, 99]), proc.output)
    span = (arrivals[-1] - arrivals[0]) / (original[-1] - original[0])
    assert 0.95 < span < 1.1


def test_replay_of_a_damaged_file_or_unknown_key_is_refused(recorded_run, tmp_path, endpoint):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes((recorded_run[0] / "bus.mcap").read_bytes()[:5000])
    for args, expected in (([str(bad), "--connect", endpoint], "truncated"),
                           ([str(recorded_run[0] / "bus.mcap"), "--connect", endpoint, "--keys", "nothing/here"],
                            "no recorded key matches ['nothing/here']")):
        proc = subprocess.run([sys.executable, "-m", "cil.runtime.cli", "replay", *args], capture_output=True, text=True,
                              cwd=REPO, env=child_env(), timeout=60)
        assert proc.returncode == 2 and expected in proc.stderr, proc.stderr
        assert "Traceback" not in proc.stderr + proc.stdout
