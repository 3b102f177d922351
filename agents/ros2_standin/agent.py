"""The stand-in NAO as a launched agent: the robot of ``config/nao-ros2.toml``, started with the system.

The launcher runs agents only, so the stand-in (``sim.ros2_standin.StandInNao``: the pybullet NAO
behind zenoh-ros2-sdk) is wrapped in one rather than taught to run other processes: it is then
supervised, restarted and stopped like every part of the run, and shows in ``cil status``. It says
nothing on the cil bus (no topic of its own); its ROS 2 face goes through the sdk's own session to
the launcher's router, where the ROS 2 body meets it as it would meet naoqi_driver2 on the robot's
network. The sdk is a test extra and a process-wide singleton (one session, one message registry),
so run this agent in a process of its own (``processes = "separate"``).

With ``person`` set, a scripted person (``sim.ros2_person``) teaches the stand-in a fold once it
is up: the teacher's hand paths through its hand, the lesson's faces before its camera, love as a
caress; the ground truth of each demonstration goes to the evaluation key (``eval/labels``) as the
teacher agent puts it there, which the learning side never reads. The person is the operator too:
it says on ``teacher/session`` that it teaches the fold's training set by hand (``learn``), then
asks about the held-out one (``test``), then lets go of the arm (``done``), as the operator of a
real NAO says it (``cil pub cil/teacher/session '{"episode": "fold1", "phase": "learn"}'``).
Those are the only things this agent says on the cil bus. Then the person watches the robot
perform what it learned and reacts to each of its motions as the third agent would. The same
person answers ``cil enrol``'s prompts (``perception/enrol/prompt``), holding each face asked for
before the camera; with ``person.teach = false`` that is all it does, which is how
``config/nao-ros2-enrol.toml`` enrols it.
"""

from __future__ import annotations

import asyncio
import importlib.util
import os
import threading
from pathlib import Path
from typing import TYPE_CHECKING

from pydantic import BaseModel, ConfigDict, Field, model_validator

from cil.behaviours.lesson_source import given_lesson_problems, lesson_in_force
from cil.messages import EnrolPrompt, EvalLabel, Keys, TeachingSession
from cil.runtime.agent import Agent
from cil.runtime.checks import Problem
from cil.runtime.config import ZenohSettings

if TYPE_CHECKING:  # imported by setup (zenoh-ros2-sdk is the test extra)
    from cil.sim.ros2_person import ScriptedPerson
    from cil.sim.ros2_standin import StandInNao

#: the one thread pybullet and the sdk's endpoints are made, stepped and closed on
_ROBOT_LANE = "robot"
#: what the sdk's session is told unless the environment says otherwise (it reads overrides only
#: from there): no multicast scouting, as every session of a run
_SDK_OVERRIDE = "scouting/multicast/enabled=false"
_LOOPBACK = "tcp/127.0.0.1:"
#: the thread the scripted person waits on (the robot's thread keeps the physics going meanwhile)
_PERSON_LANE = "person"


class PersonParams(BaseModel):
    """Which fold the scripted person teaches, and at what pace (``sim.ros2_person.ScriptedPerson``)."""

    model_config = ConfigDict(extra="forbid")

    per_action: int = Field(default=15, ge=1, description="demonstrations of each action")
    actions: list[str] | None = Field(default=None, min_length=1,
                                      description="subset of the lesson's actions; default all")
    folds: int = Field(default=5, ge=2, description="folds of the paper's protocol")
    fold: int = Field(default=0, ge=0, description="the fold taught (0-based): its training set, then its test set")
    seed: int = Field(default=0, description="seed of the demonstrations' variation, split and order (as the teacher's)")
    face_seed: int = Field(default=0, description="seed of the faces shown")
    face_s: float = Field(default=1.0, gt=0, le=10, description="how long a face stays before the camera (robot s)")
    pause_s: float = Field(default=1.0, ge=0, le=60, description="wait after each reaction (robot s)")
    start_after_s: float = Field(default=2.0, ge=0, le=600,
                                 description="wait before the first demonstration (robot s), once the agents "
                                 "it teaches are up")
    wait_for_agents: list[str] = Field(default_factory=list, description="agents that must be up before it "
                                       "teaches (the body, the hand-teaching agent, perception, the memory)")
    startup_timeout_s: float = Field(default=120.0, gt=0, description="wait this long for them")
    teach: bool = Field(default=True, description="teach the fold; false: only show the faces cil enrol asks for")
    enrol_seed: int = Field(default=1, description="seed of the faces shown when cil enrol asks (not face_seed's: "
                            "the faces enrolled are not the faces later read)")
    view_s: float = Field(default=0.1, gt=0, le=10, description="while holding a face cil enrol asks for, a new view "
                          "of it every view_s (robot s): a person moves a little")

    @model_validator(mode="after")
    def _fold_in_range(self) -> PersonParams:
        if self.fold >= self.folds:
            raise ValueError(f"fold {self.fold} is not among the {self.folds} folds (0-based)")
        return self


