"""The recorder: every sample of a namespace's keys into one MCAP file, nothing lost on lossless keys.

Each subscription hands its samples to a Zenoh FIFO channel (Rust side, no Python on Zenoh's
threads); one writer thread drains the channels and writes MCAP records in batches, registering
a channel (with the topic's JSON Schema) the first time a key is seen. One Python thread doing
all the work matters: measured with benchmarks/record.py, a Python callback on Zenoh's thread
plus a writer thread fought over the GIL and recorded 3-8x fewer messages per second. When the
writer falls behind, a full FIFO makes Zenoh wait, which backs up into the publishers
(congestion control BLOCK): lossless keys are never dropped. Samples of droppable keys (camera
streams) that are already ``drop_lag_s`` old when the writer reaches them are dropped and counted.

Durable topics are recorded through the bus's durable subscriber (``runtime.durable``: a catch-up
of the publishers' caches, then live, per publisher in order), so a recorder that joins a running
system also records what their publishers still hold. Those keys are few and slow (events, not
streams): their samples do cross Python on a zenoh-python thread, into a bounded queue.

A channel's schema and policy come from the recorder's catalog (``runtime.catalog``): seeded with
the configured classes' when the launcher records, and grown live, from the writer thread, by
asking each agent whose liveliness token appears for its info (``runtime.graph``), one that
attaches after the recording started too. A key nobody has declared yet waits, its samples held
in order, up to ``SCHEMA_WAIT_S`` for a declaration (an agent may publish in its setup, before its
token is up: its first unknown key also asks every agent at once); after that it is recorded
without a schema. A key that turns out durable is left to its own durable subscriber, declared
then, whose catch-up brings the held samples back from the publishers' caches.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from cil.runtime.bag.channels import (MESSAGE_ENCODING, METADATA_LOSS, METADATA_RUN, SCHEMA_ENCODING, ChannelFacts,
                                      schema_record)
from cil.runtime.bag.mcapio import COMPRESSION, BagWriter
from cil.runtime.catalog import Catalog, Entry, relative_key
from cil.runtime.config import RecordSettings
from cil.runtime.durable import DurableSubscriber
from cil.runtime.graph import ask_infos, decode_info
from cil.runtime.schemas import RuntimeKeys

log = logging.getLogger("cil.record")

_BATCH = 4096  # samples taken from one channel before the others get their turn
_IDLE_SLEEP_S = 0.002  # every channel empty: look again this much later
_STOP_GRACE_S = 2.0  # after stop, keep writing what still arrives for at most this long
_FULL_RECHECK_S = 0.05  # a durable subscriber waiting for room looks for undeclare this often
#: how long the samples of a key nobody has declared yet wait for a declaration before they are
#: recorded without a schema
SCHEMA_WAIT_S = 3.0
_INFO_TIMEOUT_S = 5.0  # an info query's own timeout


class Holding:
    """Samples of keys with no declaration yet, per key in arrival order, until one is declared or
    ``wait_s`` has passed since the key's first sample. Pure (the writer thread's)."""

    def __init__(self, wait_s: float) -> None:
        self.wait_s = wait_s
        self._held: dict[str, list] = {}
        self._since: dict[str, float] = {}

    def __contains__(self, key: str) -> bool:
        return key in self._held

    def __len__(self) -> int:
        return sum(map(len, self._held.values()))

    def hold(self, key: str, item: object, now: float) -> None:
        self._since.setdefault(key, now)
        self._held.setdefault(key, []).append(item)

    def due(self, now: float, declared: Callable[[str], bool]) -> list[tuple[str, list]]:
        """The keys whose wait is over, ``declared(key)`` now or its time up, with their samples in order."""
        ready = [key for key in self._held if declared(key) or now - self._since[key] >= self.wait_s]
        return [(key, self._pop(key)) for key in ready]

    def all(self) -> list[tuple[str, list]]:
        return [(key, self._pop(key)) for key in list(self._held)]

    def _pop(self, key: str) -> list:
        del self._since[key]
        return self._held.pop(key)


class _DurableChannel:
    """A durable key's subscriber behind the ``try_recv`` the write loop drains. A full queue makes
    the subscriber's thread wait (back-pressure, like a FIFO channel) until it is undeclared."""

    def __init__(self, session: zenoh.Session, key_expr: str, depth: int) -> None:
        self._samples: queue.Queue[zenoh.Sample] = queue.Queue(depth)
        self._closed = False
        self._subscriber = DurableSubscriber(session, key_expr, self._put, depth=None)

    def _put(self, sample: zenoh.Sample) -> None:
        while not self._closed:
            try:
                self._samples.put(sample, timeout=_FULL_RECHECK_S)
                return
            except queue.Full:
                continue

    def try_recv(self) -> zenoh.Sample | None:
        try:
            return self._samples.get_nowait()
        except queue.Empty:
            return None

    def undeclare(self) -> None:
        self._closed = True
        self._subscriber.undeclare()


