"""Soak: a long life for the memory. Stream demonstrations into it as fast as it learns them, beside
a 100 Hz joint stream on the bus, and watch whether anything grows with its age.

The memory and perception agents run as launched processes (as in a real run); this script
publishes demonstration events with at most ``--window`` not yet learned at a time (the memory's
learning pace sets the rate), and joint states at ``--joint-hz``, which perception buffers.
Demonstrations cycle through the recorded dataset with a little noise, so concepts keep
absorbing and consolidating. It compares the memory at ``--mark`` demonstrations (after warm-up)
with the memory at the end:

- learning latency per demonstration: the median time between consecutive learned
  demonstrations over ``--span`` of them around the mark and over the last ``--span``;
- snapshot write time: the memory's snapshot (``memory/CURRENT``: memory file and bookkeeping)
  is copied at the mark and at the end; after the run both are written again by the agent's own
  ``SnapshotStore.write``, alternately, in the same conditions (median of ``--repeats``);
- resident memory (VmRSS) of each agent at start, at the mark and at the end;
- lost and duplicated scores.

    python benchmarks/soak.py [--demos 2000] [--mark 1000] [--plot docs/soak.png]

Prints progress and a table; the last line is one JSON object: ``latency_ratio_end_1k``,
``snapshot_ms_1k``, ``snapshot_ms_end``, ``rss_growth_mb_memory`` (end minus mark), ``lost``,
``duplicates``, ... Roughly 12-16 demonstrations a second on a shared 2-core machine.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

from cil.agents.memory.snapshots import SnapshotStore  # noqa: E402
from cil.runtime.agent import open_session  # noqa: E402
from cil.runtime.bus import Bus  # noqa: E402
from cil.runtime.config import ZenohSettings  # noqa: E402
from cil.runtime.launcher import free_tcp_port  # noqa: E402
from cil.messages import DemonstrationEvent, JointState, Keys, MemoryState, RecognitionScore
from cil.runtime.wire import NDArray  # noqa: E402

CONFIG = """namespace = "soak"
[zenoh]
listen = ["{endpoint}"]
[rerun]
sink = "off"
[[agents]]
name = "memory"
class = "cil.agents.memory.agent:MemoryAgent"
params = {{ regenerate = false }}
[[agents]]
name = "perception"
class = "cil.agents.perception.agent:PerceptionAgent"
params = {{ per_expression = 30 }}
"""


def rss_mb(pid: int) -> float:
    match = re.search(r"VmRSS:\s+(\d+) kB", Path(f"/proc/{pid}/status").read_text())
    return round(int(match.group(1)) / 1024, 1) if match else float("nan")


def copy_snapshot(folder: Path, dest: Path) -> None:
    """Copy the current snapshot generation (retrying: the memory replaces it as it learns)."""
    for _ in range(50):
        try:
            shutil.copytree(SnapshotStore(folder).current(), dest)
            return
        except (FileNotFoundError, shutil.Error):
            shutil.rmtree(dest, ignore_errors=True)
            time.sleep(0.01)
    raise RuntimeError(f"could not copy a snapshot generation from {folder}")


def snapshot_write_ms(copies: list[Path], repeats: int) -> list[float]:
    """Median time the agent's SnapshotStore takes to write each copied snapshot, interleaved."""
    loaded = [SnapshotStore(c.parent).read(c) for c in copies]
    times: list[list[float]] = [[] for _ in copies]
    with tempfile.TemporaryDirectory() as tmp:
        store = SnapshotStore(Path(tmp))
        for _ in range(repeats):
            for k, (memory, state) in enumerate(loaded):
                started = time.perf_counter()
                store.write(memory, state)
                times[k].append(time.perf_counter() - started)
    return [round(1000 * statistics.median(t), 2) for t in times]


def median_interval_ms(learned_at: list[float], first: int, last: int) -> float:
    """Median time between consecutive learned demonstrations numbered first..last (1-based)."""
    first, last = max(first, 2), min(last, len(learned_at))
    gaps = np.diff(learned_at[first - 2:last])
    return round(1000 * float(np.median(gaps)), 1) if len(gaps) else float("nan")


