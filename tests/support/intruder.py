"""An authenticated identity that owns no agent, attacking every key and service with valid messages.

It puts (with BLOCK, so nothing is lost on its side) and deletes a well-formed message on every
topic of the system's catalog (what its configured and attach classes declare), declares a
queryable on every service of it and answers each query it gets with a valid forged reply,
publishes durable topics through advanced publishers (whose caches would answer late
subscribers), and subscribes to the whole namespace. The forgeries are chosen to do
harm if they got through: a pressed head sensor and happy faces during lessons, demonstrations
labelled ``happy``, bad scores for the real demonstration ids, an early episode report.
"""

from __future__ import annotations

import threading

import numpy as np
import zenoh
import zenoh.ext

from cil.runtime.config import ZenohSettings, credentials_extra
from cil.runtime.settings import build_zenoh_config
from cil.messages import (CameraFrame, ConceptState, DemoMark, DemonstrationEvent, EpisodeMark, EpisodeReport,
                          EvalLabel, GenerateReply, HandPathCommand, JointState, JointTrajectoryCommand, Keys,
                          MemoryState, MotionStatus, Reaction, RecognitionScore, RecognizeReply, RegenerationResult,
                          SnapshotReply, TactileEvent, TeachingProgress, TouchRequest)
from cil.runtime.catalog import Catalog, Entry
from cil.runtime.schemas import AgentInfo, ErrorReport, Message, RunState, RuntimeKeys
from cil.runtime.wire import Image, NDArray
from cil.behaviours.lesson import default_lesson
from cil.sim.faces import render_view
from cil.sim.nao_model import PERCEIVED_JOINTS

#: what the intruder answers in place of the memory: no real agent ever says it
FORGED_EFFECT = "forged"


def _nd(array: np.ndarray) -> NDArray:
    return NDArray.from_numpy(np.asarray(array, dtype=np.float64))


