"""The replayer: a recording's messages back onto the bus, with their original timing or as fast as taken.

Messages are read in log-time order and sent with the payload bytes as recorded. With a speed
the schedule is absolute (message i leaves ``(log_i - log_0) / speed`` after the first), so a
late wake-up delays one message, not every one after it. ``fast`` sends back to back with
congestion control BLOCK on every key: a subscriber that falls behind slows the replay down,
nothing is dropped. Publishers follow the key's policy otherwise (runtime.bus), as the file's
channel metadata recorded it (no registry is asked, so a user's keys replay as they were
published): durable topics through an advanced publisher with a cache, so a late subscriber
still recovers them.

Keys are replayed relative to the recording's namespace, into the same or another namespace.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import zenoh

from cil.runtime.bag.channels import METADATA_RUN, ChannelFacts
from cil.runtime.bag.mcapio import BagError, BagSummary, iter_messages, read_summary
from cil.runtime.bus import await_subscribers, declare_topic_publisher
from cil.runtime.schemas import RuntimeKeys

if TYPE_CHECKING:
    from cil.runtime.launcher import Launcher

PROGRESS_S = 10.0  #: how often a replay says how far it is
PROGRESS_NS = int(PROGRESS_S * 1e9)


@dataclass
class ReplayStats:
    messages: int = 0
    seconds: float = 0.0
    per_key: Counter = field(default_factory=Counter)
    stopped: bool = False

    @property
    def rate(self) -> float:
        return self.messages / self.seconds if self.seconds > 0 else 0.0

    def line(self) -> str:
        how = "stopped after" if self.stopped else "replayed"
        return f"replay: {how} {self.messages} messages on {len(self.per_key)} keys in {self.seconds:.2f} s " \
               f"({self.rate:.0f} msg/s)"


def recorded_namespace(bag: BagSummary) -> str:
    namespace = bag.metadata.get(METADATA_RUN, {}).get("namespace")
    if not namespace:
        raise BagError(f"{bag.path}: no '{METADATA_RUN}' metadata with the namespace (not written by cil record?)")
    return namespace


def recorded_channels(bag: BagSummary) -> list[ChannelFacts]:
    """Each recorded key, by key, with the facts its channel metadata holds. A file written before
    the metadata had ``depth`` gets a durable key's cache deep enough for all its recorded messages."""
    counts = bag.summary.statistics.channel_message_counts
    out: dict[str, ChannelFacts] = {}
    for cid, channel in bag.channels.items():
        facts = ChannelFacts.read(channel.topic, dict(channel.metadata))
        if facts.durable and not facts.depth:
            facts = replace(facts, depth=max(counts.get(cid, 0), 1))
        out.setdefault(channel.topic, facts)
    return [out[key] for key in sorted(out)]


def select_channels(bag: BagSummary, keys: list[str]) -> list[ChannelFacts]:
    """Recorded keys that ``keys`` (relative, wildcards allowed) select; all when empty."""
    namespace = recorded_namespace(bag)
    channels = recorded_channels(bag)
    if not keys:  # all but the recorded launcher's run state: it would end the runs of this system's attached agents
        return [c for c in channels if c.key != RuntimeKeys.RUN_STATE.key(namespace)]
    wanted = [zenoh.KeyExpr(f"{namespace}/{k}") for k in keys]
    chosen = [c for c in channels if any(w.includes(zenoh.KeyExpr(c.key)) for w in wanted)]
    unmatched = [k for k, w in zip(keys, wanted) if not any(w.includes(zenoh.KeyExpr(c.key)) for c in channels)]
    if unmatched:
        raise BagError(f"{bag.path}: no recorded key matches {unmatched} (recorded: "
                       f"{', '.join(c.relative for c in channels)})")
    return chosen


def send_offset_ns(first_log_ns: int, log_ns: int, speed: float) -> int:
    """When a message leaves, after the first one: its recorded distance scaled by ``speed``."""
    return int((log_ns - first_log_ns) / speed)


@dataclass(frozen=True)
class ReplayPlan:
    """What to replay from which file, checked before anything is started or sent."""

    path: Path
    source: str
    channels: list[ChannelFacts]
    messages: int = 0  #: how many messages the selected channels hold
    recorded_s: float = 0.0  #: from the first recorded message to the last, of every channel (a bound)

    @classmethod
    def of(cls, path: Path, keys: list[str] | None = None) -> "ReplayPlan":
        bag = read_summary(Path(path))
        channels = select_channels(bag, keys or [])
        stats = bag.summary.statistics
        counts = stats.channel_message_counts
        keys = {c.key for c in channels}
        messages = sum(counts.get(cid, 0) for cid, channel in bag.channels.items() if channel.topic in keys)
        return cls(Path(path), recorded_namespace(bag), channels, messages,
                   max(stats.message_end_time - stats.message_start_time, 0) / 1e9)

    def describe(self, namespace: str, speed: float | None) -> str:
        """The line a replay starts with: what, where to, how fast, and about how long it takes."""
        keys = ", ".join(c.relative for c in self.channels)
        how = "as fast as taken" if speed is None else f"at speed {speed:g}, up to {self.recorded_s / speed:.0f} s"
        return f"replay: {self.path} ({keys}) into {namespace}: {self.messages} messages, {how}"


