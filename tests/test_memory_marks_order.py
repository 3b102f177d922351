"""The memory does not rely on the order in which episode marks and demonstrations arrive (they
travel on different keys; a replayed recording sends them back to back): demonstrations before
their episode's begin, an end before its last demonstrations, the next episode right behind it,
and each episode still equals the offline fold."""

from __future__ import annotations

import pytest

from cil.agents.memory.agent import MemoryAgent
from cil.agents.memory.params import MemoryParams
from cil.behaviours.protocol import fold_plan
from cil.experiment.run import run_fold
from cil.messages import DemonstrationEvent, EpisodeMark, Keys
from cil.runtime.wire import NDArray
from cil.sim.recording import record_dataset
from tests.conftest import eventually
from tests.test_memory_agent import Feeder

pytestmark = [pytest.mark.integration, pytest.mark.slow]


async def test_marks_overtaken_by_demonstrations_and_vice_versa(agents, tmp_path):
    dataset = record_dataset(per_action=4, seed=0)
    plans = fold_plan(dataset.action, 3, 0)[0], fold_plan(dataset.action, 3, 1)[0]
    await agents.start(MemoryAgent, "memory", MemoryAgent.Params(regenerate=False, snapshot=tmp_path / "mem"))
    feeder = await agents.start(Feeder, "feeder")

    def demo(episode: str, k: int, i: int, learn: bool) -> None:
        feeder.bus.publish(Keys.DEMONSTRATIONS, DemonstrationEvent(
            demo_id=f"{episode}-{k}", source="teacher", episode=episode, learn=learn,
            sequence=NDArray.from_numpy(dataset.sequences[i]), joints=("a", "b", "c", "d"),
            effect=dataset.effect[i], confidence=1.0, stamp_begin=0.0, stamp_end=1.0))

    def mark(episode: str, phase: str, demos: int) -> None:
        feeder.bus.publish(Keys.EPISODES, EpisodeMark(episode=episode, phase=phase, demos=demos))

    for episode, plan in zip(("e1", "e2"), plans):
        lessons = [(i, True) for i in plan.train_order] + [(i, False) for i in plan.test]
        demo(episode, 0, *lessons[0])  # before its begin
        demo(episode, 1, *lessons[1])
        mark(episode, "begin", len(lessons))
        for k, lesson in enumerate(lessons[2:-3], 2):
            demo(episode, k, *lesson)
        mark(episode, "end", len(lessons))  # before its last three demonstrations
        for k, lesson in enumerate(lessons[-3:], len(lessons) - 3):
            demo(episode, k, *lesson)
    await eventually(lambda: len(feeder.reports) == 2, timeout=180, what="both episode reports")

    for report, plan in zip(feeder.reports, plans):
        offline = run_fold(0, [(dataset.sequences[i], dataset.effect[i]) for i in plan.train_order],
                           [(dataset.sequences[i], dataset.effect[i]) for i in plan.test],
                           MemoryParams().model_dump(mode="json"), 0)
        scores = [s for s in feeder.scores if s.episode == report.episode]
        train = [s.score for s in scores if s.learned]
        test = [s for s in scores if not s.learned]
        assert report.demonstrations == len(plan.train_order)
        assert train == offline["scores"], report.episode
        assert (report.wm_size, report.ltm_size, report.prototypes_per_effect) == (
            offline["wm_size"], offline["ltm_size"], offline["prototypes_per_effect"])
        assert sum(s.score == 1 for s in test) / len(test) == offline["accuracy"]
    assert [r.episode for r in feeder.reports] == ["e1", "e2"]
