"""Teacher agent: guides the robot's hand through its schedule and marks each demonstration.

For every lesson: take the robot's arm (the body lends it to one teacher at a time: a second
teacher waits its turn), mark ``begin``, move the robot's hand along the gesture path (or,
replaying a recording, send the recorded joint trajectory), wait until the body has finished the
motion, mark ``end``, wait until the lesson is perceived and give the arm back, then wait for the
robot's outcome before the next lesson (``wait_for``). The true
action goes only to the evaluation key. At the end of each episode the teacher waits for the
memory's episode report (the robot has shown what it learned) before the next one.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from cil.agents.teacher.schedule import Demo, Episode, build_schedule, dataset_labels, only_training_of
from cil.behaviours.lesson import Lesson, load_lesson
from cil.behaviours.lesson_source import given_lesson_problems, lesson_in_force
from cil.behaviours.dataset import DemoDataset
from cil.behaviours.gestures import draw_variation
from cil.runtime.agent import Agent
from cil.runtime.bus import RequestError
from cil.runtime.checks import Problem, ProblemsFound
from cil.messages import (ArmRequest, DemoMark, DemonstrationEvent, EpisodeMark, EpisodeReport, EvalLabel, HandPathCommand,
                          JointTrajectoryCommand, Keys, MotionStatus, RecognitionScore, ResumeRequest, TeachingProgress)
from cil.runtime.schemas import Empty
from cil.runtime.wire import NDArray
from cil.sim.nao_model import PERCEIVED_JOINTS
from cil.sim.recording import demo_rng, guidance_path, start_posture


_ARM_ASK_S = 2.0  # the body answers body/arm at once; longer: it is restarting
_ARM_POLL_S = 0.1  # how often a waiting teacher asks again (the body keeps its turn while it does)


class TeacherParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    per_action: int = Field(default=15, ge=1, description="demonstrations of each action")
    seed: int = Field(default=0, description="seed of the demonstrations' variation (as cil record-demos)")
    order_seed: int | None = Field(default=None, description="seed of split and order; default: seed")
    lesson: Path | None = Field(
        default=None, description="the lesson file, or table1; default: the one the system serves (its lesson "
        "agent), else Table I. A launched system names it once, in its config's [shared]")
    actions: list[str] | None = Field(default=None, description="subset of the lesson's actions; default all")
    protocol: Literal["folds", "train_all"] = "folds"
    folds: int = Field(default=5, ge=2)
    fold: int | None = Field(default=None, ge=0, description="play only this fold (0-based); default every fold")
    source: Literal["guide", "replay"] = Field(
        default="guide", description="guide: move the hand along gesture paths; replay: recorded joint trajectories")
    dataset: Path | None = Field(default=None, description="record-demos file, for source = 'replay'")
    rate_hz: float = Field(default=50.0, gt=0, description="the robot's perception rate")
    path_rate_hz: float = Field(default=100.0, gt=0, description="rate of the hand path sent to the body")
    pause_s: float = Field(default=0.0, ge=0, description="pause after each lesson")
    wait_for: Literal["score", "demonstration", "motion-end"] = Field(
        default="score", description="what ends a lesson: the memory's score, perception's event, the body's motion")
    wait_for_agents: list[str] = Field(default_factory=lambda: ["body", "responder", "perception", "memory"])
    startup_timeout_s: float = Field(default=60.0, gt=0)
    lesson_timeout_s: float = Field(default=15.0, gt=0, description="wait for each stage of a lesson; then retry it")
    lesson_retries: int = Field(default=3, ge=0, description="times a lesson is performed again before giving up")
    episode_timeout_s: float = Field(default=120.0, gt=0)
    arm_timeout_s: float = Field(default=120.0, gt=0, description="wait this long for the arm (another teacher "
                                 "guiding it) before the lesson counts as failed and is tried again")
    id_prefix: str = Field(default="", description="prefix of demonstration ids (a second teacher uses its own)")
    teach: list[str] | None = Field(
        default=None, description="concepts (names, e.g. anger) whose training demonstrations this teacher gives; "
        "default all. The held-out fold is demonstrated whole, so robots taught different concepts share one test")
    hold_before_test: bool = Field(
        default=False, description="after an episode's training set, say so on teacher/progress and wait for "
        "teacher/resume before the test phase (a fleet exchanges concepts meanwhile)")
    hold_timeout_s: float = Field(default=600.0, gt=0, description="wait this long for teacher/resume")
    announce_episodes: bool = Field(
        default=True, description="mark episode begin/end (the memory starts afresh at each); an attached "
        "second teacher sets false to teach into the memory as it is")

    @model_validator(mode="after")
    def _replay_needs_dataset(self) -> "TeacherParams":
        if self.source == "replay" and self.dataset is None:
            raise ValueError("source = 'replay' needs dataset = '<file written by cil record-demos>'")
        if self.fold is not None and self.fold >= self.folds:
            raise ValueError(f"fold must be < folds ({self.folds}), got {self.fold}")
        if self.hold_before_test and not self.announce_episodes:
            raise ValueError("hold_before_test needs announce_episodes = true (the hold is per episode)")
        return self


class TeacherAgent(Agent):
    Params = TeacherParams
    publishes = (Keys.EVAL_LABELS, Keys.HAND_PATH, Keys.JOINT_TRAJECTORY, Keys.DEMO_MARKS, Keys.EPISODES,
                 Keys.TEACHING_PROGRESS)
    serves = (Keys.TEACHER_RESUME,)
    calls = (Keys.ARM, Keys.LESSON)
    subscribes = (Keys.MOTION, Keys.SCORES, Keys.DEMONSTRATIONS, Keys.EPISODE_REPORTS)
    params: TeacherParams

    @classmethod
    def check(cls, params: TeacherParams) -> list[Problem]:
        """The lesson can be taught; the actions and concepts named are in it; a replayed
        recording is of the body's joints and of the lesson's actions (checked at setup instead
        when the lesson is the one the system serves)."""
        problems = given_lesson_problems(params.lesson)
        if problems or params.lesson is None:
            return problems
        return _lesson_use_problems(params, load_lesson(params.lesson), str(params.lesson))

    async def setup(self) -> None:
        p = self.params
        self.lesson = lesson = await lesson_in_force(self.bus, p.lesson, self.log)
        if p.lesson is None and (problems := _lesson_use_problems(p, lesson, "the system's")):
            raise ProblemsFound(f"agent {self.name!r}", problems)
        if p.source == "replay":
            self.dataset: DemoDataset | None = await self.offload(DemoDataset.load, p.dataset)
            labels = tuple((a, i) for i, a in enumerate(self.dataset.action))
        else:
            self.dataset = None
            labels = dataset_labels(tuple(p.actions) if p.actions else lesson.actions, p.per_action)
        self.episodes = build_schedule(labels, protocol=p.protocol, folds=p.folds, fold=p.fold,
                                       seed=p.seed if p.order_seed is None else p.order_seed, id_prefix=p.id_prefix)
        if p.teach is not None:
            self.episodes = only_training_of(self.episodes, {a for a in lesson.actions if lesson.concept_of(a) in p.teach})
        self._resumed: set[str] = set()
        self._waiters: dict[tuple[str, str], asyncio.Future] = {}
        self.bus.subscribe(Keys.MOTION, self._on_motion)
        self.bus.subscribe(Keys.SCORES, self._on_score)
        self.bus.subscribe(Keys.DEMONSTRATIONS, self._on_demonstration)
        self.bus.subscribe(Keys.EPISODE_REPORTS, self._on_report)
        self.bus.serve(Keys.TEACHER_RESUME, self._on_resume)

    # ---- outcomes the teacher waits for, keyed by (kind, id)
    def _resolve(self, kind: str, ident: str, value: object) -> None:
        future = self._waiters.pop((kind, ident), None)
        if future is not None and not future.done():
            future.set_result(value)

    async def _on_motion(self, msg: MotionStatus) -> None:
        self._resolve(f"motion-{msg.phase}", msg.command_id, msg)

    async def _on_score(self, msg: RecognitionScore) -> None:
        self._resolve("score", msg.demo_id, msg)

    async def _on_demonstration(self, msg: DemonstrationEvent) -> None:
        self._resolve("demonstration", msg.demo_id, msg)

    async def _on_report(self, msg: EpisodeReport) -> None:
        self._resolve("episode", msg.episode, msg)

    async def _on_resume(self, request: ResumeRequest) -> Empty:
        self._resumed.add(request.episode)
        self._resolve("resume", request.episode, request)
        return Empty()

    async def _hold(self, episode: Episode) -> None:
        """Say the training set is taught; wait until someone lets the test phase begin."""
        resumed = self._expect("resume", episode.name)
        taught = sum(lesson.learn for lesson in episode.lessons)
        self.bus.publish(Keys.TEACHING_PROGRESS, TeachingProgress(episode=episode.name, taught=taught))
        self.log.info("%s: %d training demonstrations taught; holding until teacher/resume", episode.name, taught)
        if episode.name not in self._resumed:
            try:
                await self._await(resumed, self.params.hold_timeout_s, f"teacher/resume for {episode.name}")
            except TimeoutError as exc:
                raise RuntimeError(str(exc)) from exc

    def _expect(self, kind: str, ident: str) -> asyncio.Future:
        future = asyncio.get_running_loop().create_future()
        self._waiters[(kind, ident)] = future
        return future

    async def _await(self, future: asyncio.Future, timeout: float, what: str) -> object:
        try:
            return await asyncio.wait_for(future, timeout)
        except TimeoutError as exc:
            raise TimeoutError(f"{what} did not come within {timeout} s") from exc

    # ---- the job
    async def run(self) -> None:
        await self._wait_for_agents()
        total = sum(len(e.lessons) for e in self.episodes)
        self.log.info("teaching %d demonstrations in %d episode(s)", total, len(self.episodes))
        for episode in self.episodes:
            await self._teach_episode(episode)
        self.log.info("schedule done")

    async def _wait_for_agents(self) -> None:
        needed = set(self.params.wait_for_agents)
        deadline = asyncio.get_running_loop().time() + self.params.startup_timeout_s
        while not needed <= set(await self.bus.live_agents(timeout=0.5)):
            if asyncio.get_running_loop().time() > deadline:
                missing = needed - set(await self.bus.live_agents(timeout=0.5))
                raise RuntimeError(f"agents {sorted(missing)} are not up after {self.params.startup_timeout_s} s")
            await asyncio.sleep(0.2)

    async def _teach_episode(self, episode: Episode) -> None:
        p = self.params
        report = self._expect("episode", episode.name) if p.announce_episodes and p.wait_for == "score" else None
        if p.announce_episodes:
            self.bus.publish(Keys.EPISODES, EpisodeMark(episode=episode.name, phase="begin",
                                                        demos=len(episode.lessons)))
        held = False
        for number, lesson in enumerate(episode.lessons, 1):
            if p.hold_before_test and not lesson.learn and not held:
                await self._hold(episode)
                held = True
            await self._teach(episode.name, lesson)
            if number % 20 == 0 or number == len(episode.lessons):
                self.log.info("%s: %d/%d demonstrations", episode.name, number, len(episode.lessons))
        if p.announce_episodes:
            self.bus.publish(Keys.EPISODES, EpisodeMark(episode=episode.name, phase="end",
                                                        demos=len(episode.lessons)))
        if report is not None:
            try:
                await self._await(report, p.episode_timeout_s, f"the memory's report of episode {episode.name}")
            except TimeoutError as exc:
                raise RuntimeError(str(exc)) from exc

    async def _teach(self, episode: str, lesson: Demo) -> None:
        """One lesson; when a stage times out (the body, perception or memory restarting), the
        same demonstration is performed again under the same id: consumers keep the first."""
        command = await self.offload(self._command_for, lesson)
        for attempt in range(self.params.lesson_retries + 1):
            try:
                return await self._attempt(episode, lesson, command)
            except TimeoutError as exc:
                if attempt == self.params.lesson_retries:
                    raise RuntimeError(f"{lesson.demo_id}: {exc} (after {attempt + 1} attempts)") from exc
                self.log.warning("%s: %s; performing it again", lesson.demo_id, exc)

    async def _attempt(self, episode: str, lesson: Demo, command: HandPathCommand | JointTrajectoryCommand) -> None:
        p = self.params
        async with self._arm(lesson.demo_id):
            began = self._expect("motion-begin", lesson.demo_id)
            ended = self._expect("motion-end", lesson.demo_id)
            outcome = ended if p.wait_for == "motion-end" else self._expect(p.wait_for, lesson.demo_id)
            # the arm is free once the lesson is perceived (its reaction seen): the score is the memory's
            seen = "demonstration" if p.wait_for == "score" else p.wait_for
            perceived = self._expect(seen, lesson.demo_id) if seen != p.wait_for else outcome
            self.bus.publish(Keys.EVAL_LABELS, EvalLabel(demo_id=lesson.demo_id, action=lesson.action,
                                                         split="train" if lesson.learn else "test"))
            topic = Keys.HAND_PATH if isinstance(command, HandPathCommand) else Keys.JOINT_TRAJECTORY
            self.bus.publish(topic, command)
            # The teacher holds the arm: its marks carry the body's own clock, so a segmenter can
            # cut the joint stream exactly, whatever order the messages arrive in.
            for future, phase in ((began, "begin"), (ended, "end")):
                status: MotionStatus = await self._await(future, p.lesson_timeout_s,
                                                         f"the body's motion {phase} for {lesson.demo_id}")
                self.bus.publish(Keys.DEMO_MARKS, DemoMark(demo_id=lesson.demo_id, phase=phase, stamp=status.stamp,
                                                           episode=episode, learn=lesson.learn))
            await self._await(perceived, p.lesson_timeout_s, f"the {seen} of {lesson.demo_id}")
        await self._await(outcome, p.lesson_timeout_s, f"the {p.wait_for} of {lesson.demo_id}")
        if p.pause_s:
            await asyncio.sleep(p.pause_s)

    @contextlib.asynccontextmanager
    async def _arm(self, lesson: str) -> AsyncIterator[None]:
        """Hold the robot's arm for one lesson: the body lends it to one teacher at a time, so two
        teachers' lessons never mix (the reaction to one seen in the other's window)."""
        await self._take_arm(lesson)
        try:
            yield
        finally:
            if not asyncio.current_task().cancelling():  # stopping: the body frees it when this agent goes
                with contextlib.suppress(RequestError):  # the body is gone: so is what it lent
                    await self.bus.request(Keys.ARM, ArmRequest(holder=self.name, take=False), timeout=_ARM_ASK_S)

    async def _take_arm(self, lesson: str) -> None:
        """Ask the body for the arm until it lends it: after another teacher's lesson, in turn
        (``arm_timeout_s``), or once a body that does not answer is back (``lesson_timeout_s``,
        as for a motion that does not come)."""
        p = self.params
        loop = asyncio.get_running_loop()
        started = loop.time()
        said = ""
        while True:
            try:
                reply = await self.bus.request(Keys.ARM, ArmRequest(holder=self.name, take=True), timeout=_ARM_ASK_S)
            except RequestError as exc:
                why, patience = "the body does not answer", p.lesson_timeout_s
                detail = f": {exc}"
            else:
                detail = ""
                if reply.granted:
                    return
                why = f"{reply.holder} guides it" if reply.holder else "another teacher's turn"
                patience = p.arm_timeout_s
            if why != said:  # once per wait and reason: a second teacher waits at every lesson
                self.log.info("%s: waiting for the arm: %s", lesson, why)
                said = why
            if loop.time() - started > patience:
                raise TimeoutError(f"the arm did not come within {patience} s ({why}{detail})")
            await asyncio.sleep(_ARM_POLL_S)

    def _command_for(self, lesson: Demo) -> HandPathCommand | JointTrajectoryCommand:
        p = self.params
        if self.dataset is not None:
            return JointTrajectoryCommand(command_id=lesson.demo_id, rate_hz=self.dataset.rate_hz,
                                          names=self.dataset.joints, by="teacher", sender=self.name,
                                          positions=NDArray.from_numpy(self.dataset.sequences[lesson.index]))
        gesture, ranges = self.lesson.gesture_of(lesson.action), self.lesson.variation
        variation = draw_variation(gesture, demo_rng(p.seed, lesson.action, lesson.repetition), ranges)
        points = guidance_path(gesture, variation, p.rate_hz, 1.0 / p.path_rate_hz, ranges)
        return HandPathCommand(command_id=lesson.demo_id, rate_hz=p.path_rate_hz,
                               points=NDArray.from_numpy(np.asarray(points, dtype=np.float64)),
                               start_pose=start_posture(variation))


def _lesson_use_problems(params: TeacherParams, lesson: Lesson, name: str) -> list[Problem]:
    """The actions and concepts the teacher is to teach are the lesson's; so are a replayed recording's."""
    problems = []
    unknown = [a for a in params.actions or () if a not in lesson.actions]
    if unknown:
        problems.append(Problem("actions", f"actions {unknown} are not in the lesson {name}",
                                f"name actions of the lesson: {list(lesson.actions)}"))
    unknown = sorted(set(params.teach or ()) - {e.name for e in lesson.concept})
    if unknown:
        problems.append(Problem("teach", f"concepts {unknown} are not in the lesson {name}",
                                f"name concepts of the lesson: {[e.name for e in lesson.concept]}"))
    if params.source == "replay":
        problems += _recording_problems(params.dataset, lesson, name)
    return problems


def _recording_problems(path: Path, lesson: Lesson, lesson_name: str) -> list[Problem]:
    """A recording to replay must be readable, of the joints the body takes, and of the lesson's actions."""
    record = "record one with `cil record-demos --out FILE` (sim/recording.py)"
    try:
        dataset = DemoDataset.load(path)
    except ValueError as exc:
        return [Problem("dataset", str(exc), record)]
    problems = []
    if dataset.joints != PERCEIVED_JOINTS:
        problems.append(Problem("dataset", f"{path}: the recording's joints are {list(dataset.joints)}; the body "
                                f"takes {list(PERCEIVED_JOINTS)}", f"{record}, with the body's joints"))
    unknown = sorted(set(dataset.action) - set(lesson.actions))
    if unknown:
        problems.append(Problem("dataset", f"{path}: actions {unknown} are not in the lesson {lesson_name}",
                                "replay a recording of the lesson's actions, or name a lesson that has them"))
    return problems