class Replayer:
    """Replays a plan into ``namespace`` over ``session`` (``speed`` None: as fast as taken)."""

    def __init__(self, session: zenoh.Session, plan: ReplayPlan, *, namespace: str | None = None,
                 speed: float | None = 1.0, match_timeout_s: float = 5.0,
                 progress: Callable[[str], None] | None = None) -> None:
        if speed is not None and speed <= 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.session = session
        self.path = plan.path
        self.source = plan.source
        self.channels = plan.channels
        self.namespace = namespace or plan.source
        self.speed = speed
        self.match_timeout_s = match_timeout_s
        self.stop_event = threading.Event()
        self.plan = plan
        #: told how far the replay is every ``PROGRESS_S`` (a replay at speed 1 lasts as long as its run)
        self.progress = progress

    def target_key(self, recorded: ChannelFacts) -> str:
        return f"{self.namespace}/{recorded.relative}" if recorded.relative != recorded.key else recorded.key

    def _declare(self) -> dict[str, object]:
        publishers = {}
        for recorded in self.channels:
            key = self.target_key(recorded)
            if not recorded.declared:  # a key nobody declared: replayed as it came, lossless
                publishers[recorded.key] = self.session.declare_publisher(
                    key, encoding=zenoh.Encoding.APPLICATION_JSON, congestion_control=zenoh.CongestionControl.BLOCK)
            else:
                publishers[recorded.key] = declare_topic_publisher(self.session, recorded, key,
                                                                   lossless=self.speed is None)
        return publishers

    def _await_subscribers(self) -> None:
        """Give the network a moment to tell us who subscribes (up to ``match_timeout_s`` in all)."""
        if self.progress is not None:
            self.progress(f"replay: waiting up to {self.match_timeout_s:g} s for subscribers of its keys")
        deadline = time.monotonic() + self.match_timeout_s
        for recorded in self.channels:
            await_subscribers(self.session, self.target_key(recorded), deadline, self.stop_event.is_set)

    def run(self) -> ReplayStats:
        """Send every selected message; returns early (``stopped``) when ``stop_event`` is set."""
        publishers = self._declare()
        stats = ReplayStats()
        try:
            self._await_subscribers()
            wanted = {c.key for c in self.channels}
            start = time.perf_counter_ns()
            report_at = start + PROGRESS_NS
            first_log: int | None = None
            for channel, message in iter_messages(self.path, topics=sorted(wanted)):
                if self.stop_event.is_set():
                    stats.stopped = True
                    break
                if self.speed is not None:
                    if first_log is None:
                        first_log = message.log_time
                    self._sleep_until(start + send_offset_ns(first_log, message.log_time, self.speed))
                publishers[channel.topic].put(message.data)
                stats.messages += 1
                stats.per_key[channel.topic] += 1
                if self.progress is not None and time.perf_counter_ns() >= report_at:
                    report_at += PROGRESS_NS
                    self.progress(self._progress_line(stats, time.perf_counter_ns() - start))
            stats.seconds = (time.perf_counter_ns() - start) / 1e9
        finally:
            for publisher in publishers.values():
                publisher.undeclare()
        return stats

    def _progress_line(self, stats: ReplayStats, elapsed_ns: int) -> str:
        share = f" ({100 * stats.messages / self.plan.messages:.0f} %)" if self.plan.messages else ""
        return f"replay: {stats.messages}/{self.plan.messages} messages{share} in {elapsed_ns / 1e9:.0f} s"

    def _sleep_until(self, due_ns: int) -> None:
        while True:
            left = due_ns - time.perf_counter_ns()
            if left <= 0 or self.stop_event.is_set():
                return
            # sleep most of the way, then in short steps: time.sleep overshoots by up to ~1 ms
            time.sleep(max(left - 1_000_000, 200_000) / 1e9 if left > 1_200_000 else left / 1e9)


async def replay_session(open_session: Callable[[], zenoh.Session], plan: ReplayPlan, *, namespace: str | None,
                         speed: float | None, out: Callable[[str], None]) -> ReplayStats:
    """Open a session, replay on a worker thread telling ``out`` how far it is, close; a
    cancellation stops the replay first."""
    session = await asyncio.to_thread(open_session)
    replayer = Replayer(session, plan, namespace=namespace, speed=speed, progress=out)
    out(plan.describe(replayer.namespace, speed))
    work = asyncio.ensure_future(asyncio.to_thread(replayer.run))
    try:
        return await asyncio.shield(work)
    except asyncio.CancelledError:
        replayer.stop_event.set()
        await work
        raise
    finally:
        await asyncio.to_thread(session.close)


async def feed_launched(launcher: "Launcher", plan: ReplayPlan, *, speed: float | None, out,
                        up_timeout_s: float = 300.0) -> None:
    """Replay into a system ``cil launch`` is starting, once every agent is up (``cil replay --launch``)."""
    from cil.runtime.launcher import agent_settings

    try:
        await asyncio.wait_for(launcher.all_up.wait(), up_timeout_s)
    except TimeoutError:
        launcher.request_stop(f"replay: the system was not up within {up_timeout_s} s")
        return
    from cil.runtime.agent import open_session

    settings = agent_settings(launcher.config.zenoh, launcher.endpoints)
    stats = await replay_session(lambda: open_session(settings), plan, namespace=launcher.config.namespace,
                                 speed=speed, out=out)
    out(stats.line())
