"""Fleet coordinator: several robots on one Zenoh network teach one another what they were taught.

Each robot (its own namespace: body, third agent, perception, memory and a teacher) is taught some
concepts of one fold's training set; its teacher holds before the test phase
(``hold_before_test``). Once every robot has said so on ``<ns>/teacher/progress``, the coordinator
runs the exchange in the configured order, each step one ``<to>/memory/import`` request naming
``<from>`` (the importing memory fetches the concepts itself), then lets every teacher go on
(``<ns>/teacher/resume``): every robot is tested on the same held-out fold and performs every
concept it knows, its own third agent judging. From each robot's labels, scores and episode
report it writes ``fleet.json`` and ``fleet_protosymbols.png`` (``evaluation.fleet``), then
finishes, which ends the run when the config marks it ``ends_run``.
"""

from __future__ import annotations

import asyncio
import functools
import time
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, model_validator

from cil.behaviours.lesson import load_lesson
from cil.behaviours.lesson_source import given_lesson_problems, lesson_in_force
from cil.evaluation.fleet import robot_summary, write_fleet
from cil.evaluation.folds import fold_result
from cil.evaluation.report import pyplot
from cil.runtime.agent import Agent
from cil.runtime.checks import Problem
from cil.messages import (EpisodeReport, EvalLabel, ImportRequest, Keys, RecognitionScore, ResumeRequest,
                          TeachingProgress)
from cil.runtime.schemas import NAMESPACE_PATTERN


