"""A stand-in NAO for tests: the pybullet NAO behind a ROS 2 face made with zenoh-ros2-sdk.

It presents what naoqi_driver2 does, not written by us on the wire: zenoh-ros2-sdk (ROBOTIS's
pure-Python rmw_zenoh client, an independent implementation of the protocol) publishes
``/joint_states`` with the NAO's joint names and takes ``/joint_angles``. A target moves each
named joint towards its angle at ``speed`` x that joint's maximum velocity, as NAOqi's
``setAngles`` does; the physics runs ``speedup`` times faster than real time and the joint states
are stamped with the simulated clock. A caress (``touch``) is reported on ``/head_touch`` as the
pad's contact begins and ends, and the head camera's view on ``/camera/front/image_raw`` (rgb8)
at ``camera_rate_hz`` of simulated time (0: no camera). What it is told on ``/speech`` is kept in
``said`` (the stand-in has no voice). ``show`` puts an image before the head camera for a while of
simulated time (a person's face: the frames carry it instead of the rendered world). ``guide`` moves the arm as a person's hand would, its
stiffness off (kinesthetic teaching, ``NaoSim.guide_hand``): ``/joint_angles`` are not followed
meanwhile, and the motors hold wherever the hand leaves the arm.

zenoh-ros2-sdk is a test extra (it installs top-level ``messages`` and ``scripts`` packages), so it
is imported when a stand-in is made, and its message registry must have been given a local folder
of ``.msg`` files first (``zenoh_ros2_sdk.message_registry.get_registry(folder)``): ``sdk_messages``
fills one with the standard types shipped beside this module (``ros2_msgs/``) and the NAO driver's,
so that the sdk never clones them from GitHub.
"""

from __future__ import annotations

import shutil
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from cil.runtime.ros2.interfaces import HEAD_TOUCH, IMAGE, JOINT_ANGLES, JOINT_STATE, SHIPPED, STRING
from cil.sim.nao_model import Limit, joint_limits

#: naoqi_bridge_msgs/HeadTouch's BUTTON_MIDDLE: the simulated pad is one sensor, the middle one
MIDDLE_BUTTON = 2
#: the standard interfaces the sdk needs (JointState, Image, Header, Time, String), as .msg files
STANDARD_MSGS = Path(__file__).resolve().with_name("ros2_msgs")


def sdk_messages(folder: Path) -> Path:
    """``folder`` filled with ``<package>/msg/<Name>.msg``: the standard types and the package's naoqi
    ones (``cil.runtime.ros2``'s), for the sdk's registry to read instead of the network."""
    for source in (STANDARD_MSGS, SHIPPED):
        shutil.copytree(source, folder, dirs_exist_ok=True, ignore=shutil.ignore_patterns("*.md"))
    return folder


def approach(current: np.ndarray, target: np.ndarray, speed: float, max_velocity: np.ndarray,
             dt: float) -> np.ndarray:
    """One step of ``dt`` towards ``target``, each joint at most ``speed`` x its maximum velocity."""
    reach = np.clip(speed, 0.0, 1.0) * max_velocity * dt
    return current + np.clip(target - current, -reach, reach)


