"""Small agents that exercise the runtime in tests (not part of the product)."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from cil.runtime.agent import Agent
from cil.messages import JointTrajectoryCommand, Keys
from cil.runtime.bus import await_subscribers
from cil.runtime.wire import NDArray
from cil.sim.nao_model import PERCEIVED_JOINTS
from cil.runtime.schemas import Delivery, Message, Service, Topic


class Ping(Message):
    n: int
    text: str = ""


PING = Topic("test/ping", Ping, Delivery.LOSSLESS, 10_000, "test input")
PONG = Topic("test/pong/{agent}", Ping, Delivery.LOSSLESS, 10_000, "test output")
ECHO = Service("test/echo/{agent}", Ping, Ping, "test request/reply")


class EchoParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    offset: int = Field(default=1, description="added to n in every answer")


class EchoAgent(Agent):
    """Answers every ping on its pong key and every echo request, adding ``offset``."""

    Params = EchoParams
    publishes = (PONG,)
    subscribes = (PING,)
    serves = (ECHO,)

    async def setup(self) -> None:
        self.bus.subscribe(PING, self.on_ping)
        self.bus.serve(ECHO, self.on_echo, agent=self.name)

    async def on_ping(self, ping: Ping) -> None:
        self.bus.publish(PONG, Ping(n=ping.n + self.params.offset, text=ping.text), agent=self.name)

    async def on_echo(self, request: Ping) -> Ping:
        if request.text == "fail":
            raise ValueError("asked to fail")
        return Ping(n=request.n + self.params.offset, text=self.name)


class Sender(Agent):
    """Pings and asks echo agents: what a test drives them with."""

    publishes = (PING,)
    calls = (ECHO,)


class CrashParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    crashes: int = Field(default=1, description="crash on this many starts, then serve")
    after_s: float = 0.3


class CrashingAgent(EchoAgent):
    """Counts its starts in a file in the run folder and crashes on the first ``crashes`` ones."""

    Params = CrashParams  # type: ignore[assignment]

    async def setup(self) -> None:
        self.bus.serve(ECHO, self.on_echo, agent=self.name)

    async def on_echo(self, request: Ping) -> Ping:
        return Ping(n=request.n, text=f"{self.name}:{self.starts}")

    async def run(self) -> None:
        marker = Path(self.context.run_dir) / f"{self.name}.starts"
        self.starts = int(marker.read_text()) + 1 if marker.exists() else 1
        marker.write_text(str(self.starts))
        if self.starts <= self.params.crashes:
            await asyncio.sleep(self.params.after_s)
            raise RuntimeError(f"deliberate crash {self.starts}")
        await super().run()


class FinishParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    after_s: float = 0.5


class FinishingAgent(Agent):
    """Does its 'job' (waits) and returns: the run ends when it is marked ends_run."""

    Params = FinishParams

    async def run(self) -> None:
        await asyncio.sleep(self.params.after_s)


class Observer(Agent):
    """What a test watches a secured system with (an attach identity): the body's clock, the
    scores and labels, and the memory's answers."""

    subscribes = (Keys.JOINT_STATES, Keys.SCORES, Keys.EVAL_LABELS)
    calls = (Keys.SNAPSHOT, Keys.RECOGNIZE, Keys.MEMORY_LEARN)


class FailingSetupAgent(Agent):
    """Fails in its setup before it made what its teardown releases, as any agent's setup may."""

    async def setup(self) -> None:
        raise OSError("no camera on this robot")

    async def teardown(self) -> None:
        self.camera.close()  # what setup would have opened


class CommanderParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    pose: tuple[float, float, float, float] = Field(default=(0.5, -0.3, 1.0, 0.8),
                                                    description="the right arm's target, held for every row")
    rows: int = Field(default=100, ge=1, description="rows of each trajectory")
    count: int = Field(default=1, ge=1, description="trajectories commanded one after the other (queued)")
    rate_hz: float = Field(default=20.0, gt=0, description="its rate (100 rows at 20 Hz: 5 s)")
    match_s: float = Field(default=10.0, gt=0, description="how long to wait for a body's subscription")


class Commander(Agent):
    """Commands ``count`` long arm motions as itself (the commands' ``sender``) once a body listens,
    then stays until stopped or killed: what a test watches a body do when a commander goes away."""

    Params = CommanderParams
    publishes = (Keys.JOINT_TRAJECTORY,)

    async def run(self) -> None:
        p = self.params
        key = Keys.JOINT_TRAJECTORY.key(self.bus.namespace)
        if not await self.offload(await_subscribers, self.bus.session, key, time.monotonic() + p.match_s):
            raise RuntimeError(f"nothing subscribes to {key} after {p.match_s} s")
        for n in range(p.count):
            self.bus.publish(Keys.JOINT_TRAJECTORY, JointTrajectoryCommand(
                command_id=f"{self.name}-{n}", rate_hz=p.rate_hz, names=PERCEIVED_JOINTS, sender=self.name,
                positions=NDArray.from_numpy(np.tile(p.pose, (p.rows, 1)))))
        await asyncio.Event().wait()
