"""Security: with [security] enabled the router denies by default and allows each identity exactly
what its agent's class declares. An authenticated identity that owns no agent attacks every key and
service with valid messages during a real teacher's lesson and changes nothing; an attached identity
gets its class's permissions and no more; a peer without credentials cannot connect."""

from __future__ import annotations

import asyncio
import json
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from cil.behaviours.lesson import default_lesson
from cil.runtime.agent import open_session
from cil.runtime.bus import Bus
from cil.runtime.catalog import Catalog
from cil.runtime.config import ZenohSettings, credentials_extra, load_config, system_classes
from cil.runtime.interface import Interface
from cil.messages import DemoMark, EvalLabel, JointState, Keys, RecognitionScore, RecognizeReply, RecognizeRequest
from cil.runtime.schemas import Empty
from cil.runtime.wire import NDArray
from tests.conftest import eventually
from tests.support.agents import Observer
from tests.support.intruder import FORGED_EFFECT, Intruder
from tests.support.processes import STARTUP_S, CilProcess
from tests.test_live_system import ACTIONS, FOLDS, PER_ACTION, small_config
from tests.test_reliability_faults import offline_fold

pytestmark = [pytest.mark.reliability, pytest.mark.integration, pytest.mark.slow]

AGENTS = ("body", "responder", "perception", "memory", "evaluator", "teacher")
USERS = {"launcher": "l-secret", **{name: f"{name}-secret" for name in AGENTS}, "teacher2": "t2-secret",
         "observer": "o-secret", "intruder": "i-secret"}

SECURITY = """
[security]
enabled = true
credentials = "credentials.txt"
attach = { teacher2 = "cil.agents.teacher.agent:TeacherAgent", observer = "tests.support.agents:Observer" }
"""


def secure_config(tmp_path, endpoint, *, teacher: bool, security: str = SECURITY):
    (tmp_path / "credentials.txt").write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    text = small_config(tmp_path, endpoint, sink="off", teacher=teacher).read_text()
    for name in AGENTS:
        text = text.replace(f'name = "{name}"\n', f'name = "{name}"\nuser = "{name}"\n')
    path = tmp_path / "secure.toml"
    path.write_text(text + security)
    return path


def catalog_of(config: Path) -> Catalog:
    """The keys of a config's configured and attach classes: what an intruder attacks."""
    return Catalog.of_classes(system_classes(load_config(config)))


def observer_bus(endpoint: str, extra: dict | None = None) -> Bus:
    """The observer identity, attached as tests.support.agents:Observer (its bus checks the same)."""
    session = open_session(ZenohSettings(mode="client", connect=[endpoint], extra={
        **credentials_extra("observer", USERS["observer"]), **(extra or {})}))
    return Bus(session, "small", "observer", interface=Interface.of(Observer))


async def close(bus: Bus | None) -> None:
    if bus is not None:
        await bus.close()
        bus.session.close()


def probe() -> RecognizeRequest:
    return RecognizeRequest(sequence=NDArray.from_numpy(np.linspace(0, 1, 60)[:, None] * np.ones((1, 4))))


async def test_intruder_changes_nothing_during_a_real_lesson(tmp_path, endpoint):
    run_dir = tmp_path / "run"
    config = secure_config(tmp_path, endpoint, teacher=True)
    catalog = catalog_of(config)
    system = CilProcess("launch", str(config), "--out", str(run_dir))
    observer = intruder = None
    clock: list[float] = [time.time()]
    labels: dict[str, str] = {}
    scores: list[RecognitionScore] = []
    answers: list[list] = []
    try:
        for name in ("memory", "body", "perception", "responder"):
            system.wait_for(f"up: {name}", STARTUP_S)
        observer = observer_bus(endpoint)

        async def on_state(msg: JointState) -> None:
            clock[0] = msg.stamp  # the body's clock: the intruder stamps its forgeries with it

        async def on_label(label: EvalLabel) -> None:
            labels[label.demo_id] = label.action
            intruder.demo_ids.append(label.demo_id)

        async def on_score(score: RecognitionScore) -> None:
            scores.append(score)

        intruder = Intruder(endpoint, "small", "intruder", USERS["intruder"], agents=list(AGENTS), catalog=catalog,
                            run=run_dir.name)
        observer.subscribe(Keys.JOINT_STATES, on_state)
        observer.subscribe(Keys.EVAL_LABELS, on_label)
        observer.subscribe(Keys.SCORES, on_score)
        deadline = time.monotonic() + 220
        while system.proc.poll() is None and time.monotonic() < deadline:
            await asyncio.to_thread(intruder.attack, clock[0] + 0.05)  # during lessons: just after the body's last frame
            if intruder.rounds % 3 == 0 and "finished: teacher" not in system.output:  # the memory is up
                replies = await observer.query(Keys.RECOGNIZE.key("small"), probe(), timeout=5)
                answers.append([r.ok.payload.to_bytes() if r.ok is not None else None for r in replies])
            await asyncio.sleep(0.1)
        assert system.wait(30) == 0, system.output
    finally:
        await close(observer)
        if intruder is not None:
            intruder.close()
        system.kill()

    # the intruder was heard by nobody and heard nothing
    assert {Keys.DEMONSTRATIONS.suffix, Keys.TEACHING_PROGRESS.suffix, "errors/{agent}"} <= {
        t.suffix for t in catalog.topics()}
    assert intruder.rounds >= 20 and intruder.sent >= 20 * 2 * len(catalog.topics())
    assert intruder.queries == 0 and intruder.received == 0, system.output[-3000:]
    # memory/recognize was answered by the memory alone, every time it was asked
    assert len(answers) >= 4 and all(len(a) == 1 and a[0] is not None for a in answers), answers
    assert all(RecognizeReply.model_validate_json(a[0]).effect != FORGED_EFFECT for a in answers)
    # the memory learned exactly the teacher's demonstrations, each with its action's effect
    table = default_lesson()
    n_train = len(ACTIONS) * PER_ACTION - len(ACTIONS) * PER_ACTION // FOLDS
    current = (run_dir / "memory" / "CURRENT").read_text().strip()
    learned = json.loads((run_dir / "memory" / current / "state.json").read_text())
    assert learned["demonstrations"] == n_train
    assert len(labels) == len(ACTIONS) * PER_ACTION  # every label the teacher gave, and no forged one
    poisoned = [s.demo_id for s in scores if s.effect != table.effect_of(labels[s.demo_id])]
    assert poisoned == [] and {s.demo_id for s in scores} == set(labels)
    # and the evaluator's results are those of the same demonstrations learned offline, unattacked
    fold = json.loads((run_dir / "results.json").read_text())["folds"][0]
    offline = offline_fold()
    assert fold["scores"] == offline["scores"]
    assert (fold["wm_size"], fold["ltm_size"], fold["accuracy"]) == (
        offline["wm_size"], offline["ltm_size"], offline["accuracy"])
    print(f"intruder: {intruder.rounds} rounds, {intruder.sent} puts and deletes on {len(catalog.topics())} topics, "
          f"queryables on {len(catalog.services())} services; 0 delivered, 0 queries reached it; "
          f"{len(answers)} recognize queries answered by the memory only")


