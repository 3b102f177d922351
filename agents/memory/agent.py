"""Memory agent: the concept memory on the bus, learning in order, consolidating in the background.

Each demonstration event is first recognised (the paper's +1/-1 score, published), then
learned, strictly in arrival order: the score of training demonstration n is always computed
against the memory that has learned demonstrations 1..n-1, exactly the paper's learning curve
and the offline experiment's, however long a consolidation takes. Learning and consolidation
(clustering a concept's HMMs) run on the ``learn`` lane on a copy of the memory, while the loop
answers other agents' requests (``memory/recognize``, ``memory/generate``) at once from the last
settled memory; the learned state replaces it only when the work is done.

Held-out demonstrations (``learn = false``) are recognised once everything before them is
learned, as the offline experiment classifies its test fold with the final memory.

Episodes (folds): at ``begin`` the memory starts afresh; at ``end`` the robot regenerates a
motion for each concept, performs it, and sees whether the third agent reacts with that effect;
then it publishes an ``EpisodeReport``. Marks and demonstrations travel on different keys, so
their order on arrival is not guaranteed (a replayed recording sends them back to back): the
intake (``agents/memory/intake.py``, pure) puts them back in the teacher's order and lets each
demonstration be learned once; this shell times its waits (``episode_begin_wait_s``,
``episode_end_wait_s``). After every change the memory is saved atomically.
"""

from __future__ import annotations

import asyncio
import functools
import json
import time
import zlib
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from cil.agents.memory._input import as_sequence
from cil.agents.memory.intake import Demonstration, Intake, Mark, Step
from cil.agents.memory.ledger import Ledger
from cil.agents.memory.params import PRESETS, MemoryParams
from cil.agents.memory.results import ConsolidationResult
from cil.runtime.agent import Agent
from cil.runtime.bus import RequestError
from cil.behaviours.ids import opaque_ids
from cil.messages import (ConceptState, DemonstrationEvent, EpisodeMark, EpisodeReport, ExportReply, ExportRequest,
                          GenerateReply, GenerateRequest, ImportReply, ImportRequest, JointTrajectoryCommand, Keys,
                          MemoryState, RecognitionScore, RecognizeReply, RecognizeRequest, RegenerationResult,
                          SnapshotReply)
from cil.runtime.schemas import Empty
from cil.runtime.wire import NDArray

if TYPE_CHECKING:  # the core (numpy, its kernels) and Rerun are imported by setup, not with the class
    from cil.agents.memory.memory import ConceptMemory

_COMMAND_ID_STREAM = 15  # seeds the regeneration command ids apart from the memory's own draws


class MemoryAgentParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    preset: str = Field(default="default", description="named base of `memory`: 'default', 'joint_angles' "
                        "(MemoryParams.joint_angles()) or 'paper' (MemoryParams.paper()); fields given in `memory` "
                        "override it")
    memory: MemoryParams = Field(default_factory=MemoryParams)
    seed: int = Field(default=0, ge=0, description="seed of each episode's memory (as cil experiment)")
    snapshot: Path = Field(default=Path("memory"), description="snapshot folder, saved after each change; "
                           "relative: the run folder")
    restore: bool = Field(default=True, description="load the snapshot at start when it exists")
    rate_hz: float = Field(default=50.0, gt=0, description="rate of generated motions")
    regenerate: bool = Field(default=True, description="perform each concept at the end of an episode")
    regeneration_timeout_s: float = Field(default=30.0, gt=0)
    min_frames: int = Field(default=5, ge=1, description="shorter sequences are refused (0.1 s at 50 Hz)")
    max_frames: int = Field(default=5000, ge=1, description="longer sequences are refused (100 s at 50 Hz)")
    max_dims: int = Field(default=16, ge=1, description="sequences with more columns are refused")
    transfer_timeout_s: float = Field(default=30.0, gt=0, description="wait for another robot's export")
    consolidation_delay_s: float = Field(
        default=0.0, ge=0, le=60, description="test hook: every consolidation takes this much longer (a slow "
        "machine); scores and replies must not change")

    @model_validator(mode="before")
    @classmethod
    def _apply_preset(cls, data: object) -> object:
        """`memory` = the preset's parameters with the fields given explicitly on top."""
        if not isinstance(data, dict):
            return data
        name = data.get("preset", "default")
        if name not in PRESETS:
            raise ValueError(f"preset: unknown memory preset {name!r}; use one of {sorted(PRESETS)}")
        given = data.get("memory", {})
        if isinstance(given, MemoryParams):
            given = given.model_dump(exclude_unset=True)
        if not isinstance(given, dict):
            return data  # the field's own validation names the problem
        return {**data, "memory": {**PRESETS[name]().model_dump(), **given}}
    episode_end_wait_s: float = Field(default=60.0, gt=0, description="an episode's end waits this long for "
                                      "demonstrations it announced that have not arrived, then ends anyway")
    episode_begin_wait_s: float = Field(default=1.0, gt=0, description="the first demonstration of an episode "
                                        "whose begin has not arrived waits this long for it (a teacher that does "
                                        "not announce episodes pays it once)")


