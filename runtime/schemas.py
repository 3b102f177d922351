"""Every key expression and every message schema of the system, in one place.

A key is ``<namespace>/<suffix>``; the namespace comes from config so that several robots can
share one Zenoh network. Each ``Topic`` ties a key to its message type and to the queue policy
its subscribers use; each ``Service`` ties a queryable key to its request and reply types.
Every message carries ``version``: a receiver refuses a version it does not know instead of
misreading it. docs/wire.md is generated from this module's contents
(`cil keys`), so the documentation cannot drift from the code.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import Enum
from typing import Annotated, Any, ClassVar, Generic, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, StringConstraints, model_validator

from cil.runtime.wire import Image, NDArray

SCHEMA_VERSION = 1

#: An effect label (what the robot perceives a reaction as): short, lower case, no spaces.
EffectLabel = Annotated[str, StringConstraints(pattern=r"^[a-z][a-z0-9_-]{0,31}$")]
#: A key namespace: one robot (or system) on a shared Zenoh network, e.g. ``nao1`` or ``site-a/nao2``.
NAMESPACE_PATTERN = r"^[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)*$"
Namespace = Annotated[str, StringConstraints(pattern=NAMESPACE_PATTERN, max_length=128)]


class Message(BaseModel):
    """Base of every message on the bus: JSON, unknown fields refused, NaN/inf refused, versioned."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    version: Literal[1] = SCHEMA_VERSION


M = TypeVar("M", bound=Message)
Req = TypeVar("Req", bound=Message)
Rep = TypeVar("Rep", bound=Message)


class Delivery(str, Enum):
    """What a subscriber's queue does when its handler falls behind.

    LATEST keeps only the newest ``depth`` samples (drops the oldest): right for state streams
    such as joint states, where a stale sample is worthless. LOSSLESS never drops: when the
    queue is full the Zenoh delivery thread waits, which pushes back on the publisher (its
    congestion control is BLOCK for these topics). Right for events such as demonstrations.
    """

    LATEST = "latest"
    LOSSLESS = "lossless"


@dataclass(frozen=True)
class Topic(Generic[M]):
    """A published key: ``suffix`` may hold ``{placeholders}`` filled per agent or id."""

    suffix: str
    message: type[M]
    delivery: Delivery
    depth: int
    doc: str
    #: The publisher may drop samples when the network is congested (CongestionControl.DROP).
    #: Only for streams nobody needs whole; the rest block instead, whatever their subscribers'
    #: queue policy (joint states are watched latest-only, but perception needs every one).
    droppable: bool = False
    #: The publisher keeps its last ``depth`` samples and subscribers ask for them when they (re)join
    #: or detect a gap (zenoh.ext advanced publisher/subscriber): what was published while a
    #: subscriber was down is recovered. Consumers must tolerate seeing a sample twice.
    durable: bool = False

    def key(self, namespace: str, **fields: str) -> str:
        return f"{namespace}/{self.suffix.format(**fields)}"

    def pattern(self, namespace: str) -> str:
        """The key with every placeholder replaced by ``*`` (subscribe to all of them)."""
        return f"{namespace}/{re.sub(r'{[^}]+}', '*', self.suffix)}"


@dataclass(frozen=True)
class Service(Generic[Req, Rep]):
    """A queryable key: a ``get`` carries a ``request`` payload and receives a ``reply``."""

    suffix: str
    request: type[Req]
    reply: type[Rep]
    doc: str

    def key(self, namespace: str, **fields: str) -> str:
        return f"{namespace}/{self.suffix.format(**fields)}"


# --------------------------------------------------------------------------- system

class ErrorReport(Message):
    """Why a payload was refused or a handler failed; the agent goes on serving."""

    agent: str
    key: str = Field(description="key expression the bad payload arrived on")
    error: str
    excerpt: str = Field(default="", description="start of the offending payload, for debugging")


