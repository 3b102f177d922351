"""The memory agent over Zenoh: learns in order while consolidating in the background, equals
the offline fold score for score (each against the memory of the demonstrations before it, even
when consolidation is slow), answers other agents at once while it clusters, reports unknown
effects, restores its snapshot."""

from __future__ import annotations

import asyncio
import statistics
import time

import pytest

from cil.agents.memory.agent import MemoryAgent
from cil.experiment.run import run_fold
from cil.agents.memory.params import MemoryParams
from cil.behaviours.protocol import fold_plan
from cil.runtime.agent import Agent
from cil.messages import (DemonstrationEvent, EpisodeMark, EpisodeReport, Keys, MemoryState, RecognitionScore,
                          RecognizeRequest)
from cil.runtime.schemas import Empty
from cil.runtime.wire import NDArray
from cil.sim.recording import record_dataset
from cil.testing import assert_responsive
from tests.conftest import eventually

pytestmark = [pytest.mark.integration, pytest.mark.slow]


@pytest.fixture(scope="module")
def dataset():
    return record_dataset(per_action=10, seed=0)


class Feeder(Agent):
    """Stands where perception and the teacher stand: feeds the memory, watches what it says."""

    publishes = (Keys.DEMONSTRATIONS, Keys.EPISODES)
    subscribes = (Keys.SCORES, Keys.MEMORY_STATE, Keys.EPISODE_REPORTS)
    calls = (Keys.RECOGNIZE, Keys.SNAPSHOT)

    async def setup(self) -> None:
        self.scores: list[RecognitionScore] = []
        self.states: list[MemoryState] = []
        self.reports: list[EpisodeReport] = []
        self.bus.subscribe(Keys.SCORES, self._score)
        self.bus.subscribe(Keys.MEMORY_STATE, self._state, depth=10_000)
        self.bus.subscribe(Keys.EPISODE_REPORTS, self._report)

    async def _score(self, msg: RecognitionScore) -> None:
        self.scores.append(msg)

    async def _state(self, msg: MemoryState) -> None:
        self.states.append(msg)

    async def _report(self, msg: EpisodeReport) -> None:
        self.reports.append(msg)

    def send(self, demo_id: str, x, effect: str | None, learn: bool = True) -> None:
        self.bus.publish(Keys.DEMONSTRATIONS, DemonstrationEvent(
            demo_id=demo_id, source="teacher", episode="e1", learn=learn, sequence=NDArray.from_numpy(x),
            joints=("a", "b", "c", "d"), effect=effect, confidence=1.0, stamp_begin=0.0, stamp_end=1.0))


async def test_burst_of_demonstrations_learned_in_order_equals_offline(agents, dataset, tmp_path):
    memory_params = MemoryAgent.Params(regenerate=False, snapshot=tmp_path / "mem.npz")
    await agents.start(MemoryAgent, "memory", memory_params)
    feeder = await agents.start(Feeder, "feeder")
    await asyncio.sleep(0.3)
    plan = fold_plan(dataset.action, 5, 0)[0]
    feeder.bus.publish(Keys.EPISODES, EpisodeMark(episode="e1", phase="begin", demos=len(dataset)))
    for k, i in enumerate(plan.train_order):  # as fast as the bus takes them: most arrive mid-consolidation
        feeder.send(f"train-{k}", dataset.sequences[i], dataset.effect[i])
    feeder.send("unknown", dataset.sequences[0], None)
    for k, i in enumerate(plan.test):
        feeder.send(f"test-{k}", dataset.sequences[i], dataset.effect[i], learn=False)

    # requests are answered while the memory clusters
    answered_while_consolidating = 0
    deadline = time.monotonic() + 120
    while len(feeder.scores) < len(plan.train_order) + 1 + len(plan.test):
        assert time.monotonic() < deadline, f"only {len(feeder.scores)} scores"
        if feeder.states and feeder.states[-1].consolidating:
            reply = await feeder.bus.request(Keys.RECOGNIZE, RecognizeRequest(
                sequence=NDArray.from_numpy(dataset.sequences[0])), timeout=5)
            answered_while_consolidating += feeder.states[-1].consolidating and reply.effect is not None
        await asyncio.sleep(0.005)
    assert answered_while_consolidating > 0
    assert any(s.consolidating for s in feeder.states)

    feeder.bus.publish(Keys.EPISODES, EpisodeMark(episode="e1", phase="end", demos=len(dataset)))
    await eventually(lambda: feeder.reports, timeout=30, what="the episode report")
    report = feeder.reports[0]
    offline = run_fold(0, [(dataset.sequences[i], dataset.effect[i]) for i in plan.train_order],
                       [(dataset.sequences[i], dataset.effect[i]) for i in plan.test],
                       MemoryParams().model_dump(mode="json"), 0)
    assert report.demonstrations == len(plan.train_order)  # every one once; the unknown one not learned
    assert (report.wm_size, report.ltm_size) == (offline["wm_size"], offline["ltm_size"])
    assert report.prototypes_per_effect == offline["prototypes_per_effect"]
    test_scores = [s for s in feeder.scores if s.demo_id.startswith("test-")]
    assert [s.demo_id for s in test_scores] == [f"test-{k}" for k in range(len(plan.test))]
    assert sum(s.score == 1 for s in test_scores) / len(test_scores) == offline["accuracy"]
    unknown = next(s for s in feeder.scores if s.demo_id == "unknown")
    assert unknown.score == 0 and not unknown.learned
    train = [s for s in feeder.scores if s.demo_id.startswith("train-")]
    assert [s.demo_id for s in train] == [f"train-{k}" for k in range(len(plan.train_order))]  # in order, none lost
    assert [s.score for s in train] == offline["scores"]  # a burst queued behind consolidations scores as offline


