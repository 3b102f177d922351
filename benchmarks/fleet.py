"""Fleet benchmark: how long a knowledge transfer takes, how well a fleet does, how learning scales.

1. ``transfer_ms``: robot B's memory imports a 9-prototype memory from robot A over Zenoh (the
   ``<B>/memory/import`` request naming ``A``: B fetches A's document, decodes and merges it),
   median of ``--repeats`` imports into fresh memories, without and with member sequences; the
   baseline is the same memory saved and loaded from disk in-process (``ConceptMemory.save/load``).
2. ``accuracy_min``: the lowest held-out accuracy over the robots of a fleet run: ``--fleet
   RUN/fleet.json`` reads a finished `cil launch config/fleet.toml`, else the small fleet of
   tests/test_live_fleet.py is launched now.
3. Scaling: N = 1, 2, 4 robots (memory agents, each its own process and namespace) on one router,
   each learning a stream of ``--demos`` demonstrations at once; ``learn_per_s`` is the total
   demonstrations learned per second for each N (ratio against N = 1), and every robot is asked to
   recognise a sequence every 0.2 s meanwhile: recognition p99 per robot.

    python benchmarks/fleet.py [--demos 108] [--repeats 5] [--fleet runs/x/fleet.json]

Last line: one JSON object with transfer_ms, accuracy_min, learn_per_s, recognition_p99_ms, ...
The machine is shared (2 cores): read medians and ratios.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

from cil.agents.memory import ConceptMemory  # noqa: E402
from cil.agents.memory.agent import MemoryAgent  # noqa: E402
from cil.agents.memory.snapshots import SnapshotStore  # noqa: E402
from cil.behaviours.protocol import fold_plan  # noqa: E402
from cil.runtime.agent import AgentContext, open_session, serve_agent  # noqa: E402
from cil.runtime.bus import Bus  # noqa: E402
from cil.runtime.config import ZenohSettings, parse_config  # noqa: E402
from cil.runtime.launcher import Launcher, free_tcp_port  # noqa: E402
from cil.messages import DemonstrationEvent, ImportRequest, Keys, MemoryState, RecognizeRequest
from cil.runtime.wire import NDArray  # noqa: E402

JOINTS = ("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll")


def nine_prototype_memory(dataset) -> ConceptMemory:
    """Fold 1's training set of the simulated NAO's demonstrations, learned offline: 9 prototypes."""
    memory = ConceptMemory(seed=0)
    for i in fold_plan(dataset.action, 5, 0)[0].train_order:
        memory.observe(dataset.sequences[i], dataset.effect[i])
    return memory


async def transfer_times(memory: ConceptMemory, repeats: int, tmp: Path) -> dict:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    router = open_session(ZenohSettings(mode="router", listen=[endpoint]))
    peer = ZenohSettings(connect=[endpoint])
    tasks = []

    async def start(namespace: str, restore: ConceptMemory | None) -> None:
        folder = tmp / namespace
        if restore is not None:
            SnapshotStore(folder).write(restore, {"episode": "b", "demonstrations": 1, "joints": list(JOINTS),
                                                  "processed": {}, "marks_done": []})
        ready = asyncio.get_running_loop().create_future()
        context = AgentContext(name="memory", cls_path="cil.agents.memory.agent:MemoryAgent", namespace=namespace,
                               zenoh=peer, run_dir=tmp)
        tasks.append(asyncio.create_task(serve_agent(MemoryAgent, context, MemoryAgent.Params(
            snapshot=folder, regenerate=False), ready=ready.set_result)))
        await asyncio.wait_for(ready, 30)
        await asyncio.sleep(0.5)  # let its queryables reach the router before anyone asks

    session = open_session(peer)
    bus = Bus(session, "bench", "bench")
    out: dict = {}
    try:
        await start("teacher-robot", memory)
        for sequences in (False, True):
            times = []
            for k in range(repeats):
                target = f"learner-{int(sequences)}-{k}"
                await start(target, None)
                began = time.perf_counter()
                reply = await bus.request(Keys.MEMORY_IMPORT, ImportRequest(source="teacher-robot",
                                                                            sequences=sequences),
                                          namespace=target, timeout=120)
                times.append(1000 * (time.perf_counter() - began))
                assert reply.ltm_size == memory.ltm_size, reply
            out["with_sequences" if sequences else "without_sequences"] = float(np.median(times))
        size = len(json.dumps(memory.export_concepts())), len(json.dumps(memory.export_concepts(include_sequences=True)))
        out["document_kb"] = {"without_sequences": round(size[0] / 1024), "with_sequences": round(size[1] / 1024)}
        disk = []
        for k in range(repeats):
            began = time.perf_counter()
            ConceptMemory.load(memory.save(tmp / f"disk-{k}.npz"))
            disk.append(1000 * (time.perf_counter() - began))
        out["baseline_save_load_ms"] = float(np.median(disk))
    finally:
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        await bus.close()
        session.close()
        router.close()
    return out


def fleet_accuracy(path: Path | None, tmp: Path) -> tuple[float, list[dict], str]:
    if path is None:  # the small fleet of the test, launched now
        sys.path.insert(0, str(REPO))  # tests/ is not installed: the small fleet is its helper
        from tests.test_live_fleet import small_fleet

        endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        run_dir = tmp / "fleet-run"
        print("launching the small fleet (3 robots) ...", flush=True)
        subprocess.run([sys.executable, "-m", "cil.runtime.cli", "launch", str(small_fleet(tmp, endpoint)), "--out",
                        str(run_dir)], cwd=REPO, check=True, stdout=subprocess.DEVNULL)
        path, source = run_dir / "fleet.json", "small fleet (tests/test_live_fleet.py)"
    else:
        source = str(path)
    robots = json.loads(path.read_text())["robots"]
    rows = [{k: r[k] for k in ("namespace", "taught", "accuracy", "ltm_size", "regeneration_success_rate")}
            for r in robots]
    return min(r["accuracy"] for r in robots), rows, source


SCALING_CONFIG = """namespace = "bench"
[zenoh]
listen = ["{endpoint}"]
[rerun]
sink = "off"
[launch]
shutdown_timeout_s = 10
{agents}
"""
ROBOT = """[[agents]]
name = "memory"
namespace = "{ns}"
class = "cil.agents.memory.agent:MemoryAgent"
params = {{ regenerate = false }}
"""


async def scaling(n_robots: int, n_demos: int, dataset, tmp: Path) -> dict:
    """N memory processes on one router, each sent the same stream at once; learned/s and p99."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    names = [f"r{k + 1}" for k in range(n_robots)]
    text = SCALING_CONFIG.format(endpoint=endpoint, agents="".join(ROBOT.format(ns=ns) for ns in names))
    import tomllib

    config = parse_config(tomllib.loads(text), "scaling")
    launcher = Launcher(config, tmp / f"scaling-{n_robots}", out=lambda _: None)
    (tmp / f"scaling-{n_robots}").mkdir(parents=True, exist_ok=True)
    running = asyncio.create_task(launcher.run())
    session = open_session(ZenohSettings(connect=[endpoint]))
    bus = Bus(session, "bench", "bench")
    robots = {ns: Bus(session, ns, "bench") for ns in names}  # publishes into, and sees the agents of, each
    learned = {ns: 0 for ns in names}
    latencies: dict[str, list[float]] = {ns: [] for ns in names}

    def on_state(ns: str):
        async def handle(state: MemoryState) -> None:
            learned[ns] = state.demonstrations
        return handle

    try:
        for ns in names:
            bus.subscribe(Keys.MEMORY_STATE, on_state(ns), key=Keys.MEMORY_STATE.pattern(ns), depth=10_000)
        deadline = time.monotonic() + 120
        while not all([await robots[ns].live_agents(timeout=0.5) == ["memory"] for ns in names]):
            if time.monotonic() > deadline:
                raise RuntimeError("the memories did not come up")
            await asyncio.sleep(0.2)
        await asyncio.sleep(0.5)
        order = np.random.default_rng(0).permutation(len(dataset))[:n_demos]
        probe = NDArray.from_numpy(dataset.sequences[0])
        stop = asyncio.Event()

        async def prober(ns: str) -> None:
            while not stop.is_set():
                began = time.perf_counter()
                await bus.request(Keys.RECOGNIZE, RecognizeRequest(sequence=probe), namespace=ns, timeout=30)
                latencies[ns].append(1000 * (time.perf_counter() - began))
                await asyncio.sleep(0.2)

        started = time.perf_counter()
        for k, i in enumerate(order):
            for ns in names:
                robots[ns].publish(Keys.DEMONSTRATIONS, DemonstrationEvent(
                    demo_id=f"s-{k:04d}", source="teacher", sequence=NDArray.from_numpy(dataset.sequences[i]),
                    joints=JOINTS, effect=dataset.effect[i], confidence=1.0, stamp_begin=0, stamp_end=0))
        probers = [asyncio.create_task(prober(ns)) for ns in names]
        while min(learned.values()) < n_demos:
            if time.perf_counter() - started > 60 + 10 * n_demos * n_robots:
                raise RuntimeError(f"learned only {learned} of {n_demos} each")
            await asyncio.sleep(0.05)
        elapsed = time.perf_counter() - started
        stop.set()
        await asyncio.gather(*probers)
    finally:
        for robot in robots.values():
            await robot.close()
        await bus.close()
        session.close()
        launcher.request_stop("benchmark done")
        await running
    return {"robots": n_robots, "seconds": elapsed, "learn_per_s": n_robots * n_demos / elapsed,
            "recognition_p99_ms": {ns: float(np.percentile(v, 99)) for ns, v in latencies.items() if v},
            "recognitions": {ns: len(v) for ns, v in latencies.items()}}