class AgentInfo(Message):
    """What `cil status` shows for one live agent."""

    name: str
    cls: str = Field(description="import path package.module:Class")
    pid: int
    host: str
    started_at: float = Field(description="UNIX time the agent started")
    uptime_s: float


class Empty(Message):
    """A request or reply with no content."""


# --------------------------------------------------------------------------- body

class JointState(Message):
    """Measured joint angles of the right arm, published at the perception rate."""

    stamp: float = Field(description="simulation time, s")
    seq: int = Field(ge=0, description="sample counter since the body started")
    names: tuple[str, ...] = Field(max_length=32)
    positions: tuple[float, ...] = Field(max_length=32)
    hand: tuple[float, float, float] | None = Field(default=None, description="hand in torso frame, m")

    def check(self) -> None:
        """Raise ValueError unless there is one position per name.

        A method, not a model validator: an after-validator costs 1.2 us per message (40 % of
        decoding this one), and joint states are the busiest stream; consumers call it.
        """
        if len(self.names) != len(self.positions):
            raise ValueError(f"{len(self.positions)} positions for {len(self.names)} names")


class TactileEvent(Message):
    """The head tactile sensor changed state (touched by the third agent)."""

    stamp: float
    pressed: bool
    sensor: Literal["front", "middle", "rear"] = "middle"


class CameraFrame(Message):
    """A frame the robot sees: from its head camera or the scene as rendered for it."""

    stamp: float
    source: str = Field(description="who produced it: body camera or scene renderer")
    image: Image


class HandPathCommand(Message):
    """Kinesthetic guidance: the teacher moves the robot's hand through these points."""

    command_id: str
    rate_hz: float = Field(gt=0, le=1000, description="rate of the points; the body resamples to its physics rate")
    points: NDArray = Field(description="(N, 3) float, hand positions in the torso frame, m")
    start_pose: dict[str, float] = Field(default_factory=dict, description="joint angles to hold at the start, rad")


class JointTrajectoryCommand(Message):
    """Joint targets the body follows (regeneration or replay of a recorded demonstration)."""

    command_id: str
    rate_hz: float = Field(gt=0, le=1000)
    names: tuple[str, ...]
    positions: NDArray = Field(description="(T, len(names)) float, rad")
    by: Literal["robot", "teacher"] = Field(
        default="robot", description="robot: its own motion (regeneration); teacher: replay of a recording")


class MotionStatus(Message):
    """The body started or finished executing a command: spans the robot's own motions."""

    command_id: str
    phase: Literal["begin", "end"]
    stamp: float
    kind: Literal["guided", "commanded"]
    by: Literal["robot", "teacher"] = Field(description="whose motion: the robot's own, or the teacher's")
    frames: int = Field(default=0, description="joint states published during the motion (on end)")


class TouchRequest(Message):
    """A caress on the robot's head tactile sensor, asked of the body by the third agent."""

    duration_s: float = Field(default=0.5, gt=0, le=10)


class CameraRequest(Message):
    width: int = Field(default=160, gt=0, le=1280)
    height: int = Field(default=120, gt=0, le=960)


# --------------------------------------------------------------------------- teacher

class DemoMark(Message):
    """The teacher marks the begin and end of each demonstration on the bus.

    ``learn`` is false for a held-out demonstration: the teacher asks "what is this?" and the
    robot recognises it without learning it (the paper's test phase). It says nothing about
    which action it is.
    """

    demo_id: str
    phase: Literal["begin", "end"]
    stamp: float
    episode: str = "default"
    learn: bool = True


class EpisodeMark(Message):
    """A teaching episode (one fold of the protocol) begins or ends: the robot starts a fresh
    memory at ``begin`` and, at ``end``, shows what it learned (regeneration)."""

    episode: str
    phase: Literal["begin", "end"]
    demos: int = Field(ge=0, description="demonstrations in the episode")


class TeachingProgress(Message):
    """A teacher that holds before the test phase says it has taught an episode's training set."""

    episode: str
    stage: Literal["trained"] = "trained"
    taught: int = Field(ge=0, description="training demonstrations it gave")