class StandInNao:
    """The simulated NAO as a ROS 2 robot on the router at ``router_port`` (see the module doc).

    ``run(stop)`` serves on the calling thread (pybullet stays on it) until ``stop`` is set; the
    sdk's endpoints are made here and closed by ``close``.
    """

    def __init__(self, router_port: int, *, rate_hz: float = 50.0, speedup: float = 1.0,
                 camera_rate_hz: float = 0.0, camera_size: tuple[int, int] = (160, 120),
                 node_name: str = "naoqi_driver", limits: Mapping[str, Limit] | None = None) -> None:
        from zenoh_ros2_sdk import ROS2Publisher, ROS2Subscriber

        from cil.sim.nao import NaoSim, SimConfig

        if rate_hz <= 0 or speedup <= 0 or camera_rate_hz < 0:
            raise ValueError(f"rate_hz ({rate_hz}) and speedup ({speedup}) must be > 0, camera_rate_hz "
                             f"({camera_rate_hz}) >= 0")
        self.rate_hz, self.speedup = rate_hz, speedup
        self.sim = NaoSim(SimConfig())
        self.names: tuple[str, ...] = self.sim.movable_joints
        limits = limits or joint_limits()
        self._velocity = np.array([limits[n].velocity for n in self.names])
        self._command = self.sim.joint_angles(self.names)
        self._target = self._command.copy()
        self._speed = 0.0
        self._lock = threading.Lock()
        self.targets_taken = 0
        self._stepped = 0  # physics steps since start: the robot's clock (the simulator's restarts at each reset)
        self._steps = max(1, round(1.0 / (rate_hz * self.sim.config.time_step_s)))
        self._joint_states = ROS2Publisher("/joint_states", JOINT_STATE, node_name=node_name,
                                           router_port=router_port)
        self._angles = ROS2Subscriber("/joint_angles", JOINT_ANGLES, self._on_angles, node_name=f"{node_name}_cmd",
                                      router_port=router_port)
        self.said: list[str] = []
        self._speech = ROS2Subscriber("/speech", STRING, lambda m: self.said.append(m.data),
                                      node_name=f"{node_name}_speech", router_port=router_port)
        self._touch = ROS2Publisher("/head_touch", HEAD_TOUCH, node_name=f"{node_name}_touch", router_port=router_port)
        self._camera = (ROS2Publisher("/camera/front/image_raw", IMAGE, node_name=f"{node_name}_camera",
                                      router_port=router_port) if camera_rate_hz > 0 else None)
        self.camera_size = camera_size
        self._camera_period = 1.0 / camera_rate_hz if camera_rate_hz > 0 else 0.0
        self._next_frame_s = 0.0
        self._shown: tuple[np.ndarray, float] | None = None  # an image before the camera, until a sim time
        self._pressed = False
        self._caress_asked = 0  # strokes asked from another thread, started by run's thread
        self._guide: tuple[np.ndarray, Mapping[str, float]] | None = None  # asked, not yet begun
        self._hand_path: list[np.ndarray] = []  # the hand's targets still to come, one per physics step
        types = self._joint_states.session_mgr.store.types
        self._header, self._time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]

    def _on_angles(self, message) -> None:  # the sdk's thread
        index = {n: i for i, n in enumerate(self.names)}
        with self._lock:
            for name, angle in zip(message.joint_names, message.joint_angles, strict=False):
                if name in index:
                    relative = self._command[index[name]] if message.relative else 0.0
                    self._target[index[name]] = relative + float(angle)
            self._speed = float(message.speed)
            self.targets_taken += 1

    def touch(self, strokes: int = 1) -> None:
        """Someone caresses the head (any thread): the run loop starts it on pybullet's thread."""
        with self._lock:
            self._caress_asked = strokes

    def guide(self, targets: np.ndarray, posture: Mapping[str, float] | None = None) -> None:
        """A person takes the hand at ``targets[0]`` (the arm in ``posture`` otherwise) and moves it
        through ``targets``, one (x, y, z) per physics step in the torso frame (any thread)."""
        targets = np.asarray(targets, dtype=float)
        if targets.ndim != 2 or targets.shape[1] != 3 or len(targets) < 1 or not np.isfinite(targets).all():
            raise ValueError(f"hand targets must be finite, of shape (N>=1, 3), got {targets.shape}")
        with self._lock:
            self._guide = (targets, dict(posture or {}))

    def show(self, rgb: np.ndarray, duration_s: float) -> None:
        """Hold ``rgb`` (H, W, 3 uint8, the camera's size) before the head camera for ``duration_s``
        of simulated time from now (any thread): what a person's face in front of the robot is."""
        rgb = np.asarray(rgb)
        width, height = self.camera_size
        if self._camera is None:
            raise ValueError("the stand-in has no camera (camera_rate_hz = 0): nothing would see the image")
        if rgb.shape != (height, width, 3) or rgb.dtype != np.uint8 or duration_s <= 0:
            raise ValueError(f"shown image must be uint8 of shape {(height, width, 3)} for a duration > 0, got "
                             f"{rgb.dtype} {rgb.shape} for {duration_s} s")
        with self._lock:
            self._shown = (rgb.copy(), self.time_s + duration_s)

    @property
    def time_s(self) -> float:
        """The robot's clock: simulated seconds since it started. Its joint states, frames and the
        person's waits go by it; the simulator's own time restarts whenever a hand puts the arm in
        a new posture, and a robot's clock never goes back."""
        return self._stepped * self.sim.config.time_step_s

    @property
    def guiding(self) -> bool:
        """A hand is moving the arm, or about to."""
        with self._lock:
            return self._guide is not None or bool(self._hand_path)

    def angles(self, names: Sequence[str]) -> np.ndarray:
        """The measured angles of ``names`` now (rad)."""
        return self.sim.joint_angles(names)

    def run(self, stop: threading.Event) -> None:
        """Step the physics and publish joint states at ``rate_hz`` of simulated time until ``stop``."""
        dt = self.sim.config.time_step_s
        period_wall = 1.0 / (self.rate_hz * self.speedup)
        due = time.monotonic()
        while not stop.is_set():
            for _ in range(self._steps):
                with self._lock:
                    self._command = approach(self._command, self._target, self._speed, self._velocity, dt)
                    command = dict(zip(self.names, self._command, strict=True))
                    strokes, self._caress_asked = self._caress_asked, 0
                    guide, self._guide = self._guide, None
                if strokes:
                    self.sim.touch_head(strokes)
                if guide is not None:
                    self.sim.reset_hand_at(guide[0][0], guide[1])
                    self._hand_path = list(guide[0][1:])
                if self._hand_path:
                    self.sim.guide_hand(self._hand_path.pop(0))
                    if not self._hand_path:
                        self._hold_here()
                else:
                    self.sim.command_joints(command)
                self._stepped += 1
                self._sense()
            self._publish()
            due += period_wall
            time.sleep(max(0.0, due - time.monotonic()))

    def _hold_here(self) -> None:
        """The hand let go: the motors take over where the arm is (later targets start from here)."""
        measured = self.sim.joint_angles(self.names)
        with self._lock:
            self._command, self._target = measured.copy(), measured.copy()

    def _stamped(self, frame_id: str = "") -> object:
        ns = round(self.time_s * 1e9)
        return self._header(stamp=self._time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id=frame_id)

    def _sense(self) -> None:
        """After a physics step: the pad's contact as HeadTouch edges, the camera when a frame is due."""
        pressed = self.sim.tactile_pressed
        if pressed != self._pressed:
            self._pressed = pressed
            self._touch.publish(button=MIDDLE_BUTTON, state=int(pressed))
        if self._camera is not None and self.time_s >= self._next_frame_s:
            self._next_frame_s = self.time_s + self._camera_period
            width, height = self.camera_size
            with self._lock:
                shown = self._shown
            rgb = shown[0] if shown is not None and self.time_s < shown[1] else self.sim.camera_image(width, height)
            self._camera.publish(header=self._stamped("CameraTop_optical_frame"), height=height, width=width,
                                 encoding="rgb8", is_bigendian=0, step=width * 3, data=rgb.reshape(-1))

    def _publish(self) -> None:
        header = self._stamped()
        positions = self.sim.joint_angles(self.names)
        empty = np.array([], dtype=np.float64)
        self._joint_states.publish(header=header, name=list(self.names), position=positions, velocity=empty,
                                   effort=empty)

    def close(self) -> None:
        self._speech.close()
        self._angles.close()
        if self._camera is not None:
            self._camera.close()
        self._touch.close()
        self._joint_states.close()
        self.sim.close()