def package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("conceptual-imitation")
    except PackageNotFoundError:
        return "unknown"


@dataclass
class RecordStats:
    """What a finished recording holds and lost."""

    path: Path
    messages: int = 0
    keys: int = 0
    bytes: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    error: str | None = None

    def line(self) -> str:
        if self.error is not None:
            return f"record: FAILED writing {self.path}: {self.error}"
        lost = ", ".join(f"{k} {n}" for k, n in sorted(self.dropped.items()))
        return (f"record: {self.messages} messages on {self.keys} keys -> {self.path} "
                f"({self.bytes / 1e6:.1f} MB); dropped: {lost or 'none'}")


class Recorder:
    """Records ``settings.keys`` (relative; default every key) of ``namespace`` from ``session`` into ``path``."""

    def __init__(self, session: zenoh.Session, namespace: str, path: Path, settings: RecordSettings,
                 run_metadata: dict[str, str] | None = None, catalog: Catalog | None = None,
                 schema_wait_s: float = SCHEMA_WAIT_S) -> None:
        self.session = session
        #: what the recorder knows of the keys: grown by the writer thread as agents appear
        self.catalog = catalog or Catalog()
        self.namespace = namespace
        self.path = Path(path)
        self.settings = settings
        self.patterns = [f"{namespace}/{k}" for k in settings.keys] or [f"{namespace}/**"]
        self.run_metadata = {"namespace": namespace, "version": package_version(), "keys": json.dumps(self.patterns),
                             "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **(run_metadata or {})}
        self._keys: dict[str, ChannelFacts] = {}
        self._dropped: Counter[str] = Counter()
        #: (subscriber, whether it leaves durable keys to the advanced subscribers)
        self._subscribers: list[tuple[object, bool]] = []
        self._durable_exprs: set[str] = set()
        self._holding = Holding(schema_wait_s)
        self._tokens = None  # the agents' liveliness tokens, and the info queries they started
        self._info_queries: list[zenoh.Handler] = []
        self._everyone: zenoh.Handler | None = None  # a query to every agent, while it is out
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._file = None
        self._stats: RecordStats | None = None
        #: messages written so far (the writer thread's count; a progress figure)
        self.written = 0
        #: the payload last written on each key, for ``wait_written``
        self._last: dict[str, bytes] = {}
        self._progress = threading.Condition()

    # ---- lifecycle
    def start(self) -> None:
        """Open the file and subscribe; from here on every matching sample is recorded."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("wb")
        writer = BagWriter(self._file, chunk_size=self.settings.chunk_size,
                           compression=COMPRESSION[self.settings.compression])
        writer.start(profile="cil", library=f"cil {self.run_metadata['version']}")
        writer.add_metadata(METADATA_RUN, self.run_metadata)
        depth = self.settings.queue_depth
        self._tokens = self.session.liveliness().declare_subscriber(
            f"{self.namespace}/" + RuntimeKeys.LIVELINESS.format(agent="*"), zenoh.handlers.FifoChannel(1024),
            history=True)
        for pattern in self.patterns:
            self._subscribers.append((self.session.declare_subscriber(pattern, zenoh.handlers.FifoChannel(depth)),
                                      True))
        self._declare_durable(self.catalog.durable_topics())
        self._thread = threading.Thread(target=self._write_loop, args=(writer,), name="cil-recorder", daemon=True)
        self._thread.start()

    def stop(self) -> RecordStats:
        """Write what is queued, stop subscribing, write the loss counts and the summary; close the file."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self._error is not None:  # said, not raised: the caller is shutting a run down
            return RecordStats(self.path, error=repr(self._error))
        return self._stats

    def covers(self, key: str) -> bool:
        """Whether the recording takes ``key`` (an absolute key)."""
        return any(zenoh.KeyExpr(pattern).includes(zenoh.KeyExpr(key)) for pattern in self.patterns)

    def wait_written(self, key: str, matches: Callable[[bytes], bool], timeout: float) -> bool:
        """Wait until the payload last written on ``key`` ``matches`` (False after ``timeout``): a
        message another subscriber saw first (the run's end, which stops the recording) is in the
        file before it closes."""
        with self._progress:
            return self._progress.wait_for(lambda: key in self._last and matches(self._last[key]), timeout)

    def _declare_durable(self, topics: list[Entry]) -> None:
        """A durable subscriber for each of these durable topics the recording asks for (once each)."""
        out = set()
        for topic in topics:
            durable = zenoh.KeyExpr(topic.key(self.namespace))
            for pattern in self.patterns:
                requested = zenoh.KeyExpr(pattern)
                if requested.includes(durable):
                    out.add(str(durable))
                elif requested.intersects(durable):
                    out.add(pattern)
        for key_expr in sorted(out - self._durable_exprs):
            self._durable_exprs.add(key_expr)
            self._subscribers.append((_DurableChannel(self.session, key_expr, self.settings.queue_depth), False))

    # ---- writer thread: the only Python that touches samples
    def _write_loop(self, writer: BagWriter) -> None:
        channels: dict[str, int] = {}
        schemas: dict[str, int] = {}
        try:
            deadline = None
            while True:
                if deadline is None and self._stop.is_set():
                    deadline = time.monotonic() + _STOP_GRACE_S
                taken = sum(self._drain(subscriber, skip_durable, writer, channels, schemas)
                            for subscriber, skip_durable in list(self._subscribers))
                self._learn()
                self._release(self._holding.due(time.monotonic(), self._declared), writer, channels, schemas)
                if deadline is not None and (not taken or time.monotonic() > deadline):
                    break  # asked to stop before this pass, and it found nothing more (or traffic goes on)
                if not taken:
                    time.sleep(_IDLE_SLEEP_S)
            self._release(self._holding.all(), writer, channels, schemas)
            self._undeclare()
            self._finish(writer, channels)
        except BaseException as exc:  # reported by stop(); the thread must not die silently
            self._error = exc
            self._undeclare()
        finally:
            self._file.close()

    def _drain(self, subscriber, skip_durable: bool, writer: BagWriter, channels: dict[str, int],
               schemas: dict[str, int]) -> int:
        """Write up to one batch of what ``subscriber``'s channel holds; returns how many were taken."""
        keys, namespace, dropped = self._keys, self.namespace, self._dropped
        lag_ns = int(self.settings.drop_lag_s * 1e9)
        PUT = zenoh.SampleKind.PUT
        try_recv, time_ns = subscriber.try_recv, time.time_ns
        batch = []
        last: dict[str, bytes] = {}
        taken = 0
        while taken < _BATCH:
            sample = try_recv()
            if sample is None:
                break
            taken += 1
            if sample.kind != PUT:
                continue  # deletes are not recorded
            received = time_ns()
            key = str(sample.key_expr)
            stamp = sample.timestamp
            published = stamp.get_time_as_ntp64().as_nanos() if stamp is not None else received
            info = keys.get(key)
            if info is None:
                entry = self.catalog.find(relative_key(key, namespace))
                if entry is None or key in self._holding:  # wait for a declaration, in order
                    if key not in self._holding:
                        self._ask_everyone()
                    self._holding.hold(key, (received, sample.payload.to_bytes(), published, skip_durable),
                                       time.monotonic())
                    continue
                info = keys[key] = ChannelFacts.of(key, namespace, entry)
            if skip_durable and info.durable:
                continue  # its advanced subscriber records it, with its history
            if info.droppable and received - published > lag_ns:
                dropped[key] += 1
                continue
            channel = channels.get(key)
            if channel is None:
                channel = channels[key] = self._register(writer, info, schemas)
            payload = sample.payload.to_bytes()
            batch.append((channel, received, payload, published))
            last[key] = payload
        if batch:
            writer.add_batch(batch)
            self.written += len(batch)
            with self._progress:
                self._last.update(last)
                self._progress.notify_all()
        return taken

    # ---- the catalog, grown from the agents that appear
    def _declared(self, key: str) -> bool:
        return self.catalog.find(relative_key(key, self.namespace)) is not None

    def _ask_everyone(self) -> None:
        """A new key nobody has declared: its agent may be up without its token yet (publishing in setup)."""
        if self._everyone is None:
            self._everyone = ask_infos(self.session, self.namespace, timeout=_INFO_TIMEOUT_S)
            self._info_queries.append(self._everyone)

    def _learn(self) -> None:
        """Ask each agent whose token appeared for its info; add what the answers declare."""
        prefix = f"{self.namespace}/" + RuntimeKeys.LIVELINESS.format(agent="")
        while (token := self._tokens.try_recv()) is not None:
            if token.kind == zenoh.SampleKind.PUT:
                agent = str(token.key_expr).removeprefix(prefix)
                self._info_queries.append(ask_infos(self.session, self.namespace, agent, _INFO_TIMEOUT_S))
        for query in list(self._info_queries):
            try:
                while (reply := query.try_recv()) is not None:
                    info = decode_info(reply)
                    if info is None:
                        continue
                    if self.catalog.add_info(info):
                        self._declare_durable(self.catalog.durable_topics())
                    else:  # its keys are recorded as it sends them, without its schemas
                        log.warning("record: %s", self.catalog.problems[-1])
            except zenoh.ZError:  # the query has ended
                self._info_queries.remove(query)
                if query is self._everyone:
                    self._everyone = None

    def _release(self, due: list[tuple[str, list]], writer: BagWriter, channels: dict[str, int],
                 schemas: dict[str, int]) -> None:
        """Write held samples of keys declared since (or given up on), in the order they came."""
        for key, items in due:
            info = self._keys[key] = ChannelFacts.of(key, self.namespace,
                                                     self.catalog.find(relative_key(key, self.namespace)))
            batch = [(received, payload, published) for received, payload, published, skip in items
                     if not (skip and info.durable)]  # a durable key's catch-up brings these back
            if not batch:
                continue
            channel = channels.get(key)
            if channel is None:
                channel = channels[key] = self._register(writer, info, schemas)
            writer.add_batch([(channel, *item) for item in batch])
            self.written += len(batch)

    def _undeclare(self) -> None:
        for subscriber, _ in reversed(self._subscribers):
            try:
                subscriber.undeclare()
            except Exception:  # the session may be closing; the file must still be finished
                pass
        self._subscribers.clear()
        if self._tokens is not None:
            try:
                self._tokens.undeclare()
            except Exception:
                pass
            self._tokens = None

    def _register(self, writer: BagWriter, info: ChannelFacts, schemas: dict[str, int]) -> int:
        schema_id = 0  # a key nobody declared: recorded without a schema
        if info.declared:
            name, data = schema_record(self.catalog.find(info.relative))
            if name not in schemas:
                schemas[name] = writer.register_schema(name, SCHEMA_ENCODING, data)
            schema_id = schemas[name]
        return writer.register_channel(info.key, MESSAGE_ENCODING, schema_id, info.metadata(self.namespace))

    def _finish(self, writer: BagWriter, channels: dict[str, int]) -> None:
        dropped = dict(self._dropped)
        stats = writer._Writer__statistics  # type: ignore[attr-defined]
        received = {key: stats.channel_message_counts[cid] for key, cid in channels.items()}
        writer.add_metadata(METADATA_LOSS, {"dropped": json.dumps(dropped, sort_keys=True),
                                            "recorded": json.dumps(received, sort_keys=True),
                                            "stopped": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
        writer.finish()
        self._stats = RecordStats(self.path, messages=stats.message_count, keys=len(channels),
                                  bytes=self._file.tell(), dropped=dropped)
