"""Soak: stream demonstrations into the memory as fast as it accepts them, with a 100 Hz joint
stream on the bus, and watch for loss, backlog and memory growth.

The memory and perception agents run as launched processes (as in a real run); this script
publishes demonstration events with at most ``--window`` not yet learned at a time (the memory's
learning pace sets the rate), and joint states at ``--joint-hz``, which perception buffers. Every second
it samples each agent's resident memory (VmRSS) and the backlog. Demonstrations cycle through
the recorded dataset with a little noise, so concepts keep absorbing and consolidating.

    python benchmarks/soak.py [--demos 2000] [--window 16] [--joint-hz 100]

Last line: one JSON object: demos_per_s, lost, duplicates, rss_mb (first/last/max per agent),
rss_growth_mb over the second half, consolidations, ...
"""

from __future__ import annotations

import argparse
import asyncio
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from runtime.agent import open_session  # noqa: E402
from runtime.bus import Bus  # noqa: E402
from runtime.config import ZenohSettings  # noqa: E402
from runtime.launcher import free_tcp_port  # noqa: E402
from runtime.schemas import DemonstrationEvent, JointState, Keys, MemoryState, RecognitionScore  # noqa: E402
from runtime.wire import NDArray  # noqa: E402

CONFIG = """namespace = "soak"
[zenoh]
listen = ["{endpoint}"]
[rerun]
sink = "off"
[[agents]]
name = "memory"
class = "agents.memory.agent:MemoryAgent"
params = {{ regenerate = false }}
[[agents]]
name = "perception"
class = "agents.perception.agent:PerceptionAgent"
params = {{ per_expression = 30 }}
"""


def rss_mb(pid: int) -> float:
    match = re.search(r"VmRSS:\s+(\d+) kB", Path(f"/proc/{pid}/status").read_text())
    return int(match.group(1)) / 1024 if match else float("nan")


async def soak(n_demos: int, window: int, joint_hz: float) -> dict:
    from sim.recording import record_dataset

    dataset = record_dataset(per_action=15, seed=0)
    rng = np.random.default_rng(0)
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "soak.toml"
        cfg.write_text(CONFIG.format(endpoint=endpoint))
        proc = subprocess.Popen([sys.executable, "-m", "runtime.cli", "launch", str(cfg), "--out", tmp], cwd=REPO,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        pids: dict[str, int] = {}
        while len(pids) < 2:
            line = proc.stdout.readline()
            if not line:
                raise RuntimeError("the system did not come up")
            if match := re.match(r"up: (\w+) \(pid (\d+)\)", line):
                pids[match.group(1)] = int(match.group(2))
        session = open_session(ZenohSettings(connect=[endpoint]))
        bus = Bus(session, "soak", "soak-feeder")
        scored: dict[str, float] = {}
        duplicates = 0
        consolidations = 0
        last_state: dict[str, MemoryState] = {}

        sent = 0
        learned_now = asyncio.Condition()

        async def on_score(score: RecognitionScore) -> None:
            nonlocal duplicates
            if score.demo_id in scored:
                duplicates += 1
                return
            scored[score.demo_id] = time.perf_counter()

        async def on_state(state: MemoryState) -> None:
            nonlocal consolidations
            previous = last_state.get("s")
            consolidations += bool(state.consolidating and (previous is None or not previous.consolidating))
            last_state["s"] = state
            async with learned_now:
                learned_now.notify_all()

        def learned() -> int:
            return last_state["s"].demonstrations if last_state else 0

        bus.subscribe(Keys.SCORES, on_score)
        bus.subscribe(Keys.MEMORY_STATE, on_state, depth=100_000)
        curve: list[dict] = []
        stop = asyncio.Event()

        async def joints() -> None:
            seq, period = 0, 1.0 / joint_hz
            start = time.perf_counter()
            while not stop.is_set():
                bus.publish(Keys.JOINT_STATES, JointState(stamp=seq * period, seq=seq, names=dataset.joints,
                                                          positions=(0.1, -0.2, 1.2, 0.9)))
                seq += 1
                await asyncio.sleep(max(0.0, start + seq * period - time.perf_counter()))

        async def sampler() -> None:
            started = time.perf_counter()
            while not stop.is_set():
                curve.append({"t": round(time.perf_counter() - started, 1), "scored": len(scored),
                              **{f"rss_{n}": round(rss_mb(p), 1) for n, p in pids.items()}})
                await asyncio.sleep(1.0)

        try:
            await asyncio.sleep(1.0)
            tasks = [asyncio.create_task(joints()), asyncio.create_task(sampler())]
            started = time.perf_counter()
            for k in range(n_demos):
                async with learned_now:  # the memory's learning pace sets the rate
                    await learned_now.wait_for(lambda: sent - learned() < window)
                sent += 1
                i = k % len(dataset)
                x = dataset.sequences[i] + rng.normal(0, 0.005, dataset.sequences[i].shape)
                bus.publish(Keys.DEMONSTRATIONS, DemonstrationEvent(
                    demo_id=f"soak-{k:05d}", source="teacher", sequence=NDArray.from_numpy(x), joints=dataset.joints,
                    effect=dataset.effect[i], confidence=1.0, stamp_begin=0, stamp_end=0))
            deadline = time.perf_counter() + 60 + n_demos
            while (len(scored) < n_demos or learned() < n_demos) and time.perf_counter() < deadline:
                await asyncio.sleep(0.05)
            elapsed = time.perf_counter() - started
            stop.set()
            await asyncio.gather(*tasks)
        finally:
            await bus.close()
            session.close()
            proc.terminate()
            proc.wait(15)
    half = curve[len(curve) // 2:]
    out = {"demos": n_demos, "window": window, "joint_hz": joint_hz, "seconds": round(elapsed, 1),
           "demos_per_s": round(learned() / elapsed, 1), "lost": n_demos - len(scored), "learned": learned(),
           "duplicates": duplicates, "consolidations": consolidations,
           "wm": last_state["s"].wm_size if last_state else None, "ltm": last_state["s"].ltm_size if last_state else None}
    for name in pids:
        values = [c[f"rss_{name}"] for c in curve]
        out[f"rss_mb_{name}"] = {"first": values[0], "last": values[-1], "max": max(values)}
        out[f"rss_growth_mb_{name}"] = round(half[-1][f"rss_{name}"] - half[0][f"rss_{name}"], 1) if half else 0.0
    out["curve"] = curve[:: max(1, len(curve) // 40)]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos", type=int, default=2000)
    ap.add_argument("--window", type=int, default=16, help="demonstrations sent but not yet learned, at most")
    ap.add_argument("--joint-hz", type=float, default=100.0)
    args = ap.parse_args()
    result = asyncio.run(soak(args.demos, args.window, args.joint_hz))
    print(f"{'t (s)':>6} {'scored':>7} " + " ".join(f"{k:>16}" for k in result["curve"][0] if k.startswith("rss")))
    for point in result["curve"]:
        print(f"{point['t']:>6} {point['scored']:>7} " + " ".join(f"{v:>13} MB" for k, v in point.items()
                                                                 if k.startswith("rss")))
    print(f"\n{result['demos']} demonstrations in {result['seconds']} s ({result['demos_per_s']}/s), lost "
          f"{result['lost']}, learned {result['learned']}, {result['consolidations']} consolidations; WM "
          f"{result['wm']}, LTM {result['ltm']}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
