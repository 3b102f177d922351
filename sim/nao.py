"""The simulated NAO body: one pybullet client, DIRECT mode, no display.

``NaoSim`` is synchronous and knows nothing of Zenoh: the body agent (written elsewhere) wraps
it. It offers what the paper's robot does: its arm can be guided by the teacher's hand
(kinesthetic teaching), it can drive its own joints (regeneration, replay), it perceives its
joint angles, sees through its top head camera and feels a touch on its head tactile sensor.

The torso is the fixed base at the world origin, so the world frame *is* the torso frame
(x forward, y left, z up) used by the gestures.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

import numpy as np

from cil.sim.nao_model import (
    CAMERA_HFOV_DEG,
    CAMERA_LINK,
    HAND_TIP_LINK,
    PERCEIVED_JOINTS,
    RIGHT_ARM_JOINTS,
    TACTILE_LINK,
    TACTILE_PAD_RADIUS,
)
from cil.sim.quiet_import import import_quietly
from cil.sim.urdf import URDF_PATH


#: The NAO's usual standing posture with arms down (Aldebaran's "init" pose, rounded).
REST_POSE: dict[str, float] = {
    "HeadYaw": 0.0,
    "HeadPitch": 0.0,
    "RShoulderPitch": 1.4,
    "RShoulderRoll": -0.3,
    "RElbowYaw": 1.39,
    "RElbowRoll": 1.0,
    "RWristYaw": 0.0,
    "LShoulderPitch": 1.4,
    "LShoulderRoll": 0.3,
    "LElbowYaw": -1.39,
    "LElbowRoll": -1.0,
    "LWristYaw": 0.0,
}


@dataclass(frozen=True)
class MotorGains:
    """How stiffly the joint motors hold their targets.

    pybullet's POSITION_CONTROL moves a joint by ``position_gain * error`` per step (up to the
    force cap), so the gain is derived from a time constant: the same behaviour at any time step.
    """

    time_constant_s: float  # how long the joint takes to close ~63 % of a step in its target
    velocity_gain: float
    force_fraction: float  # share of the joint's rated effort the motor may use

    def position_gain(self, time_step_s: float) -> float:
        return min(1.0, time_step_s / self.time_constant_s)


#: Kinesthetic teaching: the arm lags the teacher's hand by ~30 ms, as a NAO arm with its
#: stiffness lowered does when a person moves it. The torque cap stands for the motors *and*
#: the teacher's grip: with the motors' rated torque alone a fast downward chop overran the
#: hand by 15 cm (gravity and momentum), which a person holding the hand would not allow.
TEACHING_GAINS = MotorGains(time_constant_s=0.03, velocity_gain=0.6, force_fraction=2.0)
#: The robot moving itself (replay, regeneration): stiff tracking at full rated effort.
ACTUATED_GAINS = MotorGains(time_constant_s=0.015, velocity_gain=1.0, force_fraction=1.0)


@dataclass(frozen=True)
class SimConfig:
    """Physics and solver settings; the defaults are tuned for fast, faithful recording."""

    time_step_s: float = 1.0 / 100.0
    solver_iterations: int = 5
    gravity: float = -9.81
    ik_iterations: int = 2  # per step: the hand moves little between steps
    ik_residual: float = 1e-5
    ik_damping: float = 0.01
    #: The wrist turns the hand about the forearm and hardly moves the tip: a high damping keeps
    #: IK from using it to reach, as a teacher holding the hand would not twist it.
    ik_wrist_damping: float = 1.0
    #: Commands stay this far inside the joint limits: pybullet's limits are soft constraints a
    #: moving joint overshoots by a few mrad, and the real NAO stops short of its limits too.
    limit_margin_rad: float = 0.03
    settle_rounds: int = 5  # IK passes to place the hand at a demonstration's start
    settle_iterations: int = 50
    teaching: MotorGains = TEACHING_GAINS
    actuated: MotorGains = ACTUATED_GAINS
    urdf_path: Path = URDF_PATH
    camera_near_m: float = 0.02
    camera_far_m: float = 5.0
    #: A caress stroke: how far above the pad the stroking hand glides and how long a stroke is.
    caress_gap_m: float = 0.002
    caress_stroke_s: float = 0.8
    touch_threshold_m: float = 0.005
    hold_pose: Mapping[str, float] = field(default_factory=lambda: dict(REST_POSE))


class NaoSim:
    """One simulated NAO in its own pybullet physics server."""

    def __init__(self, config: SimConfig = SimConfig()) -> None:
        self.config = config
        #: pybullet, imported by the first simulation rather than with this module, so that what
        #: only reads the model's constants (a config check, the launcher) never loads it
        self._p = import_quietly("pybullet", r"pybullet build time:")
        self._client = self._p.connect(self._p.DIRECT)
        try:
            self._setup()
        except BaseException:
            self._p.disconnect(self._client)
            raise

    def _setup(self) -> None:
        cfg, cid = self.config, self._client
        self._p.setTimeStep(cfg.time_step_s, physicsClientId=cid)
        self._p.setGravity(0, 0, cfg.gravity, physicsClientId=cid)
        self._p.setPhysicsEngineParameter(numSolverIterations=cfg.solver_iterations, physicsClientId=cid)
        self._robot = self._p.loadURDF(
            str(cfg.urdf_path), useFixedBase=True, flags=self._p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid
        )
        self._joint: dict[str, int] = {}
        self._link: dict[str, int] = {}
        movable: list[str] = []
        lower, upper, effort = [], [], []
        for index in range(self._p.getNumJoints(self._robot, physicsClientId=cid)):
            info = self._p.getJointInfo(self._robot, index, physicsClientId=cid)
            name, kind = info[1].decode(), info[2]
            self._joint[name] = index
            self._link[info[12].decode()] = index
            if kind != self._p.JOINT_FIXED:
                movable.append(name)
                lower.append(info[8])
                upper.append(info[9])
                effort.append(info[10])
            # pybullet gives every joint a velocity motor by default; motors here are set explicitly.
            self._p.setJointMotorControl2(self._robot, index, self._p.VELOCITY_CONTROL, force=0, physicsClientId=cid)
        self.movable_joints: tuple[str, ...] = tuple(movable)
        self._movable_index = [self._joint[n] for n in movable]
        self.lower = np.array(lower)
        self.upper = np.array(upper)
        self._command_lower = self.lower + cfg.limit_margin_rad
        self._command_upper = self.upper - cfg.limit_margin_rad
        self._effort = np.array(effort)
        self._dof = {name: i for i, name in enumerate(movable)}  # position in IK results
        self._perceived_dofs = [self._dof[n] for n in PERCEIVED_JOINTS]
        self._ik_damping = [
            cfg.ik_damping if name in PERCEIVED_JOINTS else cfg.ik_wrist_damping for name in movable
        ]
        self._perceived_index = [self._joint[n] for n in PERCEIVED_JOINTS]
        self._tip = self._link[HAND_TIP_LINK]
        self._camera = self._link[CAMERA_LINK]
        self._tactile = self._link[TACTILE_LINK]
        self._caresser: int | None = None
        self._caress_end_s = 0.0
        self._steps = 0
        self.reset()

    # -- lifecycle -------------------------------------------------------------------------

    def close(self) -> None:
        """Disconnect the physics server; safe to call twice."""
        if self._client >= 0:
            self._p.disconnect(self._client)
            self._client = -1

    def __enter__(self) -> "NaoSim":
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    # -- state -----------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """Simulated time since the last reset."""
        return self._steps * self.config.time_step_s

    def reset(self, pose: Mapping[str, float] | None = None) -> None:
        """Put every joint at rest (or at ``pose`` where given), at standstill, motors holding it.

        The same pose always gives the same subsequent motion: a demonstration depends only on
        its own inputs, not on what the simulator did before.
        """
        target = {**self.config.hold_pose, **(pose or {})}
        unknown = set(target) - set(self.movable_joints)
        if unknown:
            raise KeyError(f"reset: unknown joints {sorted(unknown)}; movable: {list(self.movable_joints)}")
        q = np.clip([target.get(n, 0.0) for n in self.movable_joints], self.lower, self.upper)
        for index, angle in zip(self._movable_index, q):
            self._p.resetJointState(self._robot, index, float(angle), 0.0, physicsClientId=self._client)
        self._command = q.copy()
        self._steps = 0
        self._end_caress()
        self._drive(q, self.config.actuated)

    def joint_angles(self, names: Sequence[str] = PERCEIVED_JOINTS) -> np.ndarray:
        """Measured angles (rad) of the named joints, from the physics state, in that order."""
        states = self._p.getJointStates(self._robot, [self._joint[n] for n in names], physicsClientId=self._client)
        return np.array([s[0] for s in states])

    def perceived_angles(self) -> np.ndarray:
        """The robot's 4-D proprioception: RShoulderPitch, RShoulderRoll, RElbowYaw, RElbowRoll."""
        states = self._p.getJointStates(self._robot, self._perceived_index, physicsClientId=self._client)
        return np.array([s[0] for s in states])

    def arm_angles(self) -> np.ndarray:
        """Measured angles of all five right-arm joints (RIGHT_ARM_JOINTS order)."""
        return self.joint_angles(RIGHT_ARM_JOINTS)

    def hand_position(self) -> np.ndarray:
        """Right hand tip in the torso frame (m)."""
        state = self._p.getLinkState(self._robot, self._tip, computeForwardKinematics=True,
                                     physicsClientId=self._client)
        return np.array(state[4])

    # -- motion ----------------------------------------------------------------------------

    def step(self, n: int = 1) -> None:
        """Advance physics by n time steps."""
        for _ in range(n):
            if self._caresser is not None:
                self._move_caresser()
            self._p.stepSimulation(physicsClientId=self._client)
            self._steps += 1

    def _drive(self, q: np.ndarray, gains: MotorGains) -> None:
        """Position-control every movable joint towards q with the given gains."""
        n = len(self._movable_index)
        self._p.setJointMotorControlArray(
            self._robot,
            self._movable_index,
            self._p.POSITION_CONTROL,
            targetPositions=q.tolist(),
            targetVelocities=[0.0] * n,
            forces=(self._effort * gains.force_fraction).tolist(),
            positionGains=[gains.position_gain(self.config.time_step_s)] * n,
            velocityGains=[gains.velocity_gain] * n,
            physicsClientId=self._client,
        )

    def solve_arm_ik(self, target_xyz: Sequence[float], iterations: int | None = None) -> np.ndarray:
        """Angles of the four perceived joints that bring the hand tip to target_xyz.

        Damped least squares started from the previous *command*, not from the lagging physical
        arm: IK then follows the path kinematically and the elbow keeps the attitude it started
        with, whatever the dynamics do (started from the lagging state, fast strokes drove it
        onto joint limits and into the wrong elbow branch). pybullet's IK reads its start from
        the body, so the arm is set to the command for the call and put back exactly after;
        its ``currentPositions`` option would avoid that but answers ~35 mm off here.
        pybullet's default damping (0.1) is too large for a 0.2 m arm: it needs hundreds of
        iterations. Its null-space variant pulls towards rest poses hard enough to miss targets
        by centimetres, so limits are enforced by clipping. The wrist is heavily damped and never
        commanded: a teacher holding the hand does not twist it.
        ``calculateInverseKinematics`` answers one value per movable joint, in joint-index order.
        """
        cfg, cid, robot, dofs = self.config, self._client, self._robot, self._perceived_dofs
        physical = self._p.getJointStates(robot, self._perceived_index, physicsClientId=cid)
        self._p.resetJointStatesMultiDof(robot, self._perceived_index, [[float(a)] for a in self._command[dofs]],
                                         [[0.0]] * len(dofs), physicsClientId=cid)
        solution = self._p.calculateInverseKinematics(
            robot,
            self._tip,
            [float(v) for v in target_xyz],
            jointDamping=self._ik_damping,
            maxNumIterations=iterations or cfg.ik_iterations,
            residualThreshold=cfg.ik_residual,
            physicsClientId=cid,
        )
        self._p.resetJointStatesMultiDof(robot, self._perceived_index, [[s[0]] for s in physical],
                                         [[s[1]] for s in physical], physicsClientId=cid)
        return np.clip(np.asarray(solution)[dofs], self._command_lower[dofs], self._command_upper[dofs])

    def reset_hand_at(self, target_xyz: Sequence[float], posture: Mapping[str, float] | None = None) -> float:
        """Reset to ``posture`` (rest by default), then place the hand at target_xyz by IK alone.

        The demonstration's starting posture: the hand where the teacher takes it, the elbow as
        the posture had it. Returns the hand's remaining distance to the target (m).
        """
        self.reset(posture)
        for _ in range(self.config.settle_rounds):
            self._command[self._perceived_dofs] = self.solve_arm_ik(target_xyz, self.config.settle_iterations)
        self.reset(dict(zip(self.movable_joints, self._command)))
        return float(np.linalg.norm(self.hand_position() - np.asarray(target_xyz)))

    def guide_hand(self, target_xyz: Sequence[float], substeps: int = 1) -> np.ndarray:
        """One kinesthetic-teaching step: the teacher's hand is at target_xyz, the arm follows.

        The arm's joint targets come from IK; soft, force-limited position control then lets the
        limb lag and sag like a compliant arm being guided. Returns the commanded angles of the
        four perceived joints (not what they did: read that with ``perceived_angles``).
        """
        arm = self.solve_arm_ik(target_xyz)
        self._command[self._perceived_dofs] = arm
        self._drive(self._command, self.config.teaching)
        self.step(substeps)
        return arm

    def command_joints(self, q: Mapping[str, float] | Sequence[float], substeps: int = 1) -> None:
        """The robot drives its own joints: targets by name, or the 4 perceived joints in order."""
        targets = q if isinstance(q, Mapping) else dict(zip(PERCEIVED_JOINTS, q, strict=True))
        for name, angle in targets.items():
            self._command[self._dof[name]] = angle
        self._command = np.clip(self._command, self._command_lower, self._command_upper)
        self._drive(self._command, self.config.actuated)
        self.step(substeps)

    # -- senses ----------------------------------------------------------------------------

    def camera_image(self, width: int = 160, height: int = 120) -> np.ndarray:
        """RGB image (height, width, 3) uint8 from the top head camera (47.8 deg horizontal fov)."""
        cfg, cid = self.config, self._client
        state = self._p.getLinkState(self._robot, self._camera, computeForwardKinematics=True, physicsClientId=cid)
        eye, orientation = np.array(state[4]), state[5]
        rotation = np.array(self._p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
        forward, up = rotation[:, 0], rotation[:, 2]
        view = self._p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), up.tolist())
        aspect = width / height
        vfov = np.degrees(2 * np.arctan(np.tan(np.radians(CAMERA_HFOV_DEG) / 2) / aspect))
        projection = self._p.computeProjectionMatrixFOV(float(vfov), aspect, cfg.camera_near_m, cfg.camera_far_m)
        _, _, rgba, _, _ = self._p.getCameraImage(
            width, height, view, projection, renderer=self._p.ER_TINY_RENDERER, physicsClientId=cid
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    def touch_head(self, strokes: int = 1) -> None:
        """Someone caresses the head: a hand glides front-to-back over the tactile pad.

        The stroking hand is a small physical body that follows the head for ``strokes`` strokes
        of simulated time; ``tactile_pressed`` reports the contact, as the NAO's sensor would.
        """
        if self._caresser is None:
            shape = self._p.createCollisionShape(self._p.GEOM_SPHERE, radius=0.015, physicsClientId=self._client)
            self._caresser = self._p.createMultiBody(baseMass=0, baseCollisionShapeIndex=shape,
                                                     physicsClientId=self._client)
        self._caress_start_s = self.time_s
        self._caress_end_s = self.time_s + strokes * self.config.caress_stroke_s
        self._move_caresser()

    def _move_caresser(self) -> None:
        assert self._caresser is not None
        if self.time_s >= self._caress_end_s:
            self._end_caress()
            return
        cfg = self.config
        phase = ((self.time_s - self._caress_start_s) / cfg.caress_stroke_s) % 1.0
        pad = self._p.getLinkState(self._robot, self._tactile, computeForwardKinematics=True,
                                   physicsClientId=self._client)
        rotation = np.array(self._p.getMatrixFromQuaternion(pad[5])).reshape(3, 3)
        along = (0.8 - 1.6 * phase) * TACTILE_PAD_RADIUS  # front to back
        lift = 0.015 + cfg.caress_gap_m + 0.003  # sphere radius + gap + half pad thickness
        position = np.array(pad[4]) + rotation @ np.array([along, 0.0, lift])
        self._p.resetBasePositionAndOrientation(self._caresser, position.tolist(), [0, 0, 0, 1],
                                                physicsClientId=self._client)

    def _end_caress(self) -> None:
        if self._caresser is not None:
            self._p.removeBody(self._caresser, physicsClientId=self._client)
            self._caresser = None

    @property
    def tactile_pressed(self) -> bool:
        """Whether anything outside the robot touches the head tactile pad right now."""
        if self._caresser is None:
            return False
        close = self._p.getClosestPoints(
            self._caresser, self._robot, self.config.touch_threshold_m,
            linkIndexB=self._tactile, physicsClientId=self._client,
        )
        return len(close) > 0