async def main_async(args: argparse.Namespace) -> dict:
    from cil.sim.recording import record_dataset

    print("recording the demonstrations (simulated NAO, 135) ...", flush=True)
    dataset = record_dataset(per_action=15, seed=0)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        memory = nine_prototype_memory(dataset)
        print(f"memory to transfer: {memory.ltm_size} prototypes, {memory.wm_size} exemplars", flush=True)
        transfer = await transfer_times(memory, args.repeats, tmp)
        runs = []
        for n in (1, 2, 4):
            print(f"scaling: {n} robot(s) learning {args.demos} demonstrations each ...", flush=True)
            runs.append(await scaling(n, args.demos, dataset, tmp))
        accuracy_min, robots, source = await asyncio.to_thread(fleet_accuracy, args.fleet, tmp)
    base = runs[0]["learn_per_s"]
    return {
        "transfer_ms": transfer["without_sequences"],
        "transfer_ms_with_sequences": transfer["with_sequences"],
        "transfer_vs_save_load": transfer["without_sequences"] / transfer["baseline_save_load_ms"],
        "baseline_save_load_ms": transfer["baseline_save_load_ms"],
        "document_kb": transfer["document_kb"],
        "prototypes": memory.ltm_size,
        "accuracy_min": accuracy_min,
        "fleet": robots,
        "fleet_source": source,
        "learn_per_s": {str(r["robots"]): r["learn_per_s"] for r in runs},
        "learn_per_s_vs_1": {str(r["robots"]): r["learn_per_s"] / base for r in runs},
        "recognition_p99_ms": {str(r["robots"]): r["recognition_p99_ms"] for r in runs},
        "demos_per_robot": args.demos,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos", type=int, default=108, help="demonstrations each robot learns in the scaling runs")
    ap.add_argument("--repeats", type=int, default=5, help="imports timed per variant (median)")
    ap.add_argument("--fleet", type=Path, help="fleet.json of a finished fleet run (default: run the small fleet)")
    args = ap.parse_args()
    result = asyncio.run(main_async(args))
    print(f"\ntransfer of a {result['prototypes']}-prototype memory: {result['transfer_ms']:.0f} ms "
          f"({result['document_kb']['without_sequences']} KB), with sequences {result['transfer_ms_with_sequences']:.0f}"
          f" ms ({result['document_kb']['with_sequences']} KB); save+load from disk {result['baseline_save_load_ms']:.0f}"
          f" ms")
    print(f"\nfleet ({result['fleet_source']}):")
    print(f"{'robot':<8} {'taught':>6} {'accuracy':>9} {'LTM':>4} {'regeneration':>13}")
    for r in result["fleet"]:
        print(f"{r['namespace']:<8} {r['taught']:>6} {r['accuracy']:>9.1%} {r['ltm_size']:>4} "
              f"{r['regeneration_success_rate']:>13.0%}")
    print(f"\n{'robots':>6} {'learned/s':>10} {'vs N=1':>7} {'recognition p99 per robot (ms)':>32}")
    for n, rate in result["learn_per_s"].items():
        p99 = ", ".join(f"{v:.0f}" for v in result["recognition_p99_ms"][n].values())
        print(f"{n:>6} {rate:>10.2f} {result['learn_per_s_vs_1'][n]:>7.2f} {p99:>32}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
