"""examples/tally, a user's agent package, against a launched default system: attached from the
example's folder it tallies the memory's scores, `cil call` prints the tally, `cil echo` its state,
`cil keys --connect` lists its topic with its schema, a recording started before it attached holds
that schema, and it stops when the run finishes (the issue's "Done when")."""

from __future__ import annotations

import json
import time
from collections import Counter
from pathlib import Path

import pytest

from cil.runtime.bag.mcapio import iter_messages, read_summary
from tests.support.configs import small_config
from tests.support.processes import STARTUP_S, CilProcess, run_cil

pytestmark = [pytest.mark.integration, pytest.mark.slow]

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "tally"
AGENTS = ("body", "responder", "perception", "memory", "evaluator", "teacher")


def cil(*args: str) -> dict | list:
    """What a `cil` tool printed: one JSON document, after checking that it succeeded."""
    done = run_cil(*args, timeout=120)
    assert done.returncode == 0, (args, done.stdout, done.stderr)
    return json.loads(done.stdout)


def tally_of(scores: list[dict]) -> dict:
    """What the tally should say of these scores, counted here without the example's code."""
    latest = {(s["episode"], s["demo_id"]): s for s in scores}
    counts: dict[str, Counter] = {}
    for s in latest.values():
        if s["effect"] is not None:
            counts.setdefault(s["effect"], Counter()).update(
                scored=1, right=s["score"] == 1, wrong=s["score"] == -1, learned=s["learned"])
    concepts = {effect: {k: c[k] for k in ("scored", "right", "wrong", "learned")} for effect, c in sorted(counts.items())}
    return {"version": 1, "scored": len(latest), "unperceived": sum(s["effect"] is None for s in latest.values()),
            "concepts": {effect: {"version": 1, **c} for effect, c in concepts.items()}}


def test_the_tally_example_attached_to_a_launched_default_system(tmp_path, cil_endpoint):
    # the teacher holds before its test phase: the run lasts until this test lets it go on
    config = small_config("default", tmp_path, [cil_endpoint], teachers="hold")
    connect = ("--connect", cil_endpoint)
    system = CilProcess("launch", str(config), "--out", str(tmp_path / "run"), "--rerun", "off")
    recorder = tally = None
    try:
        for agent in AGENTS:
            system.wait_for(f"up: {agent} ", STARTUP_S)
        recorder = CilProcess("record", *connect, "--out", str(tmp_path / "bus.mcap"), "--until-finished")
        recorder.wait_for("recording ", 60)
        tally = CilProcess("attach", "tally.agent:TallyAgent", *connect, cwd=EXAMPLE)  # from the example's folder
        tally.wait_for("attached: tallyagent ", 60)  # named after its class
        system.wait_for(r"up: tallyagent \(attached\)", 30)

        keys = run_cil("keys", *connect, timeout=60)
        assert keys.returncode == 0, keys.stderr
        assert ("| `cil/tally/state` | TallyState | latest (1), durable | BLOCK, advanced publisher with cache | "
                "tallyagent | - | the tally after each score |") in keys.stdout, keys.stdout
        assert "| `cil/tally/get` | TallyRequest | TallyState | tallyagent | - |" in keys.stdout, keys.stdout
        assert "- **TallyState**: `version`: Literal[1], `scored`: int, `unperceived`: int, `concepts`: " in keys.stdout
        state_entry = next(e for e in cil("keys", *connect, "--json") if e["suffix"] == "tally/state")
        assert state_entry["message"]["name"] == "tally.messages.TallyState"

        progress = cil("echo", "cil/teacher/progress", *connect, "--count", "1", "--timeout", "120")
        deadline = time.monotonic() + 60  # the tally catches up with the scores the memory published before it came
        while (now := cil("call", "cil/tally/get", "{}", *connect))["scored"] < progress["taught"]:
            assert time.monotonic() < deadline, now
            time.sleep(0.5)
        assert now["scored"] == progress["taught"] == 3 and set(now["concepts"]) == {"angry", "unhappy", "love"}, now
        assert all(c["scored"] == c["learned"] == 1 for c in now["concepts"].values()), now
        love = cil("call", "cil/tally/get", '{"concept": "love"}', *connect)
        assert love["concepts"] == {"love": now["concepts"]["love"]}
        assert cil("echo", "cil/tally/state", *connect, "--count", "1", "--timeout", "30") == now
        refused = run_cil("call", "cil/tally/get", '{"concept": 3}', *connect, timeout=60)  # checked against its schema
        assert refused.returncode == 2 and "tally.messages.TallyRequest" in refused.stderr, refused.stderr

        cil("call", "cil/teacher/resume", json.dumps({"episode": progress["episode"]}), *connect)
        assert system.wait(180) == 0, system.output
        assert system.lines[-1] == "run completed; exit 0", system.output
        assert tally.wait(60) == 0, tally.output
        assert "stopped: tallyagent, as the run it joined finished (completed; run run)" in tally.output, tally.output
        assert recorder.wait(60) == 0, recorder.output
    finally:
        for proc in (tally, recorder, system):
            if proc is not None:
                proc.kill()

    path = tmp_path / "bus.mcap"
    bag = read_summary(path)
    channels = {c.topic: c for c in bag.channels.values()}
    schema = bag.schemas[channels["cil/tally/state"].schema_id]
    assert (schema.name, json.loads(schema.data)) == ("tally.messages.TallyState", state_entry["message"]["json_schema"])
    messages = [(c.topic, json.loads(m.data)) for c, m in iter_messages(path)]
    scores = [m for topic, m in messages if topic == "cil/memory/scores"]
    states = [m for topic, m in messages if topic == "cil/tally/state"]
    assert len(scores) >= 6  # three taught, three held out
    assert states[-1] == tally_of(scores), (states[-1], scores)