async def soak(n_demos: int, window: int, joint_hz: float, mark: int) -> dict:
    from cil.sim.recording import record_dataset

    dataset = record_dataset(per_action=15, seed=0)
    rng = np.random.default_rng(0)
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "soak.toml"
        cfg.write_text(CONFIG.format(endpoint=endpoint))
        run_dir = Path(tmp) / "run"
        proc = subprocess.Popen([sys.executable, "-m", "cil.runtime.cli", "launch", str(cfg), "--out", str(run_dir)],
                                cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        pids: dict[str, int] = {}
        while len(pids) < 2:
            line = proc.stdout.readline()
            if not line:
                raise RuntimeError("the system did not come up")
            if match := re.search(r"up: (\w+) \(pid (\d+)\)", line):
                pids[match.group(1)] = int(match.group(2))
        session = open_session(ZenohSettings(connect=[endpoint]))
        bus = Bus(session, "soak", "soak-feeder")
        scored: set[str] = set()
        duplicates = 0
        consolidations = 0
        learned_at: list[float] = []  # when the k-th demonstration was learned (index k - 1)
        last_state: dict[str, MemoryState] = {}
        rss: dict[str, dict[str, float]] = {name: {} for name in pids}
        copies: dict[str, Path] = {}
        sent = 0
        learned_now = asyncio.Condition()

        def take(moment: str) -> None:
            for name, pid in pids.items():
                rss[name][moment] = rss_mb(pid)

        async def on_score(score: RecognitionScore) -> None:
            nonlocal duplicates
            if score.demo_id in scored:
                duplicates += 1
            scored.add(score.demo_id)

        async def on_state(state: MemoryState) -> None:
            nonlocal consolidations
            previous = last_state.get("s")
            consolidations += bool(state.consolidating and (previous is None or not previous.consolidating))
            last_state["s"] = state
            now = time.perf_counter()
            while len(learned_at) < state.demonstrations:
                learned_at.append(now)
                if len(learned_at) == mark:  # after warm-up: the reference point
                    take("mark")
                    copies["mark"] = Path(tmp) / "snapshot-mark"
                    await asyncio.to_thread(copy_snapshot, run_dir / "memory", copies["mark"])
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
                curve.append({"t": round(time.perf_counter() - started, 1), "learned": learned(),
                              **{f"rss_{n}": rss_mb(p) for n, p in pids.items()}})
                if len(curve) % 30 == 0:
                    print(f"  {curve[-1]['t']:>7.0f} s  {learned():>6} learned  "
                          + "  ".join(f"{n} {curve[-1][f'rss_{n}']} MB" for n in pids), file=sys.stderr, flush=True)
                await asyncio.sleep(1.0)

        try:
            await asyncio.sleep(1.0)
            take("start")
            tasks = [asyncio.create_task(joints()), asyncio.create_task(sampler())]
            started = time.perf_counter()
            for k in range(n_demos):
                async with learned_now:  # the memory's learning pace sets the rate
                    await learned_now.wait_for(lambda: sent - learned() < window)
                sent += 1
                i = k % len(dataset)
                x = dataset.sequences[i] + rng.normal(0, 0.005, dataset.sequences[i].shape)
                bus.publish(Keys.DEMONSTRATIONS, DemonstrationEvent(
                    demo_id=f"soak-{k:06d}", source="teacher", sequence=NDArray.from_numpy(x), joints=dataset.joints,
                    effect=dataset.effect[i], confidence=1.0, stamp_begin=0, stamp_end=0))
            deadline = time.perf_counter() + 60 + n_demos
            while (len(scored) < n_demos or learned() < n_demos) and time.perf_counter() < deadline:
                await asyncio.sleep(0.05)
            elapsed = time.perf_counter() - started
            await asyncio.sleep(1.0)  # the last snapshot is written after the last state
            take("end")
            copies["end"] = Path(tmp) / "snapshot-end"
            copy_snapshot(run_dir / "memory", copies["end"])
            stop.set()
            await asyncio.gather(*tasks)
        finally:
            await bus.close()
            session.close()
            proc.terminate()
            proc.wait(15)
        ledger_mb = round((run_dir / "memory" / "ledger.jsonl").stat().st_size / 2**20, 1)
        compared = [copies.get("mark", copies["end"]), copies["end"]]
        snapshot_ms = snapshot_write_ms(compared, repeats=9)
        snapshot_kb = [round(sum(f.stat().st_size for f in c.iterdir()) / 1024, 1) for c in compared]
        members = [sum(len(e.members) for e in m._state.wm + m._state.ltm)
                   for m, _ in (SnapshotStore(c.parent).read(c) for c in compared)]
    span = max(10, min(200, mark // 2))
    latency_1k = median_interval_ms(learned_at, mark - span // 2, mark + span // 2)
    latency_end = median_interval_ms(learned_at, len(learned_at) - span + 1, len(learned_at))
    state = last_state.get("s")
    out = {"demos": n_demos, "mark": mark, "window": window, "joint_hz": joint_hz, "seconds": round(elapsed, 1),
           "demos_per_s": round(learned() / elapsed, 1), "lost": n_demos - len(scored), "learned": learned(),
           "duplicates": duplicates, "consolidations": consolidations,
           "wm": state.wm_size if state else None, "ltm": state.ltm_size if state else None,
           "latency_ms_1k": latency_1k, "latency_ms_end": latency_end,
           "latency_ratio_end_1k": round(latency_end / latency_1k, 3),
           "snapshot_ms_1k": snapshot_ms[0], "snapshot_ms_end": snapshot_ms[1],
           "snapshot_ratio_end_1k": round(snapshot_ms[1] / snapshot_ms[0], 3), "snapshot_kb_1k": snapshot_kb[0],
           "snapshot_kb_end": snapshot_kb[1], "member_sequences_1k": members[0], "member_sequences_end": members[1],
           "ledger_mb": ledger_mb}
    for name, moments in rss.items():
        out[f"rss_mb_{name}"] = moments
        out[f"rss_growth_mb_{name}"] = round(moments["end"] - moments.get("mark", moments["start"]), 1)
    out["curve"] = curve
    out["learned_at"] = [round(t - started, 3) for t in learned_at]
    return out


def plot(result: dict, path: Path) -> None:
    """Learning time per demonstration and each agent's resident memory against the memory's age."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    learned_at = np.asarray(result["learned_at"])
    gaps = np.diff(learned_at) * 1000
    width = max(1, min(200, len(gaps) // 20))
    rolling = [float(np.median(gaps[max(0, k - width):k + 1])) for k in range(len(gaps))]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ax1.plot(np.arange(2, len(learned_at) + 1), rolling)
    ax1.axvline(result["mark"], color="grey", linestyle=":")
    ax1.set_ylabel(f"ms per demonstration\n(median of {width})")
    ax1.set_ylim(bottom=0)
    ax1.set_title(f"Soak: {result['learned']} demonstrations, {result['lost']} lost, {result['duplicates']} "
                  f"duplicated; latency end/{result['mark']} = {result['latency_ratio_end_1k']}, snapshot "
                  f"{result['snapshot_ms_1k']} -> {result['snapshot_ms_end']} ms", fontsize=9)
    for key in result["curve"][0]:
        if key.startswith("rss_"):
            ax2.plot([c["learned"] for c in result["curve"]], [c[key] for c in result["curve"]],
                     label=key.removeprefix("rss_"))
    ax2.axvline(result["mark"], color="grey", linestyle=":")
    ax2.set_xlabel("demonstrations learned")
    ax2.set_ylabel("resident memory (MB)")
    ax2.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos", type=int, default=2000, help="demonstrations to stream (the issue's run: 20000)")
    ap.add_argument("--mark", type=int, default=1000,
                    help="the reference point after warm-up (capped at half of --demos)")
    ap.add_argument("--window", type=int, default=16, help="demonstrations sent but not yet learned, at most")
    ap.add_argument("--joint-hz", type=float, default=100.0)
    ap.add_argument("--plot", type=Path, help="write the curve as a PNG (e.g. docs/soak.png)")
    args = ap.parse_args()
    if args.demos < 20:
        ap.error("--demos must be at least 20")
    mark = min(args.mark, args.demos // 2)
    result = asyncio.run(soak(args.demos, args.window, args.joint_hz, mark))
    if args.plot:
        plot(result, args.plot)
    print(f"{'':>24} {'at ' + str(mark):>12} {'at end':>12}")
    print(f"{'ms per demonstration':>24} {result['latency_ms_1k']:>12} {result['latency_ms_end']:>12}")
    print(f"{'snapshot write (ms)':>24} {result['snapshot_ms_1k']:>12} {result['snapshot_ms_end']:>12}")
    print(f"{'snapshot size (kB)':>24} {result['snapshot_kb_1k']:>12} {result['snapshot_kb_end']:>12}")
    print(f"{'member sequences held':>24} {result['member_sequences_1k']:>12} {result['member_sequences_end']:>12}")
    for key, value in result.items():
        if key.startswith("rss_mb_"):
            print(f"{key.removeprefix('rss_mb_') + ' RSS (MB)':>24} {value.get('mark', ''):>12} {value['end']:>12}"
                  f"   (start {value['start']})")
    print(f"\n{result['demos']} demonstrations in {result['seconds']} s ({result['demos_per_s']}/s), lost "
          f"{result['lost']}, duplicated {result['duplicates']}, learned {result['learned']}, "
          f"{result['consolidations']} consolidations; WM {result['wm']}, LTM {result['ltm']}; ledger "
          f"{result['ledger_mb']} MB")
    del result["learned_at"]
    result["curve"] = result["curve"][:: max(1, len(result["curve"]) // 40)]
    print(json.dumps(result))


if __name__ == "__main__":
    main()
