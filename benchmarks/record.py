"""Recording and replay of the bus, measured in one run on loopback.

- ``record_ratio``: a spawned publisher bursts N joint-state-sized messages (congestion control
  BLOCK) at this process; received by a raw zenoh-python subscriber (a callback counting them),
  then by the recorder writing an MCAP file (runtime.bag.recorder): messages/s from the first
  received to the last one written, recorder over raw (medians of R alternating runs).
- ``record_overhead``: wall time of ``cil launch default`` with ``--record`` over without (medians of
  P alternating pairs).
- ``mb_per_min``: size of that run's ``bus.mcap`` per minute of recorded traffic.
- ``replay_msgs_per_s``: ``cil replay --fast`` of that whole recording into a raw subscriber.
- ``replay_equal``: ``cil replay A/bus.mcap --launch config/replay.toml --keys perception/demonstrations
  teacher/episodes eval/labels --fast`` gives the recorded run's accuracy, WM, LTM, prototypes and scores.

    python benchmarks/record.py [--messages N] [--repeats R] [--run-repeats P] [--skip-runs]

Last line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

from cil.runtime.agent import open_session  # noqa: E402
from cil.runtime.bag.mcapio import iter_messages, read_summary  # noqa: E402
from cil.runtime.agent import Agent  # noqa: E402
from cil.runtime.bag.recorder import Recorder  # noqa: E402
from cil.runtime.catalog import Catalog  # noqa: E402
from cil.runtime.config import RecordSettings, ZenohSettings  # noqa: E402
from cil.messages import JointState, Keys

NAMESPACE = "bench"
COMPARED = ("accuracy", "wm_size", "ltm_size", "prototypes_per_concept", "scores")


class BurstPublisher(Agent):
    """What the burst's raw publisher is: the recorder knows its key as it knows a configured class's."""

    publishes = (Keys.JOINT_STATES,)


def free_endpoint() -> str:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{sock.getsockname()[1]}"


def joint_state_payload() -> bytes:
    msg = JointState(stamp=12.345678, seq=123456, names=("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll"),
                     positions=(0.1234567, -0.2345678, 0.3456789, 1.2345678), hand=(0.1, -0.1, 0.05))
    return msg.model_dump_json().encode()


def publisher_main(endpoint: str, n: int, go: mp.Event, done: mp.Event) -> None:
    import zenoh

    session = open_session(ZenohSettings(connect=[endpoint]))
    publisher = session.declare_publisher(Keys.JOINT_STATES.key(NAMESPACE),
                                          congestion_control=zenoh.CongestionControl.BLOCK)
    payload = joint_state_payload()
    time.sleep(1.0)  # declarations settle
    go.wait()
    for _ in range(n):
        publisher.put(payload)
    done.set()
    time.sleep(0.5)
    publisher.undeclare()
    session.close()


def burst(mode: str, n: int, folder: Path) -> float:
    """Messages/s of one burst into a raw subscriber or the recorder."""
    import threading

    endpoint = free_endpoint()
    session = open_session(ZenohSettings(listen=[endpoint]))
    ctx = mp.get_context("spawn")
    go, done = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=publisher_main, args=(endpoint, n, go, done))
    proc.start()
    try:
        if mode == "raw":
            times: list[int] = []
            count = [0]
            finished = threading.Event()

            def on_sample(_sample) -> None:
                count[0] += 1
                if count[0] == 1:
                    times.append(time.perf_counter_ns())
                if count[0] == n:
                    times.append(time.perf_counter_ns())
                    finished.set()

            sub = session.declare_subscriber(f"{NAMESPACE}/**", on_sample)
            time.sleep(2.0)
            go.set()
            if not finished.wait(120):
                raise RuntimeError(f"raw subscriber got {count[0]} of {n}")
            sub.undeclare()
            return n / ((times[1] - times[0]) / 1e9)
        path = folder / "burst.mcap"
        recorder = Recorder(session, NAMESPACE, path, RecordSettings(enabled=True),
                            catalog=Catalog.of_classes([BurstPublisher]))
        recorder.start()
        time.sleep(2.0)
        go.set()
        deadline = time.monotonic() + 120
        while recorder.written < n and time.monotonic() < deadline:
            time.sleep(0.001)
        end_wall_ns = time.time_ns()
        stats = recorder.stop()
        if stats.messages != n:
            raise RuntimeError(f"recorder wrote {stats.messages} of {n}: {stats.line()}")
        first = next(iter_messages(path))[1].log_time
        return n / ((end_wall_ns - first) / 1e9)
    finally:
        proc.join(30)
        session.close()


def cil(*args: str, log: Path) -> tuple[int, float, str]:
    started = time.monotonic()
    with log.open("w") as fh:
        code = subprocess.run([sys.executable, "-m", "cil.runtime.cli", *args], cwd=REPO, stdout=fh,
                              stderr=subprocess.STDOUT).returncode
    return code, time.monotonic() - started, log.read_text()


def replay_rate(bag: Path) -> float:
    """``cil replay --fast`` of the whole file into a raw subscriber in this process."""
    endpoint = free_endpoint()
    router = open_session(ZenohSettings(mode="router", listen=[endpoint]))
    received = [0]
    sub = router.declare_subscriber("replayed/**", lambda _s: received.__setitem__(0, received[0] + 1))
    try:
        with tempfile.TemporaryDirectory() as tmp:
            code, _, out = cil("replay", str(bag), "--connect", endpoint, "--namespace", "replayed", "--fast",
                               log=Path(tmp) / "replay.log")
        if code != 0:
            raise RuntimeError(out)
        line = next(ln for ln in out.splitlines() if ln.startswith("replay: replayed"))
        sent = int(line.split()[2])
        time.sleep(0.5)
        if received[0] != sent:
            raise RuntimeError(f"replay sent {sent}, the subscriber got {received[0]}")
        return float(line.rsplit("(", 1)[1].split()[0])
    finally:
        sub.undeclare()
        router.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--messages", type=int, default=200_000, help="messages per burst")
    ap.add_argument("--repeats", type=int, default=3, help="bursts per mode (alternating)")
    ap.add_argument("--config", default="default", help="the run whose recording is measured")
    ap.add_argument("--out", type=Path, default=Path("runs/bench-record"), help="folder for the runs")
    ap.add_argument("--skip-runs", action="store_true", help="only the recorder-vs-raw bursts")
    ap.add_argument("--run-repeats", type=int, default=2, help="pairs of runs without/with --record")
    args = ap.parse_args()

    figures: dict = {}
    rates: dict[str, list[float]] = {"raw": [], "recorder": []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            for mode in rates:
                rates[mode].append(burst(mode, args.messages, Path(tmp)))
                print(f"burst {mode:<9} {rates[mode][-1]:>10.0f} msg/s", flush=True)
    raw, rec = statistics.median(rates["raw"]), statistics.median(rates["recorder"])
    figures.update(raw_msgs_per_s=round(raw), record_msgs_per_s=round(rec), record_ratio=round(rec / raw, 3))

    if not args.skip_runs:
        out = args.out.resolve()
        shutil.rmtree(out, ignore_errors=True)
        out.mkdir(parents=True)
        plain, recorded = [], []
        for k in range(args.run_repeats):  # alternating, so that a change in the machine's load hits both
            code, seconds, log = cil("launch", args.config, "--out", str(out / f"plain{k}"), log=out / f"plain{k}.log")
            assert code == 0, log
            plain.append(seconds)
            run = "A" if k == 0 else f"A{k}"
            code, seconds, log = cil("launch", args.config, "--record", "--out", str(out / run), log=out / f"{run}.log")
            assert code == 0, log
            recorded.append(seconds)
            if k == 0:
                record_line = [ln for ln in log.splitlines() if ln.startswith("record: ") and "dropped:" in ln][-1]
            print(f"run {k}: {plain[-1]:.1f} s plain, {recorded[-1]:.1f} s recorded; {record_line}", flush=True)
        plain_s, recorded_s = statistics.median(plain), statistics.median(recorded)
        bag = out / "A" / "bus.mcap"
        summary = read_summary(bag).summary.statistics
        minutes = (summary.message_end_time - summary.message_start_time) / 60e9
        code, replay_s, replay_log = cil(
            "replay", str(bag), "--launch", "config/replay.toml", "--keys", "perception/demonstrations",
            "teacher/episodes", "eval/labels", "--fast", "--out", str(out / "B"), log=out / "B.log")
        assert code == 0, replay_log
        a = json.loads((out / "A" / "results.json").read_text())
        b = json.loads((out / "B" / "results.json").read_text())
        equal = all([f[k] for f in a["folds"]] == [f[k] for f in b["folds"]] for k in COMPARED)
        figures.update(
            plain_run_s=round(plain_s, 1), recorded_run_s=round(recorded_s, 1),
            record_overhead=round(recorded_s / plain_s, 3),
            record_overhead_per_pair=[round(r / p, 3) for r, p in zip(recorded, plain)],
            bag_mb=round(bag.stat().st_size / 1e6, 2), recorded_minutes=round(minutes, 2),
            mb_per_min=round(bag.stat().st_size / 1e6 / minutes, 2), messages=summary.message_count,
            dropped=record_line.split("dropped: ", 1)[1],
            replay_launch_s=round(replay_s, 1), replay_equal=equal,
            replay_msgs_per_s=round(replay_rate(bag)))
    print()
    print(f"{'figure':<22} value")
    for name, value in figures.items():
        print(f"{name:<22} {value}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
