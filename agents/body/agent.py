"""Body agent: owns the physics world and turns motor commands into measured joint states.

Commands (the teacher's hand guidance, joint trajectories to perform, a caress on the head)
are executed one at a time, in arrival order, on the agent's worker thread (pybullet is not
touched from the event loop). Every sample the body takes is published as a ``JointState``
stamped with the body's own clock (its start time + sample count / rate), and each motion is bracketed by
``MotionStatus`` begin/end carrying the stamps of its first and last sample.

``time_scale`` paces the publication against the wall clock: 0 runs in lockstep (as fast as
the physics goes; the recorded sequences are the same at any pace), 1 is real time. Between
motions the clock runs with the wall clock, as a real robot's does: a third agent that stamps
what it shows by the body's time (the last stamp it saw plus the time since) then stamps it
between the motion it answers and the next one.

The body owns the arm and lends it to one teacher at a time (``body/arm``, ``agents/body/arm.py``):
a teacher takes it before guiding a lesson and gives it back after; another waits its turn.
"""

from __future__ import annotations

import asyncio
import os
import time
from pathlib import Path
from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from cil.agents.body.arm import Arm
from cil.runtime.agent import Agent
from cil.messages import (ArmReply, ArmRequest, CameraFrame, CameraRequest, HandPathCommand, JointState,
                          JointTrajectoryCommand, Keys, MotionStatus, TactileEvent, TouchRequest)
from cil.runtime.wire import Image
from cil.sim.nao import NaoSim, SimConfig
from cil.sim.nao_model import PERCEIVED_JOINTS
from cil.sim.recording import commanded_samples, guided_samples, resample_path, steps_per_sample

if TYPE_CHECKING:  # Rerun is imported by setup, in a run that logs
    from cil.agents.body.viz import BodyView


class BodyParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    rate_hz: float = Field(default=50.0, gt=0, le=1000, description="joint-state (perception) rate")
    time_step_s: float = Field(default=SimConfig.time_step_s, gt=0, le=0.05, description="physics step")
    time_scale: float = Field(default=0.0, ge=0, description="0: lockstep, as fast as possible; 1: real time")
    camera_rate_hz: float = Field(default=0.0, ge=0, description="head-camera frames per simulated second (0: off)")
    camera_width: int = Field(default=160, gt=0, le=640)
    camera_height: int = Field(default=120, gt=0, le=480)
    max_points: int = Field(default=20_000, gt=1, description="longest accepted command, in samples")
    batch: int = Field(default=10, ge=1, description="samples computed per worker call (lockstep speed)")
    max_backlog: int = Field(default=500, ge=1, description="messages queued for a slow subscriber before the "
                             "body waits for it (lockstep runs ahead of the wall clock otherwise)")
    rerun_every: int = Field(default=2, ge=1, description="log every n-th joint state to Rerun")


Command = HandPathCommand | JointTrajectoryCommand | TouchRequest
#: one joint-state sample as the worker thread computes it: angles, hand position, camera frame or None
Sample = tuple[np.ndarray, np.ndarray, np.ndarray | None]


def resumed_clock(clock_file: Path, now: float) -> float:
    """Where a restarted body's clock resumes: the saved stamp, plus the wall time since it was
    saved (an idle body's clock runs with the wall clock); 0 without a file."""
    if not clock_file.exists():
        return 0.0
    stamp, _, saved_at = clock_file.read_text().partition(" ")
    return float(stamp) + max(0.0, now - float(saved_at)) if saved_at else float(stamp)