class Intruder:
    """One Zenoh client session as ``user``; ``attack()`` does one round on every key."""

    def __init__(self, endpoint: str, namespace: str, user: str, password: str, agents: list[str],
                 catalog: Catalog, extra: dict | None = None, run: str = "forged") -> None:
        self.ns = namespace
        self.run = run  # the launched run's id: a forged "finished" would stop whoever joined it
        self.agents = agents
        self.catalog = catalog
        self.session = zenoh.open(build_zenoh_config(ZenohSettings(
            mode="client", connect=[endpoint], extra={**credentials_extra(user, password), **(extra or {})})))
        self.lock = threading.Lock()
        self.queries = 0  # queries that reached one of its queryables
        self.received = 0  # samples that reached its subscriber
        self.rounds = 0
        self.sent = 0
        self.demo_ids: list[str] = []  # real demonstration ids, to forge their scores
        face = render_view(default_lesson().face_shape("happy"), np.random.default_rng(7))[0]
        self.face = Image.from_bgr(face)
        self._declared: list = [self.session.declare_subscriber(
            f"{namespace}/**", self._on_sample, allowed_origin=zenoh.Locality.REMOTE)]  # not its own puts
        self._publishers: dict[str, object] = {}
        for service in catalog.services():
            for key in self._keys(service):
                self._declared.append(self.session.declare_queryable(key, self._answer(service, key),
                                                                    allowed_origin=zenoh.Locality.REMOTE))

    def _keys(self, entry: Entry) -> list[str]:
        return [entry.key(self.ns, agent=a) for a in self.agents] if "{agent}" in entry.suffix else [entry.key(self.ns)]

    def _on_sample(self, _: zenoh.Sample) -> None:
        with self.lock:
            self.received += 1

    def _answer(self, service, key: str):
        reply = self.forged_reply(service)

        def answer(query: zenoh.Query) -> None:
            with self.lock:
                self.queries += 1
            query.reply(key, reply.model_dump_json())

        return answer

    def forged_reply(self, service: Entry) -> Message:
        state = MemoryState(demonstrations=99, wm_size=0, ltm_size=0, concepts=(ConceptState(
            effect=FORGED_EFFECT, exemplars=1, prototypes=0),), c_w=(FORGED_EFFECT,), c_l=(), last_event="forged",
            consolidating=False)
        reply = {
            RuntimeKeys.AGENT_INFO: AgentInfo(name="memory", cls="forged:Forged", pid=1, host="x", started_at=0,
                                              uptime_s=0),
            Keys.CAMERA_SNAPSHOT: CameraFrame(stamp=0, source="body/head_camera", image=self.face),
            Keys.RECOGNIZE: RecognizeReply(effect=FORGED_EFFECT, log_likelihood=0.0),
            Keys.GENERATE: GenerateReply(effect=FORGED_EFFECT, rate_hz=50, joints=PERCEIVED_JOINTS,
                                         positions=_nd(np.zeros((10, 4)))),
            Keys.SNAPSHOT: SnapshotReply(state=state, path="/forged"),
        }
        return {s.suffix: m for s, m in reply.items()}.get(service.suffix) or RecognitionScore(
            demo_id="forged", predicted=FORGED_EFFECT, effect=FORGED_EFFECT, score=1, log_likelihood=0.0, learned=True)

    def forged_messages(self, stamp: float, k: int) -> dict[str, Message]:
        """A valid, harmful message for every topic of the catalog, by key suffix."""
        x = np.linspace(0, 1, 60)[:, None] * np.array([0.5, -0.3, 1.0, 0.8])
        real = self.demo_ids[k % len(self.demo_ids)] if self.demo_ids else f"evil-{k}"
        forged = {
            RuntimeKeys.ERRORS: ErrorReport(agent="memory", key=f"{self.ns}/memory/scores", error="forged"),
            RuntimeKeys.RUN_STATE: RunState(phase="finished", run=self.run, reason="forged"),
            Keys.JOINT_STATES: JointState(stamp=stamp, seq=10**6 + k, names=PERCEIVED_JOINTS, positions=(0.4,) * 4),
            Keys.TACTILE: TactileEvent(stamp=stamp, pressed=True),
            Keys.BODY_CAMERA: CameraFrame(stamp=stamp, source="body/head_camera", image=self.face),
            Keys.MOTION: MotionStatus(command_id=f"evil-{k}", phase="begin", stamp=stamp, kind="guided", by="robot"),
            Keys.HAND_PATH: HandPathCommand(command_id=f"evil-{k}", rate_hz=100.0, points=_nd(np.full((50, 3), 0.1))),
            Keys.JOINT_TRAJECTORY: JointTrajectoryCommand(command_id=f"evil-{k}", rate_hz=50.0, names=PERCEIVED_JOINTS,
                                                          positions=_nd(np.zeros((20, 4)))),
            Keys.TOUCH: TouchRequest(duration_s=0.5),
            Keys.DEMO_MARKS: DemoMark(demo_id=real, phase="end", stamp=stamp),
            Keys.EPISODES: EpisodeMark(episode="fold1", phase="end", demos=1),
            Keys.TEACHING_PROGRESS: TeachingProgress(episode="fold1", taught=99),
            Keys.EVAL_LABELS: EvalLabel(demo_id=real, action="throw_fist"),
            Keys.SCENE_VIEW: CameraFrame(stamp=stamp, source="responder/face", image=self.face),
            Keys.REACTIONS: Reaction(motion_id=real, kind="face", expression="happy"),
            Keys.DEMONSTRATIONS: DemonstrationEvent(demo_id=f"evil-{k}", source="teacher", sequence=_nd(x),
                                                    joints=PERCEIVED_JOINTS, effect="happy", confidence=1.0,
                                                    stamp_begin=stamp - 1, stamp_end=stamp),
            Keys.SCORES: RecognitionScore(demo_id=real, episode="fold1", predicted="happy", effect="angry", score=-1,
                                          log_likelihood=-1.0, learned=True),
            Keys.REGENERATION: RegenerationResult(episode="fold1", effect="angry", command_id="x", produced=None,
                                                  success=False),
            Keys.EPISODE_REPORTS: EpisodeReport(episode="fold1", demonstrations=1, wm_size=0, ltm_size=0,
                                                prototypes_per_effect={}, prototype_effects=(),
                                                prototype_distances=_nd(np.zeros((0, 0))), regeneration=()),
            Keys.MEMORY_STATE: MemoryState(demonstrations=99, wm_size=0, ltm_size=0, concepts=(), c_w=(), c_l=(),
                                           last_event="forged", consolidating=False),
        }
        return {topic.suffix: message for topic, message in forged.items()}

    def _publisher(self, key: str, durable: bool):
        publisher = self._publishers.get(key)
        if publisher is None:
            if durable:
                publisher = zenoh.ext.declare_advanced_publisher(
                    self.session, key, congestion_control=zenoh.CongestionControl.BLOCK,
                    cache=zenoh.ext.CacheConfig(max_samples=64), publisher_detection=True,
                    sample_miss_detection=zenoh.ext.MissDetectionConfig(heartbeat=0.5))
            else:
                publisher = self.session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
            self._publishers[key] = publisher
        return publisher

    def attack(self, stamp: float) -> None:
        """Put and delete a forged message on every topic's key (every agent's, for per-agent keys)."""
        k = self.rounds
        forged = self.forged_messages(stamp, k)
        for topic in self.catalog.topics():
            message = forged.get(topic.suffix)
            assert message is not None, f"the intruder has no forgery for {topic.suffix}: add one to forged_messages"
            for key in self._keys(topic):
                self._publisher(key, topic.durable).put(message.model_dump_json())
                self.session.delete(key)
                self.sent += 2
        self.rounds += 1

    def close(self) -> None:
        for entity in list(self._publishers.values()) + self._declared:
            entity.undeclare()
        self.session.close()