async def test_slow_consolidation_keeps_scores_exact_and_replies_prompt(agents, dataset, tmp_path):
    """Demonstration n is scored against the memory of 1..n-1 however long consolidating takes,
    while recognize requests are answered at once from the last settled memory."""
    delay = 1.5
    memory_params = MemoryAgent.Params(regenerate=False, snapshot=tmp_path / "mem", consolidation_delay_s=delay)
    await agents.start(MemoryAgent, "memory", memory_params)
    feeder = await agents.start(Feeder, "feeder")
    await asyncio.sleep(0.3)
    order = [i for i in fold_plan(dataset.action, 5, 0)[0].train_order if dataset.effect[i] in ("angry", "love")][:12]
    feeder.bus.publish(Keys.EPISODES, EpisodeMark(episode="e1", phase="begin", demos=len(order)))
    for k, i in enumerate(order):  # a burst: most wait behind a consolidation
        feeder.send(f"train-{k}", dataset.sequences[i], dataset.effect[i])

    probe = RecognizeRequest(sequence=NDArray.from_numpy(dataset.sequences[order[0]]))
    latencies = []
    deadline = time.monotonic() + 120
    while len(feeder.scores) < len(order):
        assert time.monotonic() < deadline, f"only {len(feeder.scores)} scores"
        if feeder.states and feeder.states[-1].consolidating:
            sent = time.monotonic()
            reply = await feeder.bus.request(Keys.RECOGNIZE, probe, timeout=delay)
            latencies.append(time.monotonic() - sent)
            assert reply.effect is not None
        await asyncio.sleep(0.05)
    offline = run_fold(0, [(dataset.sequences[i], dataset.effect[i]) for i in order],
                       [(dataset.sequences[order[0]], dataset.effect[order[0]])], MemoryParams().model_dump(mode="json"), 0)
    assert [s.demo_id for s in feeder.scores] == [f"train-{k}" for k in range(len(order))]
    assert [s.score for s in feeder.scores] == offline["scores"]
    assert sum(s.consolidating for s in feeder.states) >= 2  # several slow consolidations happened
    # a reply that waited for the consolidation would take the rest of its delay (0.75 s on
    # average); answered from the settled memory it takes milliseconds (the odd one longer when
    # the shared machine deschedules us or the clustering holds the GIL, never a whole delay)
    assert len(latencies) >= 5 and statistics.median(latencies) < 0.1 and max(latencies) < delay, latencies
    assert_responsive(await agents.lag())  # the memory's loop (this test's) stayed free while it clustered


async def test_memory_restores_its_snapshot(agents, dataset, tmp_path):
    params = MemoryAgent.Params(regenerate=False, snapshot=tmp_path / "mem.npz")
    await agents.start(MemoryAgent, "memory", params)
    feeder = await agents.start(Feeder, "feeder")
    await asyncio.sleep(0.3)
    for k in range(12):
        feeder.send(f"d{k}", dataset.sequences[k], dataset.effect[k])
    await eventually(lambda: feeder.states and feeder.states[-1].demonstrations == 12, timeout=60,
                     what="12 demonstrations learned")
    before = await feeder.bus.request(Keys.SNAPSHOT, Empty(), timeout=10)
    probe = RecognizeRequest(sequence=NDArray.from_numpy(dataset.sequences[20]))
    answer = await feeder.bus.request(Keys.RECOGNIZE, probe)
    agents.tasks[0].cancel()  # the memory goes away ...
    await asyncio.sleep(0.5)
    await agents.start(MemoryAgent, "memory2", params)  # ... and a new one restores it
    await asyncio.sleep(0.3)
    after = await feeder.bus.request(Keys.SNAPSHOT, Empty(), timeout=10)
    assert after.state.model_copy(update={"last_event": ""}) == before.state.model_copy(update={"last_event": ""})
    assert after.state.last_event.startswith("restored")
    assert await feeder.bus.request(Keys.RECOGNIZE, probe) == answer

    # a demonstration sent again is answered with the score it got before, and not learned again
    recorded = next(s for s in feeder.scores if s.demo_id == "d7")
    feeder.send("d7", dataset.sequences[30], dataset.effect[30])
    await eventually(lambda: [s.demo_id for s in feeder.scores].count("d7") == 2, timeout=10,
                     what="the repeated demonstration's score")
    assert [s for s in feeder.scores if s.demo_id == "d7"] == [recorded, recorded]
    again = await feeder.bus.request(Keys.SNAPSHOT, Empty(), timeout=10)
    assert again.state.demonstrations == 12
