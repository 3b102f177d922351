"""The fleet of config/fleet.toml, small: three robots on one router, nao1 and nao2 taught
different concepts, an exchange, every robot tested on one held-out fold and regenerating."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest

from cil.runtime.config import ZenohSettings
from cil.testing import Client, LagWatch, assert_responsive
from tests.support.processes import CilProcess

pytestmark = [pytest.mark.integration, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]
ACTIONS = ["strike_right", "hit_head", "fist_up_down", "heart_sign", "cut_through"]  # one per concept
PER_ACTION, FOLDS = 8, 4  # 6 taught (enough to consolidate a prototype), 2 held out, per action
FLEET_P99_MS = 250  # the loop-lag bound for fifteen agents and a coordinator on one machine


def small_fleet(tmp_path: Path, endpoint: str) -> Path:
    """config/fleet.toml with a few demonstrations of one action per concept, third agents that
    react at once."""
    text = (REPO / "config" / "fleet.toml").read_text()
    text = text.replace('listen = ["tcp/127.0.0.1:0"]', f'listen = ["{endpoint}"]')
    text = text.replace("per_action = 15, seed = 0, folds = 5,",
                        f"per_action = {PER_ACTION}, seed = 0, folds = {FOLDS}, actions = {json.dumps(ACTIONS)},")
    text = text.replace('class = "cil.agents.perception.agent:PerceptionAgent"',
                        'class = "cil.agents.perception.agent:PerceptionAgent"\nparams = { per_expression = 80 }')
    text = text.replace('class = "cil.agents.responder.agent:ResponderAgent"',  # reacts at once (timing: test_live_reactions)
                        'class = "cil.agents.responder.agent:ResponderAgent"\nparams = { delay_s = [0, 0] }')
    text = text.replace("max_run_s = 2400", "max_run_s = 400")
    assert text.count(f"per_action = {PER_ACTION}") == 3 and text.count("per_expression") == 3
    assert text.count("delay_s") == 3
    path = tmp_path / "fleet.toml"
    path.write_text(text)
    return path


async def test_small_fleet_exchanges_concepts_and_every_robot_knows_all(tmp_path, cil_endpoint, cil_lag):
    run_dir = tmp_path / "run"
    proc = CilProcess("launch", str(small_fleet(tmp_path, cil_endpoint)), "--out", str(run_dir))
    client = Client(ZenohSettings(connect=[cil_endpoint]), "fleet")
    try:
        async with LagWatch(client) as lag:  # every robot's agents, read while the run lasts
            assert await asyncio.to_thread(proc.wait, 420) == 0, proc.output
    finally:
        proc.kill()
        await client.close()
    cil_lag.add(lag.figures)
    # Sixteen processes share 2 cores here, so the scheduler alone reached a p99 of 107.6 ms once
    # (53.8 ms in the run before); a loop blocked by training or physics stalls for seconds.
    assert_responsive(lag.figures, p99_ms=FLEET_P99_MS)
    fleet = json.loads((run_dir / "fleet.json").read_text())
    robots = {r["namespace"]: r for r in fleet["robots"]}
    assert list(robots) == ["nao1", "nao2", "nao3"]
    taught = PER_ACTION - PER_ACTION // FOLDS
    assert [robots[ns]["taught"] for ns in robots] == [2 * taught, 3 * taught, 0]
    assert robots["nao1"]["taught_concepts"] == ["anger", "unhappiness"]
    assert {k: set(v) for k, v in robots["nao1"]["imported_from"].items()} == {"nao2": {"happiness", "love", "disgust"}}
    assert {k: set(v) for k, v in robots["nao2"]["imported_from"].items()} == {"nao1": {"anger", "unhappiness"}}
    assert set(robots["nao3"]["imported_from"]["nao1"]) == {"anger", "unhappiness", "happiness", "love", "disgust"}
    assert robots["nao1"]["ltm_size"] == robots["nao2"]["ltm_size"] == robots["nao3"]["ltm_size"]  # one knowledge
    for ns, robot in robots.items():
        seen = {k: robot[k] for k in ("accuracy", "wm_size", "ltm_size", "prototypes_per_concept", "regeneration")}
        assert robot["n_test"] == len(ACTIONS) * (PER_ACTION // FOLDS), ns
        assert robot["accuracy"] == 1.0, (ns, seen)
        assert robot["ltm_size"] >= 1, (ns, seen)  # prototypes travelled, not only exemplars
        assert len(robot["regeneration"]) == 5 and robot["regeneration_success_rate"] == 1.0, (ns, seen)
    concepts = {"anger", "unhappiness", "happiness", "love", "disgust"}  # named as the concept table names them
    assert all(set(step["added"] + step["merged"]) <= concepts for step in fleet["exchange"]), fleet["exchange"]
    assert fleet["exchange"][0]["added"] and set(fleet["exchange"][0]["added"]) <= {"happiness", "love", "disgust"}
    for robot in robots.values():
        assert set(robot["prototype_concepts"]) <= concepts and robot["prototype_concepts"], robot["prototype_concepts"]
        assert all(r["produced"] == concept for concept, r in robot["regeneration"].items()), robot["regeneration"]
    assert (run_dir / "fleet_protosymbols.png").stat().st_size > 0
    assert (run_dir / "nao1" / "memory" / "CURRENT").exists()  # each robot's files in its own folder
    assert "fleet: nao3 <- nao2: added [], merged [], " in proc.output  # nao2 had nothing nao3 lacked
