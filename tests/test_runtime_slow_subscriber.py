"""A subscriber that stops reading does not stall the agent publishing to it: lossless puts wait
on the bus's writer thread, the agent's loop keeps answering `<ns>/agents/<name>`, and once the
subscriber reads again it gets every message, in order."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import threading
import time

import pytest
import zenoh

from cil.runtime.schemas import RuntimeKeys
from cil.testing import assert_responsive, lag_lines
from tests.support.agents import PING, PONG, EchoAgent, Ping
from tests.support.processes import REPO, child_env

pytestmark = [pytest.mark.integration, pytest.mark.slow]

N_MESSAGES = 2000
TEXT = "x" * 20_000  # 2000 x 20 kB: twice what the links buffer before a put waits (~20 MB here)
STALL_S = 5.0

#: A raw zenoh-python subscriber in its own process: a FIFO of 4 samples it does not read for
#: STALL_S seconds after the first one arrives (Zenoh's thread then waits, and so does the link;
#: a small socket receive buffer, else loopback's autotuned 32 MB would hide the stall).
SLOW_SUBSCRIBER = """
import json, sys, time, zenoh
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("transport/link/tcp/so_rcvbuf", "65536")  # a small client: little kernel buffering
with zenoh.open(conf) as session:
    sub = session.declare_subscriber(sys.argv[2], zenoh.handlers.FifoChannel(4))
    print("ready", flush=True)
    first = sub.recv()
    print("stalled", flush=True)
    time.sleep(float(sys.argv[3]))
    numbers = [json.loads(first.payload.to_bytes())["n"]]
    deadline = time.monotonic() + 60
    while len(numbers) < int(sys.argv[4]) and time.monotonic() < deadline:
        sample = sub.try_recv()
        if sample is None:
            time.sleep(0.005)
            continue
        numbers.append(json.loads(sample.payload.to_bytes())["n"])
    print(json.dumps(numbers), flush=True)
    sub.undeclare()
"""


def raw_session(endpoint: str) -> zenoh.Session:
    conf = zenoh.Config()
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


async def test_stalled_subscriber_does_not_delay_the_publishers_answers(agents, endpoint):
    await agents.start(EchoAgent, "echo", EchoAgent.Params(offset=0))
    slow = subprocess.Popen(
        [sys.executable, "-c", SLOW_SUBSCRIBER, endpoint, PONG.key(agents.namespace, agent="echo"), str(STALL_S),
         str(N_MESSAGES)], cwd=REPO, env=child_env(), stdout=subprocess.PIPE, text=True)
    session = raw_session(endpoint)
    try:
        # the agent runs on this loop: the test only waits with awaits
        assert (await asyncio.to_thread(slow.stdout.readline)).strip() == "ready"
        await asyncio.sleep(1.0)  # the subscriber's declaration reaches the agent
        publisher = session.declare_publisher(PING.key(agents.namespace),
                                              congestion_control=zenoh.CongestionControl.BLOCK)
        info_key = RuntimeKeys.AGENT_INFO.key(agents.namespace, agent="echo")
        latencies: list[float] = []
        stop = threading.Event()

        def ask_info() -> None:  # a client asking the agent who it is, all along
            while not stop.is_set():
                started = time.perf_counter()
                replies = [r for r in session.get(info_key, timeout=10) if r.ok is not None]
                latencies.append(time.perf_counter() - started if replies else float("inf"))
                time.sleep(0.02)

        payloads = [Ping(n=n, text=TEXT).model_dump_json() for n in range(N_MESSAGES)]

        def feed() -> None:
            for payload in payloads:
                publisher.put(payload)

        asker = threading.Thread(target=ask_info)
        asker.start()
        feeder = threading.Thread(target=feed)
        feeder.start()
        assert (await asyncio.to_thread(slow.stdout.readline)).strip() == "stalled"
        await asyncio.sleep(STALL_S - 0.5)  # the agent publishes into the stalled link meanwhile
        stop.set()
        await asyncio.to_thread(asker.join, 15)
        received = json.loads(await asyncio.to_thread(slow.stdout.readline))
        await asyncio.to_thread(feeder.join, 15)
    finally:
        slow.kill()
        session.close()
    assert len(latencies) > 50
    # A loop stalled by the subscriber answers nothing for seconds; on a loaded shared machine any
    # process is descheduled for 100 ms now and then, stall or not: so 95 % within 100 ms, none
    # anywhere near a stall.
    ms = sorted(round(latency * 1000) for latency in latencies)
    assert len(ms) > 50
    assert ms[int(0.95 * len(ms))] < 100 and ms[-1] < 1000, f"answer times (ms): {ms}"
    assert received == list(range(N_MESSAGES))  # nothing lost, in order, once it reads again
    # And the agent's loop was never held meanwhile. A loop held by the stalled link runs its next
    # tick seconds late (the stall is 5 s), and one such tick is all it takes: so the bound is on
    # the worst tick, the answers' 1 s, not on a percentile, which one tick leaves untouched. The
    # usual 100 ms p99 does not hold here under load: 2000 puts of 20 kB share this process's GIL,
    # and at load 7 an unheld loop's p99 measured 256 ms (max 280).
    figures = await agents.lag()
    assert_responsive(figures, p99_ms=1000)
    assert figures["test/echo"].max_ms < 1000 and figures["test/echo"].p50_ms < 100, lag_lines(figures)