class ResumeRequest(Message):
    """Let a teacher that holds (``hold_before_test``) go on with the episode's test phase."""

    episode: str


class EvalLabel(Message):
    """Ground truth of a demonstration; only evaluation reads it, never the learning side."""

    demo_id: str
    action: str
    split: Literal["train", "test", "regenerate"] = "train"


# --------------------------------------------------------------------------- third agent

class Reaction(Message):
    """What the third agent did after seeing the robot's arm move."""

    motion_id: str
    kind: Literal["face", "caress", "none"]
    expression: str = "neutral"


# --------------------------------------------------------------------------- perception

class DemonstrationEvent(Message):
    """A segmented demonstration with its perceived effect: what the memory learns from."""

    demo_id: str
    source: Literal["teacher", "self"]
    episode: str = "default"
    learn: bool = Field(default=True, description="false: recognise only (held out, or the robot's own motion)")
    sequence: NDArray = Field(description="(T, D) float joint angles, rad")
    joints: tuple[str, ...]
    effect: EffectLabel | None = Field(description="recognised effect label, None when unknown")
    confidence: float = Field(ge=0, le=1)
    stamp_begin: float
    stamp_end: float


# --------------------------------------------------------------------------- memory

class RecognitionScore(Message):
    """The paper's score: a demonstration recognised before it is learned (+1 / -1)."""

    demo_id: str
    episode: str = "default"
    predicted: str | None
    effect: str | None
    score: Literal[-1, 0, 1] = Field(description="+1 right, -1 wrong, 0 when the effect is unknown")
    log_likelihood: float | None
    learned: bool
    outcome: str = Field(default="", description="what learning did: new concept, absorbed, ...")


class ConceptState(Message):
    effect: str
    exemplars: int
    prototypes: int


class MemoryState(Message):
    """Published after every change of the memory."""

    demonstrations: int
    wm_size: int
    ltm_size: int
    concepts: tuple[ConceptState, ...]
    c_w: tuple[str, ...] = Field(description="concept (effect) of each exemplar, WM order")
    c_l: tuple[str, ...] = Field(description="concept (effect) of each prototype, LTM order")
    last_event: str
    consolidating: bool


class RegenerationResult(Message):
    """The robot performed a motion generated for ``effect``; did the third agent react so?"""

    episode: str
    effect: str
    command_id: str
    produced: str | None
    success: bool


class EpisodeReport(Message):
    """The memory at the end of an episode, after regeneration: what evaluation reads."""

    episode: str
    demonstrations: int
    wm_size: int
    ltm_size: int
    prototypes_per_effect: dict[str, int]
    prototype_effects: tuple[str, ...] = Field(description="effect of each prototype, row order of distances")
    prototype_distances: NDArray = Field(description="(P, P) symmetric pseudo-distances between prototypes")
    regeneration: tuple[RegenerationResult, ...]


class RecognizeRequest(Message):
    sequence: NDArray


class RecognizeReply(Message):
    effect: str | None
    log_likelihood: float | None


class GenerateRequest(Message):
    effect: EffectLabel


class GenerateReply(Message):
    effect: str
    rate_hz: float
    joints: tuple[str, ...]
    positions: NDArray


class SnapshotReply(Message):
    state: MemoryState
    path: str = Field(description="where the snapshot on disk is")


class ExportRequest(Message):
    """Ask a memory for its concepts (knowledge transfer to another robot)."""

    effects: tuple[EffectLabel, ...] | None = Field(default=None, max_length=256,
                                                    description="concepts to export; default every one")
    sequences: bool = Field(default=False, description="include every element's member sequences (larger; an "
                            "importer otherwise samples pseudo-members from each HMM to retrain it)")


class ExportReply(Message):
    document: dict[str, Any] = Field(description="concept document: format 'cil-concepts', version 1, per concept "
                                     "its prototypes and exemplars as HMM parameters (docs/memory.md#transfer)")
    prototypes_per_effect: dict[str, int] = Field(description="what the document holds, per concept")