async def test_attached_identity_has_its_class_permissions_and_no_more(tmp_path, endpoint):
    system = CilProcess("launch", str(secure_config(tmp_path, endpoint, teacher=False)), "--out", str(tmp_path / "run"))
    observer = impostor = late = None
    try:
        system.wait_for("up: memory", STARTUP_S)
        system.wait_for("up: body", STARTUP_S)
        observer = observer_bus(endpoint)
        labels: list[EvalLabel] = []
        scores: list[RecognitionScore] = []

        async def on_label(label: EvalLabel) -> None:
            labels.append(label)

        async def on_score(score: RecognitionScore) -> None:
            scores.append(score)

        observer.subscribe(Keys.EVAL_LABELS, on_label)
        observer.subscribe(Keys.SCORES, on_score)

        # no credentials: the router does not even let it connect
        anonymous = CilProcess("attach", "cil.agents.teacher.agent:TeacherAgent", "--connect", endpoint, "--mode", "client",
                               "--namespace", "small", "--param", "wait_for_agents=[]")
        assert await asyncio.to_thread(anonymous.wait, 60) == 1
        assert "the system refused the session: it may be secured (pass --user" in anonymous.output, anonymous.output

        # teacher2 may do what a teacher does (labels, marks), not what the memory does (scores, recognize)
        impostor = Intruder(endpoint, "small", "teacher2", USERS["teacher2"], agents=["memory"],
                            catalog=catalog_of(tmp_path / "secure.toml"))
        await asyncio.sleep(1.0)
        score = RecognitionScore(demo_id="t2-x", predicted="angry", effect="angry", score=1, log_likelihood=0.0,
                                 learned=True)
        for k in range(5):
            impostor._publisher(Keys.SCORES.key("small"), durable=True).put(score.model_dump_json())
            impostor._publisher(Keys.EVAL_LABELS.key("small"), durable=True).put(
                EvalLabel(demo_id=f"t2-{k}", action="strike_right").model_dump_json())
            impostor._publisher(Keys.DEMO_MARKS.key("small"), durable=False).put(
                DemoMark(demo_id=f"t2-{k}", phase="begin", stamp=0.0).model_dump_json())
        await eventually(lambda: len(labels) == 5, timeout=10, what="teacher2's labels")
        # a durable topic's history crosses the rules too: a subscriber that joins now gets it
        late = observer_bus(endpoint)
        late_labels: list[EvalLabel] = []

        async def on_late_label(label: EvalLabel) -> None:
            late_labels.append(label)

        late.subscribe(Keys.EVAL_LABELS, on_late_label)
        await eventually(lambda: len(late_labels) == 5, timeout=10, what="teacher2's labels as history")
        replies = await observer.query(Keys.RECOGNIZE.key("small"), probe(), timeout=5)
        assert len(replies) == 1 and RecognizeReply.model_validate_json(replies[0].ok.payload.to_bytes()).effect is None
        await asyncio.sleep(1.0)
        assert scores == [] and impostor.queries == 0 and impostor.received == 0
        await asyncio.to_thread(impostor.close)
        impostor = None

        # and as the agent it attaches as, it teaches: through the same router, learned
        teacher = CilProcess("attach", "cil.agents.teacher.agent:TeacherAgent", "--connect", endpoint, "--mode", "client",
                             "--namespace", "small", "--name", "teacher2", "--user", "teacher2",
                             "--param", "per_action=1", "--param", "protocol=train_all",
                             "--param", "announce_episodes=false", "--param", f"actions={json.dumps(ACTIONS)}",
                             env={"CIL_PASSWORD": USERS["teacher2"]})
        assert await asyncio.to_thread(teacher.wait, 120) == 0, teacher.output
        learned = (await observer.request(Keys.SNAPSHOT, Empty(), timeout=10)).state
        assert learned.demonstrations == len(ACTIONS)
        assert len(scores) == len(ACTIONS) and all(s.score != 0 for s in scores)
    finally:
        await close(late)
        await close(observer)
        if impostor is not None:
            impostor.close()
        system.signal(signal.SIGTERM)
        system.wait(15)
