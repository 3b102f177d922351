"""The recorder: every sample of a namespace's keys into one MCAP file, nothing lost on lossless keys.

Zenoh calls the subscription callbacks on its own threads; they only stamp the sample (receive
time, Zenoh timestamp) and queue its payload bytes. One writer thread turns the queue into MCAP
records in batches, registering a channel (with the topic's JSON Schema) the first time a key is
seen. When the writer falls behind, samples of droppable keys (camera streams) are dropped and
counted once ``drop_backlog`` samples wait; lossless samples are never dropped: past
``max_backlog`` the callback waits, which backs up into Zenoh's flow control (their publishers
use congestion control BLOCK), exactly as a lossless subscriber of the bus does.

Durable topics are recorded through an advanced subscriber with history, so a recorder that
joins a running system also records what their publishers still hold.
"""

from __future__ import annotations

import json
import queue
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import zenoh
import zenoh.ext

from runtime.bag.channels import (MESSAGE_ENCODING, METADATA_LOSS, METADATA_RUN, SCHEMA_ENCODING, KeyInfo,
                                  describe_key, durable_topics, schema_of)
from runtime.bag.mcapio import COMPRESSION, BagWriter
from runtime.config import RecordSettings
from runtime.schemas import Keys

_BATCH = 4096  # samples written per batch
_BACKPRESSURE_SLEEP_S = 0.001
_STOP = None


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
    """Records ``keys`` (absolute key expressions) of ``namespace`` from ``session`` into ``path``."""

    def __init__(self, session: zenoh.Session, namespace: str, path: Path, settings: RecordSettings,
                 run_metadata: dict[str, str] | None = None) -> None:
        self.session = session
        self.namespace = namespace
        self.path = Path(path)
        self.settings = settings
        self.patterns = [f"{namespace}/{k}" for k in settings.keys] or [f"{namespace}/**"]
        self.run_metadata = {"namespace": namespace, "version": package_version(), "keys": json.dumps(self.patterns),
                             "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **(run_metadata or {})}
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._keys: dict[str, KeyInfo] = {}
        self._dropped: Counter[str] = Counter()
        self._declared: list = []
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._file = None

    # ---- lifecycle
    def start(self) -> None:
        """Open the file and subscribe; from here on every matching sample is recorded."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("wb")
        writer = BagWriter(self._file, chunk_size=self.settings.chunk_size,
                           compression=COMPRESSION[self.settings.compression])
        writer.start(profile="cil", library=f"cil {self.run_metadata['version']}")
        writer.add_metadata(METADATA_RUN, self.run_metadata)
        self._thread = threading.Thread(target=self._write_loop, args=(writer,), name="cil-recorder", daemon=True)
        self._thread.start()
        for pattern in self.patterns:
            self._declared.append(self.session.declare_subscriber(pattern, self._callback(skip_durable=True)))
        for key_expr in self._durable_key_exprs():
            self._declared.append(zenoh.ext.declare_advanced_subscriber(
                self.session, key_expr, self._callback(skip_durable=False), subscriber_detection=True,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
                recovery=zenoh.ext.RecoveryConfig(heartbeat=True)))

    def stop(self) -> RecordStats:
        """Stop subscribing, write what is queued, the loss counts and the summary; close the file."""
        for entity in reversed(self._declared):
            try:
                entity.undeclare()
            except Exception:  # the session may be closing; the file must still be finished
                pass
        self._declared.clear()
        self._queue.put(_STOP)
        if self._thread is not None:
            self._thread.join()
        if self._error is not None:  # said, not raised: the caller is shutting a run down
            return RecordStats(self.path, error=repr(self._error))
        return self._stats

    # ---- Zenoh side (its threads): stamp and queue, nothing else
    def _durable_key_exprs(self) -> list[str]:
        out = []
        for topic in durable_topics():
            durable = zenoh.KeyExpr(topic.pattern(self.namespace))
            for pattern in self.patterns:
                requested = zenoh.KeyExpr(pattern)
                if requested.includes(durable):
                    out.append(str(durable))
                elif requested.intersects(durable):
                    out.append(pattern)
        return sorted(set(out))

    def _callback(self, skip_durable: bool) -> zenoh.handlers.Callback:
        keys, put, size, dropped = self._keys, self._queue.put, self._queue.qsize, self._dropped
        drop_backlog, max_backlog = self.settings.drop_backlog, self.settings.max_backlog
        namespace = self.namespace
        PUT = zenoh.SampleKind.PUT

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind != PUT:
                return
            received = time.time_ns()
            key = str(sample.key_expr)
            info = keys.get(key)
            if info is None:
                info = keys[key] = describe_key(key, namespace)
            if skip_durable and info.durable:
                return  # the advanced subscriber records it, with its history
            backlog = size()
            if backlog > drop_backlog and info.droppable:
                dropped[key] += 1
                return
            while backlog > max_backlog:
                time.sleep(_BACKPRESSURE_SLEEP_S)
                backlog = size()
            stamp = sample.timestamp
            put((key, received, sample.payload.to_bytes(), stamp.get_time_as_ntp64() if stamp is not None else None))

        # on Zenoh's thread itself: the callback is a few attribute reads and one queue put
        return zenoh.handlers.Callback(on_sample, indirect=False)

    # ---- writer thread
    def _write_loop(self, writer: BagWriter) -> None:
        channels: dict[str, int] = {}
        schemas: dict[str, int] = {}
        get, get_nowait = self._queue.get, self._queue.get_nowait
        stopping = False
        try:
            while not stopping:
                batch = []
                item = get()
                while True:
                    if item is _STOP:
                        stopping = True
                        break
                    key, received, data, ntp = item
                    channel = channels.get(key)
                    if channel is None:
                        channel = channels[key] = self._register(writer, key, schemas)
                    batch.append((channel, received, data, received if ntp is None else ntp.as_nanos()))
                    if len(batch) >= _BATCH:
                        break
                    try:
                        item = get_nowait()
                    except queue.Empty:
                        break
                writer.add_batch(batch)
            self._finish(writer, channels)
        except BaseException as exc:  # reported by stop(); the thread must not die silently
            self._error = exc
            self._drain_forever()
        finally:
            self._file.close()

    def _drain_forever(self) -> None:
        """After a write error: keep emptying the queue so lossless callbacks never wait on a dead writer."""
        while self._queue.get() is not _STOP:
            pass

    def _register(self, writer: BagWriter, key: str, schemas: dict[str, int]) -> int:
        info = self._keys.get(key) or describe_key(key, self.namespace)
        schema_id = 0  # a key no topic of runtime.schemas matches: recorded without a schema
        if info.topic is not None:
            name, data = schema_of(info.topic)
            if name not in schemas:
                schemas[name] = writer.register_schema(name, SCHEMA_ENCODING, data)
            schema_id = schemas[name]
        return writer.register_channel(key, MESSAGE_ENCODING, schema_id, info.channel_metadata(self.namespace))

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


def watch_run_end(session: zenoh.Session, namespace: str, ended: Callable[[], None]) -> object:
    """Call ``ended()`` once every agent that was seen alive in ``namespace`` has gone (the run ended).

    Returns the liveliness subscriber (undeclare it when done).
    """
    alive: set[str] = set()
    seen = threading.Event()

    def on_token(sample: zenoh.Sample) -> None:
        name = str(sample.key_expr)
        if sample.kind == zenoh.SampleKind.PUT:
            alive.add(name)
            seen.set()
        else:
            alive.discard(name)
            if seen.is_set() and not alive:
                ended()

    pattern = f"{namespace}/" + Keys.LIVELINESS.format(agent="*")
    return session.liveliness().declare_subscriber(pattern, on_token, history=True)
