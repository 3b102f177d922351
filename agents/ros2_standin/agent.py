"""The stand-in NAO as a launched agent: the robot of ``config/nao-ros2.toml``, started with the system.

The launcher runs agents only, so the stand-in (``sim.ros2_standin.StandInNao``: the pybullet NAO
behind zenoh-ros2-sdk) is wrapped in one rather than taught to run other processes: it is then
supervised, restarted and stopped like every part of the run, and shows in ``cil status``. It says
nothing on the cil bus (no topic of its own); its ROS 2 face goes through the sdk's own session to
the launcher's router, where the ROS 2 body meets it as it would meet naoqi_driver2 on the robot's
network. The sdk is a test extra and a process-wide singleton (one session, one message registry),
so run this agent in a process of its own (``processes = "separate"``).
"""

from __future__ import annotations

import importlib.util
import os
import threading
from pathlib import Path
from typing import TYPE_CHECKING

from pydantic import BaseModel, ConfigDict, Field

from cil.runtime.agent import Agent
from cil.runtime.checks import Problem
from cil.runtime.config import ZenohSettings

if TYPE_CHECKING:  # imported by setup (zenoh-ros2-sdk is the test extra)
    from cil.sim.ros2_standin import StandInNao

#: the one thread pybullet and the sdk's endpoints are made, stepped and closed on
_ROBOT_LANE = "robot"
#: what the sdk's session is told unless the environment says otherwise (it reads overrides only
#: from there): no multicast scouting, as every session of a run
_SDK_OVERRIDE = "scouting/multicast/enabled=false"
_LOOPBACK = "tcp/127.0.0.1:"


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


def router_port(zenoh: ZenohSettings) -> int:
    """The port of the first loopback TCP router the agent connects to: the sdk takes a port and
    joins it on 127.0.0.1 (the stand-in is a local robot; a real one is reached by its own router)."""
    for endpoint in zenoh.connect:
        if endpoint.startswith(_LOOPBACK) and endpoint.removeprefix(_LOOPBACK).isdigit():
            return int(endpoint.removeprefix(_LOOPBACK))
    raise ValueError(f"the stand-in NAO joins a router on {_LOOPBACK}PORT, and none of {zenoh.connect} is one")


class StandInAgent(Agent):
    Params = StandInParams
    lanes = (_ROBOT_LANE,)
    imports = ("zenoh_ros2_sdk", "cil.sim.ros2_standin", "cil.sim.nao")
    params: StandInParams

    @classmethod
    def check(cls, params: BaseModel) -> list[Problem]:
        """zenoh-ros2-sdk gives the stand-in its ROS 2 face, and it is the test extra."""
        if importlib.util.find_spec("zenoh_ros2_sdk") is None:
            return [Problem("node_name", "the stand-in NAO needs zenoh-ros2-sdk, which is not installed",
                            "pip install 'conceptual-imitation[test]'")]
        return []

    async def setup(self) -> None:
        port = router_port(self.context.zenoh)
        os.environ.setdefault("ZENOH_CONFIG_OVERRIDE", _SDK_OVERRIDE)
        self.stop = threading.Event()
        self.nao: StandInNao = await self.offload(self._open, port, Path(self.context.run_dir) / "ros2_msgs",
                                                  lane=_ROBOT_LANE)

    def _open(self, port: int, messages: Path) -> StandInNao:
        """On the robot's thread: the sdk's registry from local .msg files, then the stand-in."""
        from zenoh_ros2_sdk import message_registry

        from cil.sim.ros2_standin import StandInNao, sdk_messages

        message_registry.get_registry(str(sdk_messages(messages)))
        p = self.params
        return StandInNao(port, rate_hz=p.rate_hz, speedup=p.speedup, camera_rate_hz=p.camera_rate_hz,
                          camera_size=(p.camera_width, p.camera_height), node_name=p.node_name)

    async def run(self) -> None:
        try:
            await self.offload(self.nao.run, self.stop, lane=_ROBOT_LANE)
        finally:
            self.stop.set()  # a cancelled wait leaves the thread running: this ends it

    async def teardown(self) -> None:
        self.stop.set()
        await self.offload(self.nao.close, lane=_ROBOT_LANE)