class ImportRequest(Message):
    """Merge concepts into a memory: a document, or the namespace of a robot to fetch them from."""

    document: dict[str, Any] | None = Field(default=None, description="a concept document (ExportReply.document)")
    source: Namespace | None = Field(default=None, description="fetch the document from <source>/memory/export")
    effects: tuple[EffectLabel, ...] | None = Field(default=None, max_length=256,
                                                    description="with source: only these concepts")
    sequences: bool = Field(default=False, description="with source: ask for member sequences too")

    @model_validator(mode="after")
    def _one_origin(self) -> "ImportRequest":
        if (self.document is None) == (self.source is None):
            raise ValueError("give exactly one of document and source")
        return self


class ImportReply(Message):
    """What an import merged: concepts added and merged, prototypes per concept before and after."""

    source: str | None = Field(description="namespace the document came from (None: sent in the request)")
    added: tuple[str, ...] = Field(description="concepts the memory did not know")
    merged: tuple[str, ...] = Field(description="concepts both knew, merged with the local ones")
    prototypes_imported: int
    exemplars_imported: int
    duplicates: int = Field(description="elements the memory already held exactly, skipped")
    prototypes_before: dict[str, int]
    prototypes_after: dict[str, int]
    wm_size: int
    ltm_size: int


# --------------------------------------------------------------------------- registry

class Keys:
    """Every topic and service. Suffixes are relative to the namespace."""

    ERRORS: ClassVar = Topic("errors/{agent}", ErrorReport, Delivery.LOSSLESS, 1024,
                             "refused payloads and failed handlers, per agent")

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
    TOUCH: ClassVar = Topic("body/cmd/touch", TouchRequest, Delivery.LOSSLESS, 64,
                            "a caress on the head tactile sensor (third agent)")

    DEMO_MARKS: ClassVar = Topic("teacher/marks", DemoMark, Delivery.LOSSLESS, 1024,
                                 "begin/end of each demonstration")
    EPISODES: ClassVar = Topic("teacher/episodes", EpisodeMark, Delivery.LOSSLESS, 256,
                               "begin/end of each teaching episode (fold)", durable=True)
    TEACHING_PROGRESS: ClassVar = Topic("teacher/progress", TeachingProgress, Delivery.LOSSLESS, 256,
                                        "a holding teacher has taught an episode's training set", durable=True)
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

    SCORES: ClassVar = Topic("memory/scores", RecognitionScore, Delivery.LOSSLESS, 4096,
                             "recognition before learning, +1/-1", durable=True)
    REGENERATION: ClassVar = Topic("memory/regeneration", RegenerationResult, Delivery.LOSSLESS, 1024,
                                   "each regenerated motion and the effect it produced")
    EPISODE_REPORTS: ClassVar = Topic("memory/episodes", EpisodeReport, Delivery.LOSSLESS, 256,
                                      "the memory at the end of each episode", durable=True)
    MEMORY_STATE: ClassVar = Topic("memory/state", MemoryState, Delivery.LATEST, 4,
                                   "WM/LTM sizes and maps after each change")

    AGENT_INFO: ClassVar = Service("agents/{agent}", Empty, AgentInfo, "who an agent is (cil status)")
    CAMERA_SNAPSHOT: ClassVar = Service("body/camera/snap", CameraRequest, CameraFrame,
                                        "one head camera frame on request")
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

    #: liveliness token of each agent (a liveliness key, not a data key)
    LIVELINESS: ClassVar[str] = "agents/{agent}"

    @classmethod
    def topics(cls) -> list[tuple[str, Topic]]:
        return [(n, v) for n, v in vars(cls).items() if isinstance(v, Topic)]

    @classmethod
    def services(cls) -> list[tuple[str, Service]]:
        return [(n, v) for n, v in vars(cls).items() if isinstance(v, Service)]