class Exchange(BaseModel):
    """One step of the exchange: robot ``to`` imports (some of) what robot ``from`` knows."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    source: str = Field(alias="from", pattern=NAMESPACE_PATTERN)
    target: str = Field(alias="to", pattern=NAMESPACE_PATTERN)
    concepts: list[str] | None = Field(default=None, description="concept names; default every one it knows")


class FleetParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    robots: list[str] = Field(min_length=1, description="namespace of each robot")
    exchange: list[Exchange] = Field(default_factory=list, description="import steps, in order")
    lesson: Path | None = Field(
        default=None, description="the lesson file, or table1; default: the one the system serves (its lesson "
        "agent), else Table I. A launched system names it once, in its config's [shared]")
    sequences: bool = Field(default=False, description="send member sequences with the concepts")
    out: Path = Field(default=Path("."), description="folder of fleet.json; relative: the run folder")
    trained_timeout_s: float = Field(default=1800.0, gt=0, description="wait this long for every training set")
    transfer_timeout_s: float = Field(default=120.0, gt=0, description="wait this long for each import")
    report_timeout_s: float = Field(default=1800.0, gt=0, description="wait this long for every test phase")

    @model_validator(mode="after")
    def _steps_name_robots(self) -> "FleetParams":
        for k, step in enumerate(self.exchange):
            unknown = {step.source, step.target} - set(self.robots)
            if unknown:
                raise ValueError(f"exchange[{k}] names {sorted(unknown)}, not among robots {self.robots}")
            if step.source == step.target:
                raise ValueError(f"exchange[{k}]: from and to are both {step.source!r}")
        return self


class FleetAgent(Agent):
    Params = FleetParams
    params: FleetParams
    subscribes = (Keys.TEACHING_PROGRESS, Keys.EVAL_LABELS, Keys.SCORES, Keys.EPISODE_REPORTS)
    calls = (Keys.MEMORY_IMPORT, Keys.TEACHER_RESUME, Keys.LESSON)

    @classmethod
    def check(cls, params: FleetParams) -> list[Problem]:
        """The lesson can be taught, and every concept an exchange step names is in it."""
        problems = given_lesson_problems(params.lesson)
        if problems or params.lesson is None:
            return problems
        names = [e.name for e in load_lesson(params.lesson).concept]
        for k, step in enumerate(params.exchange):
            unknown = sorted(set(step.concepts or ()) - set(names))
            if unknown:
                problems.append(Problem(f"exchange.{k}.concepts", f"concepts {unknown} are not in the lesson "
                                        f"{params.lesson}", f"name concepts of the lesson: {names}"))
        return problems

    async def setup(self) -> None:
        await self.offload(pyplot)  # matplotlib, for the figure at the end: loaded at start-up, off the loop
        self.lesson = await lesson_in_force(self.bus, self.params.lesson, self.log)
        self.out = self.params.out if self.params.out.is_absolute() else Path(self.context.run_dir) / self.params.out
        loop = asyncio.get_running_loop()
        self.labels: dict[str, dict[str, EvalLabel]] = {ns: {} for ns in self.params.robots}
        self.scores: dict[str, dict[str, RecognitionScore]] = {ns: {} for ns in self.params.robots}
        self.trained = {ns: loop.create_future() for ns in self.params.robots}
        self.reports = {ns: loop.create_future() for ns in self.params.robots}
        self.exchanged = False
        self.pending: set[asyncio.Task] = set()  # resumes sent from a handler
        for ns in self.params.robots:  # each robot's keys, in its own namespace
            for topic, handler in ((Keys.TEACHING_PROGRESS, self._on_progress), (Keys.EVAL_LABELS, self._on_label),
                                   (Keys.SCORES, self._on_score), (Keys.EPISODE_REPORTS, self._on_report)):
                self.bus.subscribe(topic, functools.partial(handler, ns), key=topic.pattern(ns))

    async def _on_progress(self, ns: str, msg: TeachingProgress) -> None:
        if not self.trained[ns].done():
            self.trained[ns].set_result(msg)
        elif self.exchanged:  # a restarted robot taught its training set again: the exchange is behind us
            self.log.warning("%s holds again (restarted?): letting it test", ns)
            task = asyncio.create_task(self._resume(ns, msg.episode))
            self.pending.add(task)
            task.add_done_callback(self.pending.discard)

    async def _resume(self, ns: str, episode: str) -> None:
        await self.bus.request(Keys.TEACHER_RESUME, ResumeRequest(episode=episode), namespace=ns)

    async def _on_label(self, ns: str, msg: EvalLabel) -> None:
        self.labels[ns][msg.demo_id] = msg

    async def _on_score(self, ns: str, msg: RecognitionScore) -> None:
        self.scores[ns].setdefault(msg.demo_id, msg)  # a score recovered twice counts once

    async def _on_report(self, ns: str, msg: EpisodeReport) -> None:
        if not self.reports[ns].done():
            self.reports[ns].set_result(msg)

    async def _all(self, futures: dict[str, asyncio.Future], timeout: float, what: str) -> dict:
        try:
            async with asyncio.timeout(timeout):
                return {ns: await future for ns, future in futures.items()}
        except TimeoutError as exc:
            missing = sorted(ns for ns, f in futures.items() if not f.done())
            raise RuntimeError(f"no {what} from {missing} within {timeout} s") from exc

    def _say(self, line: str) -> None:
        print(line, flush=True)
        self.log.info("%s", line)

    async def run(self) -> None:
        p = self.params
        started = time.monotonic()
        progress = await self._all(self.trained, p.trained_timeout_s, "training set taught")
        self._say(f"fleet: every robot taught ({', '.join(f'{ns} {m.taught}' for ns, m in progress.items())} "
                  f"demonstrations); exchanging")
        imported: dict[str, dict[str, list[str]]] = {ns: {} for ns in p.robots}
        steps = []
        for step in p.exchange:
            effect_of = {e.name: e.effect for e in self.lesson.concept}
            effects = [effect_of[c] for c in step.concepts] if step.concepts else None
            began = time.monotonic()
            reply = await self.bus.request(Keys.MEMORY_IMPORT, ImportRequest(
                source=step.source, effects=effects, sequences=p.sequences), namespace=step.target,
                timeout=p.transfer_timeout_s)
            added, merged = ([self.lesson.entry_for_effect(e).name for e in effects]
                             for effects in (reply.added, reply.merged))
            imported[step.target][step.source] = added + merged
            steps.append({"from": step.source, "to": step.target, "added": added, "merged": merged,
                          "duplicates": reply.duplicates, "ms": 1000 * (time.monotonic() - began)})
            self._say(f"fleet: {step.target} <- {step.source}: added {added}, merged {merged}, {reply.duplicates} "
                      f"already known; now LTM {reply.ltm_size}")
        self.exchanged = True
        for ns, msg in progress.items():
            await self._resume(ns, msg.episode)
        self._say("fleet: exchange done; every robot is tested on the held-out fold")
        reports = await self._all(self.reports, p.report_timeout_s, "episode report")
        concept_of_effect = {e.effect: e.name for e in self.lesson.concept}
        robots = []
        for ns in p.robots:
            fold = fold_result(0, self.labels[ns], list(self.scores[ns].values()), reports[ns], self.lesson)
            train = [label for label in self.labels[ns].values() if label.split == "train"]
            concepts = sorted({self.lesson.concept_of(label.action) for label in train})
            robots.append(robot_summary(ns, len(train), concepts, imported[ns], fold, concept_of_effect))
            regen = fold["regeneration"]
            self._say(f"fleet: {ns}: accuracy {fold['accuracy']:.1%} on {fold['n_test']} held out, LTM "
                      f"{fold['ltm_size']}, regeneration {sum(r['success'] for r in regen.values())}/{len(regen)}")
        await self.offload(write_fleet, robots, self.out, concept_of_effect,
                           {"exchange": steps, "seconds": time.monotonic() - started})
        self._say(f"fleet: results in {self.out / 'fleet.json'}")
