"""The keys the application's agents share: each ties a key suffix to its message and queue policy.

A namespace of constants, not a registry: nothing iterates it. What a system uses is what its
agent classes declare (``publishes``, ``subscribes``, ``serves``, ``calls``); the catalog, the
recorder's schemas, the access rules and `cil keys` are built from those declarations
(``cil.runtime.catalog``), so a user's own keys are treated exactly like these.
"""

from __future__ import annotations

from typing import ClassVar

from cil.messages.body import (ArmReply, ArmRequest, CameraFrame, CameraRequest, HandPathCommand, JointState,
                               JointTrajectoryCommand, MotionStatus, SayRequest, StopRequest, TactileEvent,
                               TouchRequest)
from cil.messages.memory import (EpisodeReport, ExportReply, ExportRequest, GenerateReply, GenerateRequest,
                                 ImportReply, ImportRequest, MemoryState, RecognitionScore, RecognizeReply,
                                 RecognizeRequest, RegenerationResult, SnapshotReply)
from cil.messages.lesson import LessonReply
from cil.messages.perception import DemonstrationEvent, EnrolPrompt
from cil.messages.reaction import Reaction
from cil.messages.teaching import DemoMark, EpisodeMark, EvalLabel, ResumeRequest, TeachingProgress, TeachingSession
from cil.runtime.schemas import Delivery, Empty, Service, Topic


class Keys:
    """The application's topics and services. Suffixes are relative to the namespace."""

    JOINT_STATES: ClassVar = Topic("body/joint_states", JointState, Delivery.LATEST, 1,
                                   "measured arm joint angles (latest-only for watchers)")
    TACTILE: ClassVar = Topic("body/tactile", TactileEvent, Delivery.LOSSLESS, 256, "head tactile sensor")
    BODY_CAMERA: ClassVar = Topic("body/camera", CameraFrame, Delivery.LATEST, 2, "head camera frames",
                                  droppable=True)
    MOTION: ClassVar = Topic("body/motion", MotionStatus, Delivery.LOSSLESS, 1024,
                             "begin/end of each motion the body executes")
    HAND_PATH: ClassVar = Topic("body/cmd/hand_path", HandPathCommand, Delivery.LOSSLESS, 256,
                                "kinesthetic guidance of the hand (teacher)")
    JOINT_TRAJECTORY: ClassVar = Topic("body/cmd/joints", JointTrajectoryCommand, Delivery.LOSSLESS, 256,
                                       "joint trajectory to perform (regeneration, replay)")
    STOP_ARM: ClassVar = Topic("body/cmd/stop", StopRequest, Delivery.LOSSLESS, 64,
                               "stop the arm where it is, drop the queued joint commands (the ROS 2 body)")
    SAY: ClassVar = Topic("body/cmd/say", SayRequest, Delivery.LOSSLESS, 64,
                          "words for the robot to say, e.g. what it learned (the ROS 2 body: /speech)")
    TOUCH: ClassVar = Topic("body/cmd/touch", TouchRequest, Delivery.LOSSLESS, 64,
                            "a caress on the head tactile sensor (third agent)")

    DEMO_MARKS: ClassVar = Topic("teacher/marks", DemoMark, Delivery.LOSSLESS, 1024,
                                 "begin/end of each demonstration")
    EPISODES: ClassVar = Topic("teacher/episodes", EpisodeMark, Delivery.LOSSLESS, 256,
                               "begin/end of each teaching episode (fold)", durable=True)
    TEACHING_PROGRESS: ClassVar = Topic("teacher/progress", TeachingProgress, Delivery.LOSSLESS, 256,
                                        "a holding teacher has taught an episode's training set", durable=True)
    TEACHING_SESSION: ClassVar = Topic("teacher/session", TeachingSession, Delivery.LOSSLESS, 16,
                                       "a person teaching by hand: learn, test or done (the operator)", durable=True)
    TEACHER_RESUME: ClassVar = Service("teacher/resume", ResumeRequest, Empty,
                                       "let a holding teacher go on with the test phase")
    EVAL_LABELS: ClassVar = Topic("eval/labels", EvalLabel, Delivery.LOSSLESS, 4096,
                                  "ground truth, read only by evaluation", durable=True)

    SCENE_VIEW: ClassVar = Topic("scene/view", CameraFrame, Delivery.LATEST, 4,
                                 "the robot's view of the third agent (rendered face in a frame)")
    REACTIONS: ClassVar = Topic("responder/reaction", Reaction, Delivery.LOSSLESS, 1024,
                                "what the third agent did (for logs; perception reads the view)")

    DEMONSTRATIONS: ClassVar = Topic("perception/demonstrations", DemonstrationEvent, Delivery.LOSSLESS,
                                     4096, "segmented demonstrations with perceived effect", durable=True)
    ENROL_PROMPT: ClassVar = Topic("perception/enrol/prompt", EnrolPrompt, Delivery.LOSSLESS, 64,
                                   "the expression cil enrol asks the person to show now (docs/ros2.md)")

    SCORES: ClassVar = Topic("memory/scores", RecognitionScore, Delivery.LOSSLESS, 4096,
                             "recognition before learning, +1/-1", durable=True)
    REGENERATION: ClassVar = Topic("memory/regeneration", RegenerationResult, Delivery.LOSSLESS, 1024,
                                   "each regenerated motion and the effect it produced")
    EPISODE_REPORTS: ClassVar = Topic("memory/episodes", EpisodeReport, Delivery.LOSSLESS, 256,
                                      "the memory at the end of each episode", durable=True)
    MEMORY_STATE: ClassVar = Topic("memory/state", MemoryState, Delivery.LATEST, 4,
                                   "WM/LTM sizes and maps after each change")

    LESSON: ClassVar = Service("lesson", Empty, LessonReply,
                               "the lesson in force (concepts, gestures, faces), for agents and tools that join")
    CAMERA_SNAPSHOT: ClassVar = Service("body/camera/snap", CameraRequest, CameraFrame,
                                        "one head camera frame on request")
    ARM: ClassVar = Service("body/arm", ArmRequest, ArmReply,
                            "take the arm before guiding it, give it back after: one teacher guides it at a time, "
                            "the others wait in turn")
    RECOGNIZE: ClassVar = Service("memory/recognize", RecognizeRequest, RecognizeReply,
                                  "which concept is this sequence")
    GENERATE: ClassVar = Service("memory/generate", GenerateRequest, GenerateReply,
                                 "a motion for this effect from its prototypes")
    SNAPSHOT: ClassVar = Service("memory/snapshot", Empty, SnapshotReply, "the memory's state, saved")
    MEMORY_LEARN: ClassVar = Service("memory/learn", DemonstrationEvent, RecognitionScore,
                                     "learn this demonstration; the reply is its score once learned and saved, "
                                     "the same score again for a demo_id sent before (retry freely)")
    MEMORY_EXPORT: ClassVar = Service("memory/export", ExportRequest, ExportReply,
                                      "the memory's concepts as a concept document (knowledge transfer)")
    MEMORY_IMPORT: ClassVar = Service("memory/import", ImportRequest, ImportReply,
                                      "merge a concept document, or another robot's concepts, into the memory")