@dataclass
class _Job:
    """A request answered in order with learning (an export sees every demonstration received
    before it, an import merges after them); ``done`` gets the reply."""

    run: Callable[[], Awaitable[Any]]
    done: asyncio.Future
    changes_memory: bool


class MemoryAgent(Agent):
    Params = MemoryAgentParams
    publishes = (Keys.SCORES, Keys.MEMORY_STATE, Keys.EPISODE_REPORTS, Keys.REGENERATION, Keys.JOINT_TRAJECTORY)
    subscribes = (Keys.DEMONSTRATIONS, Keys.EPISODES)
    serves = (Keys.RECOGNIZE, Keys.GENERATE, Keys.SNAPSHOT, Keys.MEMORY_EXPORT, Keys.MEMORY_IMPORT, Keys.MEMORY_LEARN)
    calls = (Keys.MEMORY_EXPORT,)  # another robot's, to import from it
    lanes = ("learn", "recognize")  # recognition answers while a consolidation runs
    imports = ("cil.agents.memory.memory", "cil.agents.memory.snapshots")  # the core: with setup
    params: MemoryAgentParams

    async def setup(self) -> None:
        from cil.agents.memory.memory import ConceptMemory
        from cil.agents.memory.snapshots import SnapshotStore

        p = self.params
        folder = p.snapshot if p.snapshot.is_absolute() else Path(self.context.run_dir) / p.snapshot
        self.snapshots = SnapshotStore(folder)
        #: a new memory for each episode (the same seed: an episode's memory does not depend on the last)
        self.fresh_memory = functools.partial(ConceptMemory, p.memory, seed=p.seed)
        self.memory = self.fresh_memory()
        self.viz: ModuleType | None = None  # what shows the memory in Rerun, in a run that logs
        if self.rerun is not None:
            from cil.agents.memory import viz

            self.viz = viz
        #: every demonstration processed and the score it got, and the episode marks done: a
        #: demonstration sent again (a restarted perception, history recovered after our own
        #: restart) is answered, not learned twice. Append-only, beside the snapshots.
        self.ledger = Ledger(self.snapshots.folder / "ledger.jsonl")
        #: memory/learn requests waiting for their demonstration to be learned and saved, by id
        self.acks: dict[str, list[asyncio.Future[RecognitionScore]]] = {}
        self.saving: str | None = None  # processed, in the ledger, its snapshot not yet written
        self.episode = "default"
        self.demonstrations = 0
        self.last_event = "started"
        self.consolidating = False
        self.step = 0  # demonstrations scored by this agent: the Rerun timeline
        self.joints: tuple[str, ...] = ()  # names of the sequences' columns, from the demonstrations
        if p.restore and self.snapshots.exists():
            await self.offload(self._restore, lane="learn")
        else:
            await self.offload(self.ledger.load, 0, lane="learn")
        #: what the learner does next, in the teacher's order, each demonstration once
        self.intake: Intake[_Job] = Intake(self.ledger, self.ledger.marks, self.episode)
        self.work: asyncio.Queue[Demonstration | Mark | _Job] = asyncio.Queue()
        self._self_motions: dict[str, asyncio.Future[DemonstrationEvent]] = {}
        self.bus.subscribe(Keys.DEMONSTRATIONS, self._on_demonstration)
        self.bus.subscribe(Keys.EPISODES, self._on_episode)
        self.bus.serve(Keys.RECOGNIZE, self._recognize_request)
        self.bus.serve(Keys.GENERATE, self._generate_request)
        self.bus.serve(Keys.SNAPSHOT, self._snapshot_request)
        self.bus.serve(Keys.MEMORY_EXPORT, self._export_request)
        self.bus.serve(Keys.MEMORY_IMPORT, self._import_request)
        self.bus.serve(Keys.MEMORY_LEARN, self._learn_request)

    async def teardown(self) -> None:
        await self.offload(self.ledger.close, lane="learn")

    # ---- arrivals (the loop): queue in order; recognised and learned by the learner
    def _sequence(self, array: NDArray) -> np.ndarray:
        """The sequence of a message, decoded once (read-only, what the memory takes without
        copying), or ValueError saying which limit it breaks."""
        p = self.params
        shape = tuple(array.shape)
        if len(shape) != 2 or not p.min_frames <= shape[0] <= p.max_frames or not 1 <= shape[1] <= p.max_dims:
            raise ValueError(f"sequence shape {list(shape)}: need (T, D) with {p.min_frames} <= T <= {p.max_frames} "
                             f"and 1 <= D <= {p.max_dims} (params min_frames, max_frames, max_dims)")
        return as_sequence(array.to_numpy(), self.memory.n_dims, "sequence")

    async def _on_demonstration(self, event: DemonstrationEvent) -> None:
        x = self._sequence(event.sequence)  # refuse a bad one now, on the error key, before queueing it
        if event.source == "self":
            waiter = self._self_motions.pop(event.demo_id, None)
            if waiter is not None and not waiter.done():
                waiter.set_result(event)
            return
        self.joints = self.joints or tuple(event.joints)
        step = self.intake.demonstration(event, x)
        self._apply(step)
        if step.repeat is not None:  # processed before: the same answer
            recorded = RecognitionScore.model_validate(
                await self.offload(self.ledger.score, step.repeat, lane="recognize"))
            self.bus.publish(Keys.SCORES, recorded)
            if step.repeat != self.saving:  # else the learner acknowledges it once saved
                self._acknowledge(step.repeat, recorded)

    async def _on_episode(self, mark: EpisodeMark) -> None:
        self._apply(self.intake.episode(mark))

    def _begin_overdue(self, episode: str) -> None:
        self._apply(self.intake.begin_overdue(episode))

    def _end_overdue(self, mark: EpisodeMark) -> None:
        missing = self.intake.missing(mark)
        if missing:
            self.log.warning("episode %s ends without %d of its %d demonstrations (episode_end_wait_s = %s)",
                             mark.episode, missing, mark.demos, self.params.episode_end_wait_s)
        self._apply(self.intake.end_overdue(mark))

    def _apply(self, step: Step[_Job]) -> None:
        """Queue what the intake lets through, in its order, and start the waits it asks for."""
        for item in step.work:
            self.work.put_nowait(item)
        loop = asyncio.get_running_loop()
        for episode in step.wait_begin:
            loop.call_later(self.params.episode_begin_wait_s, self._begin_overdue, episode)
        for mark in step.wait_end:
            loop.call_later(self.params.episode_end_wait_s, self._end_overdue, mark)

    async def _score(self, event: DemonstrationEvent, x: np.ndarray, learned: bool) -> RecognitionScore:
        """Recognise ``event`` with the memory as it stands after everything queued before it."""
        rec = await self.offload(self.memory.recognize, x, lane="recognize")
        score = 0 if event.effect is None else (1 if rec.effect == event.effect else -1)
        message = RecognitionScore(
            demo_id=event.demo_id, episode=event.episode, predicted=rec.effect, effect=event.effect, score=score,
            log_likelihood=rec.log_likelihood if np.isfinite(rec.log_likelihood) else None, learned=learned)
        self.bus.publish(Keys.SCORES, message)
        self.step += 1
        if self.viz is not None:
            self.observe(self.viz.log_score, self.rerun, self.step, message)
        return message

    # ---- the learner (one task, strictly in order)
    async def run(self) -> None:
        while True:
            item = await self.work.get()
            processed: RecognitionScore | None = None
            if isinstance(item, Demonstration) and item.event.learn:
                processed = await self._score(item.event, item.x, learned=item.event.effect is not None)
                await self._learn(item.event, item.x)
            elif isinstance(item, Demonstration):
                processed = await self._score(item.event, item.x, learned=False)
            if processed is not None:
                self.saving = processed.demo_id
                await self._done(processed.demo_id, processed)
            elif isinstance(item, _Job):
                await self._answer(item)
                if not item.changes_memory:
                    continue
            else:
                if item.mark.phase == "begin":
                    await self._begin_episode(item.mark)
                else:
                    await self._end_episode(item.mark)
                await self.offload(self.ledger.add_mark, f"{item.mark.episode}:{item.mark.phase}", lane="learn")
            await self._save()
            if processed is not None:
                self.saving = None
                self._acknowledge(processed.demo_id, processed)

    async def _learn_request(self, event: DemonstrationEvent) -> RecognitionScore:
        """memory/learn: a demonstration handed over with an answer, for clients that must know it
        arrived. It joins the same queue as the topic's; the reply comes once it is learned and the
        memory saved. Idempotent by ``demo_id``: a retry (or a copy that also came on the topic)
        waits for the same learning or gets the recorded score, and is never learned twice."""
        if event.source != "teacher":
            raise ValueError("memory/learn takes demonstrations to learn (source 'teacher'); the robot's own "
                             "motions come on perception/demonstrations")
        done: asyncio.Future[RecognitionScore] = asyncio.get_running_loop().create_future()
        self.acks.setdefault(event.demo_id, []).append(done)
        try:
            await self._on_demonstration(event)  # refuses a bad one (an error reply), queues a new one
            return await done
        finally:
            waiting = self.acks.get(event.demo_id, [])
            if done in waiting:
                waiting.remove(done)
            if not waiting:
                self.acks.pop(event.demo_id, None)

    def _acknowledge(self, demo_id: str, score: RecognitionScore) -> None:
        for done in self.acks.pop(demo_id, []):
            if not done.done():
                done.set_result(score)

    async def _done(self, demo_id: str, score: RecognitionScore) -> None:
        await self.offload(self.ledger.add_score, demo_id, score.__pydantic_serializer__.to_json(score), lane="learn")
        self.intake.processed(demo_id)

    async def _learn(self, event: DemonstrationEvent, x: np.ndarray) -> None:
        if event.effect is None:
            self.last_event = f"{event.demo_id}: effect unknown, not learned"
            self._publish_state()
            return
        learner = self.memory.copy()
        try:
            result = await self.offload(learner.observe, x, event.effect, consolidate=False, lane="learn")
        except ValueError as exc:
            self.bus.report_error(Keys.DEMONSTRATIONS.key(self.bus.namespace), f"{event.demo_id}: {exc}")
            return
        self.memory = learner
        self.demonstrations += 1
        self.last_event = f"{event.demo_id}: {result.outcome} ({event.effect})"
        # exactly where observe() itself would cluster: a new exemplar took WM past Num_th
        if result.outcome == "new_exemplar" and learner.needs_consolidation(event.effect):
            self.consolidating = True
            self._publish_state()
            consolidator = learner.copy()
            outcome = await self.offload(self._consolidate, consolidator, event.effect, lane="learn")
            self.memory = consolidator
            self.consolidating = False
            formed = len(outcome.formed) if outcome is not None else 0
            self.last_event += f"; consolidated {event.effect}: {formed} cluster(s) formed"
            if self.viz is not None:
                distances = await self.offload(self.memory.prototype_distances, lane="learn")
                self.observe(self.viz.log_protosymbols, self.rerun, self.step, distances.effects, distances.distances,
                             list(self.memory.effects))
        self._publish_state()

    def _consolidate(self, memory: ConceptMemory, effect: str) -> ConsolidationResult | None:
        """On the learn lane: cluster ``effect``'s models (after the test hook's delay, if set)."""
        time.sleep(self.params.consolidation_delay_s)
        return memory.consolidate(effect)

    async def _answer(self, job: _Job) -> None:
        try:
            result = await job.run()
        except ValueError as exc:
            if not job.done.done():  # the requester may have given up waiting
                job.done.set_exception(exc)
            return
        if not job.done.done():
            job.done.set_result(result)

    async def _in_order(self, run: Callable[[], Awaitable[Any]], changes_memory: bool) -> Any:
        done = asyncio.get_running_loop().create_future()
        self._apply(self.intake.job(_Job(run, done, changes_memory)))  # after what arrived before it
        return await done

    async def _import(self, document: dict, source: str | None) -> ImportReply:
        learner = self.memory.copy()
        result = await self.offload(learner.import_concepts, json.dumps(document), joints=self.joints or None,
                                    lane="learn")
        self.memory = learner
        self.joints = self.joints or tuple(document.get("joints") or ())  # a robot taught nothing yet
        self.last_event = f"imported from {source or 'a document'}: added {list(result.added)}, merged " \
                          f"{list(result.merged)}"
        self.log.info("%s", self.last_event)
        self._publish_state()
        return ImportReply(source=source, added=result.added, merged=result.merged,
                           prototypes_imported=result.prototypes_imported, exemplars_imported=result.exemplars_imported,
                           duplicates=result.duplicates, prototypes_before=result.prototypes_before,
                           prototypes_after=result.prototypes_after, wm_size=self.memory.wm_size,
                           ltm_size=self.memory.ltm_size)

    async def _begin_episode(self, mark: EpisodeMark) -> None:
        if mark.episode == self.episode and self.demonstrations:
            return  # restored mid-episode: carry on with what was learned
        self.memory = self.fresh_memory()
        self.episode, self.demonstrations = mark.episode, 0
        self.last_event = f"episode {mark.episode} begins"
        self._publish_state()

    async def _end_episode(self, mark: EpisodeMark) -> None:
        results = []
        if self.params.regenerate:
            effects = self.memory.effects
            rng = np.random.default_rng([self.params.seed, _COMMAND_ID_STREAM, zlib.crc32(mark.episode.encode())])
            for effect, command_id in zip(effects, opaque_ids(rng, len(effects))):
                results.append(await self._regenerate(mark.episode, effect, command_id))
        if self.viz is not None:
            await self._log_prototype_motions(mark.episode)
        distances = await self.offload(self.memory.prototype_distances, lane="learn")
        self.bus.publish(Keys.EPISODE_REPORTS, EpisodeReport(
            episode=mark.episode, demonstrations=self.demonstrations, wm_size=self.memory.wm_size,
            ltm_size=self.memory.ltm_size, prototypes_per_effect=self.memory.prototypes_per_effect(),
            prototype_effects=distances.effects, prototype_distances=NDArray.from_numpy(distances.distances),
            regeneration=tuple(results)))
        await self.offload(self.memory.save, self.snapshots.folder.with_name(f"memory-{mark.episode}.npz"),
                           lane="learn")
        self.last_event = f"episode {mark.episode} ends"
        self._publish_state()

    async def _log_prototype_motions(self, episode: str) -> None:
        """Show in Rerun the motion every prototype of the episode's memory generates."""
        for effect, count in self.memory.prototypes_per_effect().items():
            for k in range(count):
                motion = await self.offload(self.memory.generate, effect, k, lane="learn")
                self.observe(self.viz.log_generated, self.rerun, f"memory/prototypes/{episode}/{effect}/p{k}",
                             self.joints, motion, self.params.rate_hz)

    async def _regenerate(self, episode: str, effect: str, command_id: str) -> RegenerationResult:
        """Perform a motion generated for ``effect`` under the opaque ``command_id`` (drawn from
        the seed and the episode: the same ids if a restarted memory performs them again); the
        reaction it gets is what it produced."""
        motion = await self.offload(self.memory.generate, effect, lane="learn")
        if self.viz is not None:
            self.observe(self.viz.log_generated, self.rerun, f"memory/generated/{effect}", self.joints, motion,
                         self.params.rate_hz)
        seen = asyncio.get_running_loop().create_future()
        self._self_motions[command_id] = seen
        self.bus.publish(Keys.JOINT_TRAJECTORY, JointTrajectoryCommand(
            command_id=command_id, rate_hz=self.params.rate_hz, names=self.joints, by="robot", sender=self.name,
            positions=NDArray.from_numpy(np.asarray(motion, dtype=np.float64))))
        try:
            event = await asyncio.wait_for(seen, self.params.regeneration_timeout_s)
            produced = event.effect
        except TimeoutError:
            self._self_motions.pop(command_id, None)
            produced = None
        result = RegenerationResult(episode=episode, effect=effect, command_id=command_id, produced=produced,
                                    success=produced == effect)
        self.bus.publish(Keys.REGENERATION, result)
        return result

    # ---- state, persistence
    def state(self) -> MemoryState:
        m = self.memory
        wm, ltm = m.exemplars_per_effect(), m.prototypes_per_effect()
        return MemoryState(
            demonstrations=self.demonstrations, wm_size=m.wm_size, ltm_size=m.ltm_size,
            concepts=tuple(ConceptState(effect=e, exemplars=wm[e], prototypes=ltm[e]) for e in m.effects),
            c_w=m.exemplar_concepts(), c_l=m.prototype_concepts(), last_event=self.last_event,
            consolidating=self.consolidating)

    def _publish_state(self) -> None:
        state = self.state()
        self.bus.publish(Keys.MEMORY_STATE, state)
        if self.viz is not None:
            self.observe(self.viz.log_state, self.rerun, self.step, state, list(self.memory.effects))

    async def _save(self) -> None:
        memory, state = self.memory, {"episode": self.episode, "demonstrations": self.demonstrations,
                                      "joints": list(self.joints)}
        # on the learn lane, after every ledger append queued before it: the size it records
        # covers exactly the demonstrations this memory has learned
        await self.offload(lambda: self.snapshots.write(memory, {**state, "ledger_bytes": self.ledger.size}),
                           lane="learn")

    def _restore(self) -> None:
        self.memory, state = self.snapshots.read()
        self.episode, self.demonstrations = state["episode"], int(state["demonstrations"])
        self.joints = tuple(state["joints"])
        if "processed" in state:  # a snapshot from before the ledger: its bookkeeping moves into one
            self.ledger.load(0)
            for demo_id, score in state["processed"].items():
                self.ledger.add_score(demo_id, json.dumps(score).encode())
            for mark in state["marks_done"]:
                self.ledger.add_mark(mark)
        else:
            self.ledger.load(int(state["ledger_bytes"]))
        self.last_event = f"restored {self.snapshots.current()}: episode {self.episode}"
        self.log.info("%s", self.last_event)

    # ---- requests
    async def _recognize_request(self, request: RecognizeRequest) -> RecognizeReply:
        rec = await self.offload(self.memory.recognize, self._sequence(request.sequence), lane="recognize")
        return RecognizeReply(effect=rec.effect,
                              log_likelihood=rec.log_likelihood if np.isfinite(rec.log_likelihood) else None)

    async def _generate_request(self, request: GenerateRequest) -> GenerateReply:
        motion = await self.offload(self.memory.generate, request.effect, lane="recognize")
        return GenerateReply(effect=request.effect, rate_hz=self.params.rate_hz, joints=self.joints,
                             positions=NDArray.from_numpy(np.asarray(motion, dtype=np.float64)))

    async def _export_request(self, request: ExportRequest) -> ExportReply:
        """The concepts as learned from every demonstration received before the request."""

        async def export() -> ExportReply:
            memory = self.memory
            document = await self.offload(memory.export_concepts, request.effects, joints=self.joints or None,
                                          include_sequences=request.sequences, lane="learn")
            counts = memory.prototypes_per_effect()
            return ExportReply(document=document,
                               prototypes_per_effect={c["effect"]: counts[c["effect"]] for c in document["concepts"]})

        return await self._in_order(export, changes_memory=False)

    async def _import_request(self, request: ImportRequest) -> ImportReply:
        """Merge a document, or another robot's concepts fetched from its memory, in order with learning."""
        document = request.document
        if request.source is not None:
            if request.source == self.bus.namespace:
                raise ValueError(f"source {request.source!r} is this robot's own namespace")
            try:
                exported = await self.bus.request(Keys.MEMORY_EXPORT, ExportRequest(
                    effects=request.effects, sequences=request.sequences), namespace=request.source,
                    timeout=self.params.transfer_timeout_s)
            except RequestError as exc:
                raise ValueError(f"cannot fetch concepts from {request.source!r}: {exc}") from exc
            document = exported.document
        return await self._in_order(lambda: self._import(document, request.source), changes_memory=True)

    async def _snapshot_request(self, _: Empty) -> SnapshotReply:
        await self._save()
        return SnapshotReply(state=self.state(), path=str(self.snapshots.current()))
