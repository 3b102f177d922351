"""Faults: an agent (memory, perception, body) is SIGKILLed in the middle of a run; the supervisor
restarts it; the memory restores its snapshot and recovers what was published while it was down
(durable topics), a lesson lost with the perception or the body is performed again by the
teacher; the run ends exactly as one without a fault, every demonstration learned once.
A late-joining memory catches up."""

from __future__ import annotations

import asyncio
import json
import os
import signal

import pytest

from cil.agents.memory.agent import MemoryAgent
from cil.experiment.run import run_fold
from cil.agents.memory.params import MemoryParams
from cil.behaviours.protocol import fold_plan
from cil.messages import Keys, MemoryState
from cil.runtime.config import ZenohSettings
from cil.runtime.schemas import Empty, RuntimeKeys
from cil.sim.recording import record_dataset
from cil.testing import Client, LagWatch
from tests.conftest import eventually
from tests.support.processes import STARTUP_S, CilProcess
from tests.test_live_system import ACTIONS, FOLDS, PER_ACTION, small_config, subset_table
from tests.test_memory_agent import Feeder

pytestmark = [pytest.mark.reliability, pytest.mark.integration, pytest.mark.slow]


def offline_fold() -> dict:
    dataset = record_dataset(per_action=PER_ACTION, seed=0, lesson=subset_table())
    plan = fold_plan(dataset.action, FOLDS, 0)[0]
    return run_fold(0, [(dataset.sequences[i], dataset.effect[i]) for i in plan.train_order],
                    [(dataset.sequences[i], dataset.effect[i]) for i in plan.test],
                    MemoryParams().model_dump(mode="json"), 0)


@pytest.mark.parametrize("victim", ["memory", "perception", "body"])
async def test_agent_killed_mid_run_and_nothing_is_lost(tmp_path, endpoint, victim, cil_lag):
    run_dir = tmp_path / "run"
    # Reactions at once: the run is busiest, and a body killed mid-motion used to resume its clock
    # behind stamps it had published, so the next reaction fell outside perception's window
    # (17 of 18 learned in 1 of 3 runs; docs/reliability.md).
    cfg = small_config(tmp_path, endpoint, sink="off")
    cfg.write_text(cfg.read_text().replace("[launch]", "[launch]\nrestart = { max_restarts = 3, backoff_s = 0.2 }"))
    proc = CilProcess("launch", str(cfg), "--out", str(run_dir))
    client = Client(ZenohSettings(connect=[endpoint]), "small")
    scores = client.subscribe(Keys.SCORES)
    errors = client.subscribe(RuntimeKeys.ERRORS)  # what was refused: a failure says it
    try:
        async with LagWatch(client) as lag:
            (up,) = await asyncio.to_thread(proc.wait_for, rf"up: {victim} \(pid (\d+)\)", STARTUP_S)
            await eventually(lambda: len(scores.messages) >= 7, timeout=120, what="7 scores before the fault")
            os.kill(int(up.group(1)), signal.SIGKILL)
            assert await asyncio.to_thread(proc.wait, 200) == 0, proc.output
    finally:
        proc.kill()
        await client.close()
    cil_lag.add(lag.figures)
    assert f"crashed: {victim}" in proc.output and len(proc.wait_for(rf"up: {victim}", 1, count=2)) == 2

    fold = json.loads((run_dir / "results.json").read_text())["folds"][0]
    offline = offline_fold()
    n_train = len(ACTIONS) * PER_ACTION - len(ACTIONS) * PER_ACTION // FOLDS
    current = (run_dir / "memory" / "CURRENT").read_text().strip()
    learned = json.loads((run_dir / "memory" / current / "state.json").read_text())
    seen = {"not learned (the test fold's, and any lost)": [(s.demo_id, s.effect) for s in scores.messages
                                                            if not s.learned],
            "refused": [(e.agent, e.error) for e in errors.messages], "log": proc.output[-6000:]}
    assert learned["demonstrations"] == n_train, seen  # each training demonstration learned exactly once
    assert (fold["wm_size"], fold["ltm_size"], fold["accuracy"]) == (
        offline["wm_size"], offline["ltm_size"], offline["accuracy"])
    assert fold["regeneration"] and all(r["success"] for r in fold["regeneration"].values())


async def test_late_joining_memory_catches_up(agents, tmp_path):
    dataset = record_dataset(per_action=2, seed=4)
    feeder = await agents.start(Feeder, "feeder")
    for k in range(12):  # published before any memory exists
        feeder.send(f"early-{k}", dataset.sequences[k], dataset.effect[k])
    await asyncio.sleep(0.5)
    await agents.start(MemoryAgent, "memory", MemoryAgent.Params(regenerate=False, snapshot=tmp_path / "mem"))
    await eventually(lambda: feeder.states and feeder.states[-1].demonstrations == 12, timeout=60,
                     what="the late memory learning all 12")
    state: MemoryState = (await feeder.bus.request(Keys.SNAPSHOT, Empty(), timeout=10)).state
    assert state.demonstrations == 12 and len(state.concepts) == len(set(dataset.effect[:12]))