class StandInParams(BaseModel):
    """How fast the stand-in runs and what its camera gives."""

    model_config = ConfigDict(extra="forbid")

    rate_hz: float = Field(default=50.0, gt=0, le=500, description="/joint_states per simulated second")
    speedup: float = Field(default=1.0, gt=0, le=20, description="simulated seconds per wall second")
    camera_rate_hz: float = Field(default=10.0, ge=0, le=60,
                                  description="/camera/front/image_raw frames per simulated second (0: no camera)")
    camera_width: int = Field(default=320, ge=16, le=1280, description="camera frame width, px")
    camera_height: int = Field(default=240, ge=16, le=960, description="camera frame height, px")
    node_name: str = Field(default="naoqi_driver", pattern="^[A-Za-z_][A-Za-z0-9_]*$",
                           description="its nodes' name (as naoqi_driver2's), suffixed per endpoint")
    person: PersonParams | None = Field(default=None, description="a scripted person teaching it a fold; "
                                        "none: nobody (a person of flesh, or a test, guides it)")
    lesson: Path | None = Field(
        default=None, description="the person's lesson file, or table1; default: the one the system serves (its "
        "lesson agent), else Table I. A launched system names it once, in its config's [shared]")


def router_port(zenoh: ZenohSettings) -> int:
    """The port of the first loopback TCP router the agent connects to: the sdk takes a port and
    joins it on 127.0.0.1 (the stand-in is a local robot; a real one is reached by its own router)."""
    for endpoint in zenoh.connect:
        if endpoint.startswith(_LOOPBACK) and endpoint.removeprefix(_LOOPBACK).isdigit():
            return int(endpoint.removeprefix(_LOOPBACK))
    raise ValueError(f"the stand-in NAO joins a router on {_LOOPBACK}PORT, and none of {zenoh.connect} is one")