class BodyAgent(Agent):
    Params = BodyParams
    publishes = (Keys.JOINT_STATES, Keys.MOTION, Keys.TACTILE, Keys.BODY_CAMERA)
    subscribes = (Keys.HAND_PATH, Keys.JOINT_TRAJECTORY, Keys.TOUCH)
    serves = (Keys.CAMERA_SNAPSHOT, Keys.ARM)
    params: BodyParams

    async def setup(self) -> None:
        p = self.params
        self.sim: NaoSim = await self.offload(NaoSim, SimConfig(time_step_s=p.time_step_s))
        self.steps = steps_per_sample(p.rate_hz, p.time_step_s)
        self.seq = 0
        self.view: BodyView | None = None
        if self.rerun is not None:
            from cil.agents.body.viz import BodyView

            self.view = BodyView(self.rerun, PERCEIVED_JOINTS)
        #: The body's clock: samples counted from an origin that only moves forward. In lockstep
        #: the clock runs ahead of the wall clock, so a restarted body resumes after every stamp
        #: its predecessor published (segmenters cut the joint stream by stamp, and the third agent
        #: stamps its reactions with the clock as last seen plus the wall time since).
        self.clock_file = Path(self.context.run_dir) / f"{self.name}.clock"
        self.clock_origin = max(time.time(), resumed_clock(self.clock_file, time.time()) + 1.0)
        self.idle_since: float | None = time.monotonic()  # None while a motion or caress runs
        self.commands: asyncio.Queue[Command] = asyncio.Queue()
        self.bus.subscribe(Keys.HAND_PATH, self._enqueue)
        self.bus.subscribe(Keys.JOINT_TRAJECTORY, self._enqueue)
        self.bus.subscribe(Keys.TOUCH, self._enqueue)
        self.bus.serve(Keys.CAMERA_SNAPSHOT, self._snapshot)
        self.arm = Arm()  # who guides it
        self.bus.serve(Keys.ARM, self._lend_arm)
        self.bus.watch_agents(self._on_presence)

    async def teardown(self) -> None:
        await self.offload(self.sim.close)

    async def _enqueue(self, command: Command) -> None:
        if isinstance(command, (HandPathCommand, JointTrajectoryCommand)):
            data = command.points if isinstance(command, HandPathCommand) else command.positions
            if len(data.shape) != 2 or data.shape[0] < 1 or data.shape[0] > self.params.max_points * self.steps:
                raise ValueError(f"command {command.command_id}: shape {list(data.shape)} outside "
                                 f"1..{self.params.max_points * self.steps} rows")
        await self.commands.put(command)

    async def _lend_arm(self, request: ArmRequest) -> ArmReply:
        if request.take:
            turn = self.arm.take(request.holder, time.monotonic())
        else:
            turn = self.arm.give_back(request.holder)
        return ArmReply(granted=turn.granted, holder=turn.holder, waiting=turn.waiting)

    async def _on_presence(self, name: str, alive: bool) -> None:
        if not alive:
            self.arm.gone(name)  # a teacher stopped or killed holding the arm does not keep it

    async def _snapshot(self, request: CameraRequest) -> CameraFrame:
        image = await self.offload(self.sim.camera_image, request.width, request.height)
        return CameraFrame(stamp=self.stamp, source="body/head_camera", image=Image.from_bgr(image[:, :, ::-1]))

    @property
    def stamp(self) -> float:
        idle = 0.0 if self.idle_since is None else time.monotonic() - self.idle_since
        return self.clock_origin + self.seq / self.params.rate_hz + idle

    def _wake(self) -> None:
        """A motion starts: the time spent idle joins the clock, which then counts samples."""
        if self.idle_since is not None:
            self.clock_origin += time.monotonic() - self.idle_since
            self.idle_since = None

    def _rest(self) -> None:
        self.idle_since = time.monotonic()

    async def run(self) -> None:
        while True:
            command = await self.commands.get()
            if isinstance(command, TouchRequest):
                await self._caress(command)
            else:
                await self._perform(command)

    def _refuse(self, command: HandPathCommand | JointTrajectoryCommand, exc: ValueError) -> None:
        topic = Keys.HAND_PATH if isinstance(command, HandPathCommand) else Keys.JOINT_TRAJECTORY
        self.bus.report_error(topic.key(self.bus.namespace), f"command {command.command_id}: {exc}")

    # ---- motions
    def _start(self, command: HandPathCommand | JointTrajectoryCommand) -> Iterator[np.ndarray]:
        """On the worker thread: reset to the command's start and return its sample iterator."""
        if isinstance(command, HandPathCommand):
            targets = resample_path(command.points.to_numpy(), command.rate_hz, self.params.time_step_s)
            return guided_samples(self.sim, targets, command.start_pose, self.steps)
        names = tuple(command.names)
        if names != PERCEIVED_JOINTS:
            raise ValueError(f"joint trajectory names {list(names)}; the body takes {list(PERCEIVED_JOINTS)}")
        q = command.positions.to_numpy().astype(np.float64)
        if command.rate_hz != self.params.rate_hz:
            q = resample_path(q, command.rate_hz, 1.0 / self.params.rate_hz)
        return commanded_samples(self.sim, q, self.steps)

    def _camera(self, seq: int) -> np.ndarray | None:
        """On the worker thread: the head camera's frame when sample ``seq`` is due one (RGB)."""
        p = self.params
        if p.camera_rate_hz and seq % max(1, round(p.rate_hz / p.camera_rate_hz)) == 0:
            return self.sim.camera_image(p.camera_width, p.camera_height)
        return None

    def _take(self, samples: Iterator[np.ndarray], n: int, seq: int, origin: float) -> list[Sample]:
        """On the worker thread: up to ``n`` samples from ``seq`` on, each with its camera frame;
        the clock they reach is saved before any is published (``origin``: the clock's, in motion)."""
        out = []
        for angles in samples:
            out.append((angles, self.sim.hand_position(), self._camera(seq + len(out))))
            if len(out) == n:
                break
        if out:
            self._save_clock(origin + (seq + len(out)) / self.params.rate_hz)
        return out

    async def _perform(self, command: HandPathCommand | JointTrajectoryCommand) -> None:
        guided = isinstance(command, HandPathCommand)
        kind, by = ("guided", "teacher") if guided else ("commanded", command.by)
        try:
            samples = await self.offload(self._start, command)
        except ValueError as exc:
            self._refuse(command, exc)
            return
        self._wake()
        first = self.stamp
        wall0 = time.monotonic()
        frames = 0
        self.bus.publish(Keys.MOTION, MotionStatus(command_id=command.command_id, phase="begin", stamp=first,
                                                   kind=kind, by=by))
        while batch := await self.offload(self._take, samples, self.params.batch, self.seq, self.clock_origin):
            for angles, hand, image in batch:
                last = self.stamp
                self._publish_state(angles, hand, image)
                frames += 1
                await self._pace(wall0, last - first)
            await self.bus.drained(self.params.max_backlog)
        self.bus.publish(Keys.MOTION, MotionStatus(command_id=command.command_id, phase="end", stamp=last,
                                                   kind=kind, by=by, frames=frames))
        self._rest()
        await self.offload(self._save_clock, self.stamp)

    def _save_clock(self, stamp: float) -> None:
        """On the worker thread: a stamp no published one exceeds, and the wall time now, for a
        restarted body to resume after (``resumed_clock``)."""
        tmp = self.clock_file.with_name(self.clock_file.name + ".tmp")
        tmp.write_text(f"{stamp!r} {time.time()!r}")
        os.replace(tmp, self.clock_file)

    def _publish_state(self, angles: np.ndarray, hand: np.ndarray, image: np.ndarray | None) -> None:
        self.bus.publish(Keys.JOINT_STATES, JointState(
            stamp=self.stamp, seq=self.seq, names=PERCEIVED_JOINTS, positions=tuple(float(a) for a in angles),
            hand=(float(hand[0]), float(hand[1]), float(hand[2]))))
        p = self.params
        if self.view is not None and self.seq % p.rerun_every == 0:
            self.observe(self.view.log_joint_state, self.stamp, angles, hand)
        if image is not None:
            bgr = image[:, :, ::-1]
            self.bus.publish(Keys.BODY_CAMERA, CameraFrame(stamp=self.stamp, source="body/head_camera",
                                                           image=Image.from_bgr(bgr)))
            if self.view is not None:
                self.observe(self.view.log_camera, self.stamp, bgr)
        self.seq += 1

    async def _pace(self, wall0: float, sim_elapsed: float) -> None:
        if self.params.time_scale > 0:
            delay = wall0 + sim_elapsed / self.params.time_scale - time.monotonic()
            if delay > 0:
                await asyncio.sleep(delay)

    # ---- the head's tactile sensor
    def _caress_samples(self, request: TouchRequest, seq: int) -> list[tuple[Sample, bool]]:
        """Step the world through a caress; the arm holds still. Samples with contact state."""
        sim = self.sim
        strokes = max(1, round(request.duration_s / sim.config.caress_stroke_s))
        sim.touch_head(strokes)
        out = []
        for k in range(max(1, round(request.duration_s * self.params.rate_hz))):
            sim.step(self.steps)
            out.append(((sim.perceived_angles(), sim.hand_position(), self._camera(seq + k)), sim.tactile_pressed))
        return out

    async def _caress(self, request: TouchRequest) -> None:
        pressed = False
        # the caress begins now: computing it takes wall time (more, the busier the machine) that
        # must not join its stamps, as a motion's samples are stamped by count from its start
        self._wake()
        samples = await self.offload(self._caress_samples, request, self.seq)
        await self.offload(self._save_clock, self.stamp + len(samples) / self.params.rate_hz)
        for sample, touching in samples:
            if touching != pressed:
                pressed = touching
                self.bus.publish(Keys.TACTILE, TactileEvent(stamp=self.stamp, pressed=pressed))
            self._publish_state(*sample)
        if pressed:
            self.bus.publish(Keys.TACTILE, TactileEvent(stamp=self.stamp, pressed=False))
        self._rest()
        await self.offload(self._save_clock, self.stamp)
