"""Typed runtime pub/sub against raw zenoh-python, in one run, on loopback.

For a joint-state-sized message and a 320x240 camera frame: a sender in this process, a
receiver in a spawned process (its own GIL, as agents run), linked peer-to-peer over
tcp/127.0.0.1. "raw" = zenoh-python callback counting bytes; "runtime" = ``Bus.subscribe``
with a lossless queue into an asyncio handler that gets the decoded pydantic message, fed by
``Bus.publish``. Throughput: a burst of N messages, time to the last one received. Latency:
paced messages carrying their send time (CLOCK_MONOTONIC is system-wide), p50/p99.

    python benchmarks/bus.py [--small N] [--images N] [--repeats R]

Last line: one JSON object with small_ratio, image_ratio, p99_ms_runtime, p99_ms_raw, ...
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import socket
import statistics
import time

import numpy as np


from cil.runtime.agent import open_session  # noqa: E402
from cil.runtime.bus import Bus  # noqa: E402
from cil.runtime.config import ZenohSettings  # noqa: E402
from cil.messages import CameraFrame, JointState, Keys
from cil.runtime.schemas import Delivery
from cil.runtime.wire import Image  # noqa: E402

NAMESPACE = "bench"
JOINTS = ("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll")


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def small_message(seq: int) -> JointState:
    return JointState(stamp=time.monotonic(), seq=seq, names=JOINTS, positions=(0.1, -0.2, 0.3, 1.2),
                      hand=(0.1, -0.1, 0.05))


_IMAGE = Image.from_bgr(np.random.default_rng(0).integers(0, 255, (240, 320, 3), dtype=np.uint8))


def image_message(seq: int) -> CameraFrame:
    return CameraFrame(stamp=time.monotonic(), source="bench", image=_IMAGE)


def receiver_main(kind: str, mode: str, endpoint: str, expected: int, results: mp.Queue, ready: mp.Event) -> None:
    """Count messages until ``expected`` arrived; report receive time and latencies."""
    session = open_session(ZenohSettings(listen=[endpoint]))
    topic = Keys.JOINT_STATES if kind == "small" else Keys.BODY_CAMERA
    key = topic.key(NAMESPACE)
    latencies: list[float] = []
    if mode == "raw":
        import threading

        done = threading.Event()
        count = [0]

        def on_sample(sample) -> None:
            payload = sample.payload.to_bytes()
            count[0] += 1
            if expected <= 5000:  # a paced latency run
                # raw receivers read the send stamp from a fixed offset (no JSON parse)
                start = payload.index(b'"stamp":') + 8
                latencies.append(time.monotonic() - float(payload[start:payload.index(b",", start)]))
            if count[0] >= expected:
                done.set()

        sub = session.declare_subscriber(key, on_sample)
        ready.set()
        done.wait(120)
        results.put((count[0], time.monotonic(), latencies))
        sub.undeclare()
    else:
        async def main() -> None:
            bus = Bus(session, NAMESPACE, "bench-receiver")
            done = asyncio.Event()
            count = 0

            async def handle(msg) -> None:
                nonlocal count
                count += 1
                if expected <= 5000:
                    latencies.append(time.monotonic() - msg.stamp)
                if count >= expected:
                    done.set()

            bus.subscribe(topic, handle, delivery=Delivery.LOSSLESS, depth=100_000)
            ready.set()
            await asyncio.wait_for(done.wait(), 120)
            results.put((count, time.monotonic(), latencies))
            await bus.close()

        asyncio.run(main())
    session.close()


def run_case(kind: str, mode: str, n: int, paced_hz: float | None) -> tuple[float, list[float]]:
    """Returns (messages per second, latencies in s)."""
    ctx = mp.get_context("spawn")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    results: mp.Queue = ctx.Queue()
    ready = ctx.Event()
    proc = ctx.Process(target=receiver_main, args=(kind, mode, endpoint, n, results, ready))
    proc.start()
    ready.wait(30)
    session = open_session(ZenohSettings(connect=[endpoint]))
    make = small_message if kind == "small" else image_message
    topic = Keys.JOINT_STATES if kind == "small" else Keys.BODY_CAMERA
    time.sleep(0.5)  # link up, subscription propagated
    try:
        if mode == "raw":
            import zenoh

            pub = session.declare_publisher(topic.key(NAMESPACE), congestion_control=zenoh.CongestionControl.BLOCK)
            blob = make(0).model_dump_json()
            head = '{"version":1,"stamp":'
            tail_at = blob.index(",")

            def send(i: int) -> None:
                # raw = prebuilt bytes; when timing latency only the stamp is spliced in
                pub.put(head + f"{time.monotonic():.9f}" + blob[tail_at:] if paced_hz else blob)
        else:
            bus = Bus.__new__(Bus)  # publish-only bus: no loop needed for puts
            Bus.__init__(bus, session, NAMESPACE, "bench-sender", loop=asyncio.new_event_loop())
            # a lossless publisher, as demonstrations use: congestion control BLOCK
            pub_topic = topic.__class__(topic.suffix, topic.message, Delivery.LOSSLESS, topic.depth, topic.doc)

            ready_made = make(0)

            def send(i: int) -> None:
                # like the raw path's prebuilt bytes, a throughput run sends a message the
                # application already holds: what is timed is the runtime's serialisation,
                # transport, decoding, validation and dispatch; latency runs build each one fresh
                bus.publish(pub_topic, make(i) if paced_hz else ready_made)
        start = time.monotonic()
        for i in range(n):
            send(i)
            if paced_hz:  # sleep most of the gap: a spinning sender would steal the receiver's core
                target = start + (i + 1) / paced_hz
                while (left := target - time.monotonic()) > 0:
                    time.sleep(left if left > 2e-4 else 0)
        count, last, latencies = results.get(timeout=180)
        rate = count / (last - start)
    finally:
        session.close()
        proc.join(10)
    return rate, latencies


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values) * 1e3, q)) if values else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--small", type=int, default=200_000, help="small messages per throughput run")
    ap.add_argument("--images", type=int, default=2_000, help="images per throughput run")
    ap.add_argument("--latency", type=int, default=2_000, help="paced messages per latency run (1 kHz)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    rows = []
    figures: dict[str, float] = {}
    for kind, n in (("small", args.small), ("image", args.images)):
        rates: dict[str, list[float]] = {"raw": [], "runtime": []}
        for _ in range(args.repeats):
            for mode in ("raw", "runtime"):  # interleaved: both see the same machine noise
                rates[mode].append(run_case(kind, mode, n, None)[0])
        lat: dict[str, list[float]] = {}
        for mode in ("raw", "runtime"):
            lat[mode] = run_case(kind, mode, args.latency if kind == "small" else min(args.latency, 500),
                                 1000.0 if kind == "small" else 100.0)[1]
        med = {m: statistics.median(v) for m, v in rates.items()}
        ratio = med["runtime"] / med["raw"]
        figures[f"{kind}_ratio"] = round(ratio, 3)
        figures[f"{kind}_msgs_per_s_raw"] = round(med["raw"])
        figures[f"{kind}_msgs_per_s_runtime"] = round(med["runtime"])
        for mode in ("raw", "runtime"):
            figures[f"{kind}_p50_ms_{mode}"] = round(pct(lat[mode], 50), 3)
            figures[f"{kind}_p99_ms_{mode}"] = round(pct(lat[mode], 99), 3)
            rows.append((kind, mode, med[mode], pct(lat[mode], 50), pct(lat[mode], 99)))
        print(f"  {kind}: runtime/raw = {ratio:.3f}", flush=True)

    print(f"\n{'message':<8} {'path':<8} {'msgs/s (median)':>16} {'p50 ms':>8} {'p99 ms':>8}")
    for kind, mode, rate, p50, p99 in rows:
        print(f"{kind:<8} {mode:<8} {rate:>16,.0f} {p50:>8.3f} {p99:>8.3f}")
    figures["p99_ms_runtime"] = figures["small_p99_ms_runtime"]
    figures["p99_ms_raw"] = figures["small_p99_ms_raw"]
    figures["p99_added_ms"] = round(figures["p99_ms_runtime"] - figures["p99_ms_raw"], 3)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