class StandInAgent(Agent):
    Params = StandInParams
    publishes = (Keys.EVAL_LABELS, Keys.TEACHING_SESSION)
    subscribes = (Keys.ENROL_PROMPT,)
    calls = (Keys.LESSON,)
    lanes = (_ROBOT_LANE, _PERSON_LANE)
    imports = ("zenoh_ros2_sdk", "cil.sim.ros2_standin", "cil.sim.nao")
    params: StandInParams

    @classmethod
    def check(cls, params: StandInParams) -> list[Problem]:
        """zenoh-ros2-sdk gives the stand-in its ROS 2 face, and it is the test extra."""
        if importlib.util.find_spec("zenoh_ros2_sdk") is None:
            return [Problem("node_name", "the stand-in NAO needs zenoh-ros2-sdk, which is not installed",
                            "pip install 'conceptual-imitation[test]'")]
        return given_lesson_problems(params.lesson) if params.person is not None else []

    async def setup(self) -> None:
        self._holding: asyncio.Task | None = None  # the scripted person holding a face cil enrol asked for
        port = router_port(self.context.zenoh)
        os.environ.setdefault("ZENOH_CONFIG_OVERRIDE", _SDK_OVERRIDE)
        self.stop = threading.Event()
        self.nao: StandInNao = await self.offload(self._open, port, Path(self.context.run_dir) / "ros2_msgs",
                                                  lane=_ROBOT_LANE)
        if self.params.person is not None:
            await self._answer_prompts(self.params.person)

    def _open(self, port: int, messages: Path) -> StandInNao:
        """On the robot's thread: the sdk's registry from local .msg files, then the stand-in."""
        from zenoh_ros2_sdk import message_registry

        from cil.sim.ros2_standin import StandInNao, sdk_messages

        message_registry.get_registry(str(sdk_messages(messages)))
        p = self.params
        return StandInNao(port, rate_hz=p.rate_hz, speedup=p.speedup, camera_rate_hz=p.camera_rate_hz,
                          camera_size=(p.camera_width, p.camera_height), node_name=p.node_name)

    async def run(self) -> None:
        robot = asyncio.ensure_future(self.offload(self.nao.run, self.stop, lane=_ROBOT_LANE))
        try:
            if self.params.person is not None and self.params.person.teach:
                await self._teach(self.params.person)
            await robot
        finally:
            self.stop.set()  # a cancelled wait leaves the threads running: this ends them
            robot.cancel()

    async def _teach(self, p: PersonParams) -> None:
        """The scripted person teaches its fold by hand: the training set in a ``learn`` session,
        the held-out one in a ``test`` session, then ``done``; each demonstration's ground truth
        on the evaluation key."""
        from cil.sim.ros2_person import ScriptedPerson, fold_demonstrations, fold_episode

        lesson = await lesson_in_force(self.bus, self.params.lesson, self.log)
        person = ScriptedPerson(self.nao, lesson, seed=p.seed, face_seed=p.face_seed, face_s=p.face_s,
                                pause_s=p.pause_s, rate_hz=self.params.rate_hz, stop=self.stop)
        demos = fold_demonstrations(lesson, p.per_action, p.folds, p.fold, p.seed, p.actions)
        person.prepare_to_watch()  # ready by the time the robot shows what it learned
        await self._wait_for(p.wait_for_agents, p.startup_timeout_s)
        await self.offload(person.wait_robot_time, p.start_after_s, lane=_PERSON_LANE)
        episode = fold_episode(p.fold)
        self.log.info("the person teaches fold %d by hand: %d demonstrations", p.fold, len(demos))
        for phase, split in (("learn", "train"), ("test", "test")):
            self._say_session(episode, phase)
            played = person.play(d for d in demos if d.split == split)
            while (shown := await self.offload(next, played, None, lane=_PERSON_LANE)) is not None:
                self.bus.publish(Keys.EVAL_LABELS, EvalLabel(demo_id=shown.demo_id, action=shown.action,
                                                             split=shown.split))
        self._say_session(episode, "done")
        self.log.info("the person taught fold %d and let go of the arm", p.fold)
        await self._watch(person)

    def _say_session(self, episode: str, phase: str) -> None:
        """The operator's word, stamped on the robot's clock: the robot's senses reach the agents
        later than the bus does, and the word holds from now on what they sense."""
        self.bus.publish(Keys.TEACHING_SESSION, TeachingSession(episode=episode, phase=phase, stamp=self.nao.time_s))

    async def _wait_for(self, names: list[str], timeout_s: float) -> None:
        """Until every agent of ``names`` is up: a person waits for the robot to listen."""
        deadline = asyncio.get_running_loop().time() + timeout_s
        while missing := set(names) - set(await self.bus.live_agents(timeout=0.5)):
            if asyncio.get_running_loop().time() > deadline:
                raise RuntimeError(f"agents {sorted(missing)} are not up after {timeout_s} s")
            await asyncio.sleep(0.2)

    async def _watch(self, person: ScriptedPerson) -> None:
        """Taught, the person reacts to the robot's own motions (its regenerations) until the run
        stops: the reaction is the result of each, for perception to take as the third agent's."""
        self.log.info("the person watches the robot's own motions")
        watched = person.watch()
        while (seen := await self.offload(next, watched, None, lane=_PERSON_LANE)) is not None:
            self.log.info("the robot's motion (%d frames) looked like %s (%.2f): the person reacted %s",
                          seen.frames, seen.action, seen.confidence, seen.effect)

    async def _answer_prompts(self, p: PersonParams) -> None:
        """The scripted person shows each face ``cil enrol`` asks for (``Keys.ENROL_PROMPT``) for as long
        as it asks, until the next prompt: what a person enrolled before the robot does."""
        from cil.sim.ros2_person import ScriptedPerson

        lesson = await lesson_in_force(self.bus, self.params.lesson, self.log)
        self.enrolled_person = ScriptedPerson(self.nao, lesson, face_seed=p.enrol_seed, stop=self.stop)
        self._prompts: list[EnrolPrompt] = []  # every prompt so far; the last is the one to answer
        self.bus.subscribe(Keys.ENROL_PROMPT, self._on_prompt)

    async def _on_prompt(self, prompt: EnrolPrompt) -> None:
        self._prompts.append(prompt)  # a hold under way sees it and ends
        if self._holding is None or self._holding.done():
            self._holding = asyncio.get_running_loop().create_task(self._hold_prompted())
            self._holding.add_done_callback(self._held)

    async def _hold_prompted(self) -> None:
        """Hold the latest prompt's face; when a newer prompt ended the hold, that one's next."""
        p = self.params.person
        assert p is not None
        while True:
            asked = len(self._prompts)
            prompt = self._prompts[-1]
            self.log.info("the person shows %s (%d/%d) for %.1f s", prompt.expression, prompt.index, prompt.count,
                          prompt.hold_s)
            # the tool's seconds are the wall's: the robot's clock runs speedup times faster
            views = await self.offload(self.enrolled_person.hold, prompt.expression,
                                       prompt.hold_s * self.params.speedup, p.view_s,
                                       lambda n=asked: len(self._prompts) != n, lane=_PERSON_LANE)
            self.log.info("the person showed %s (%d/%d) in %d views", prompt.expression, prompt.index, prompt.count,
                          views)
            if len(self._prompts) == asked:
                return

    def _held(self, task: asyncio.Task) -> None:
        """A hold that failed is logged: no handler awaits the task (a stopped robot ends it quietly)."""
        if task.cancelled():
            return
        if (exc := task.exception()) is not None and not isinstance(exc, InterruptedError):
            self.log.error("the person could not show the face asked for: %s", exc)

    async def teardown(self) -> None:
        if self._holding is not None:
            self._holding.cancel()
        self.stop.set()
        await self.offload(self.nao.close, lane=_ROBOT_LANE)
