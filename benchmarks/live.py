"""The live system: wall time of the default and paper runs, recognition latency while the
memory consolidates, and robustness to a third agent that reacts wrongly.

1. `cil launch config/default.toml` and `config/paper.toml` (Rerun off, so the figure is the
   system's own time), wall clock of the whole command, and what results.json says.
2. Latency: a memory agent alone is fed the 135 recorded demonstrations at a steady rate by
   this process; latency = demonstration event published -> its score received, split by
   whether the memory was consolidating at that moment (its state says so). A score waits for
   every demonstration before it to be learned (docs/memory.md, score semantics), so at a rate
   faster than learning this includes the queue. Beside it, a ``memory/recognize`` request made
   whenever the memory is consolidating: answered from the settled memory, it must not wait.
3. Noise: the default run with the third agent wrong (or silent) 5 % and 10 % of the time.

    python benchmarks/live.py [--skip-paper] [--rate 20]

Last line: one JSON object with paper_run_seconds, latency_p50_ms, latency_p99_ms,
accuracy_noise_5, accuracy_noise_10, ...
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
import tomllib
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

from cil.runtime.agent import open_session  # noqa: E402
from cil.runtime.bus import Bus  # noqa: E402
from cil.runtime.config import ZenohSettings  # noqa: E402
from cil.runtime.launcher import free_tcp_port  # noqa: E402
from cil.messages import DemonstrationEvent, EpisodeMark, Keys, MemoryState, RecognitionScore, RecognizeRequest
from cil.runtime.wire import NDArray  # noqa: E402


def launch(config_text: str, run_dir: Path) -> tuple[float, dict]:
    path = run_dir.with_suffix(".toml")
    path.write_text(config_text)
    started = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "cil.runtime.cli", "launch", str(path), "--out", str(run_dir),
                           "--rerun", "off"], cwd=REPO, capture_output=True, text=True)
    seconds = time.perf_counter() - started
    if proc.returncode != 0:
        raise RuntimeError(f"{path} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return seconds, json.loads((run_dir / "results.json").read_text())


def with_params(config_text: str, agent: str, extra: str) -> str:
    """Add `extra` (TOML inline-table items) to one agent's params in a config text."""
    pattern = re.compile(r'(name = "' + agent + r'"\nclass = "[^"]+"\n)(params = \{ )?')
    match = pattern.search(config_text)
    if match.group(2):
        return config_text[:match.end()] + extra + ", " + config_text[match.end():]
    return config_text[:match.end()] + f"params = {{ {extra} }}\n" + config_text[match.end():]


async def latency_run(rate_hz: float) -> dict:
    """Feed a lone memory agent recorded demonstrations; time event -> score."""
    from cil.sim.recording import record_dataset

    dataset = record_dataset(per_action=15, seed=0)
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "memory.toml"
        cfg.write_text(f'namespace = "lat"\n[zenoh]\nlisten = ["{endpoint}"]\n[rerun]\nsink = "off"\n'
                       '[[agents]]\nname = "memory"\nclass = "cil.agents.memory.agent:MemoryAgent"\n')
        proc = subprocess.Popen([sys.executable, "-m", "cil.runtime.cli", "launch", str(cfg), "--out", tmp], cwd=REPO,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        session = open_session(ZenohSettings(connect=[endpoint]))
        bus = Bus(session, "lat", "bench")
        sent: dict[str, float] = {}
        got: dict[str, float] = {}
        consolidating_at: dict[str, bool] = {}
        state = {"consolidating": False}

        async def on_score(score: RecognitionScore) -> None:
            got[score.demo_id] = time.perf_counter()

        async def on_state(msg: MemoryState) -> None:
            state["consolidating"] = msg.consolidating

        bus.subscribe(Keys.SCORES, on_score)
        bus.subscribe(Keys.MEMORY_STATE, on_state)
        recognize_ms: list[float] = []
        probe = RecognizeRequest(sequence=NDArray.from_numpy(dataset.sequences[0]))
        try:
            while "memory" not in await bus.live_agents(timeout=0.5):
                await asyncio.sleep(0.2)
            await asyncio.sleep(0.5)
            bus.publish(Keys.EPISODES, EpisodeMark(episode="lat", phase="begin", demos=len(dataset)))
            order = np.random.default_rng(0).permutation(len(dataset))
            for k, i in enumerate(order):
                demo_id = f"lat-{k:04d}"
                event = DemonstrationEvent(demo_id=demo_id, source="teacher", episode="lat", learn=True,
                                           sequence=NDArray.from_numpy(dataset.sequences[i]), joints=dataset.joints,
                                           effect=dataset.effect[i], confidence=1.0, stamp_begin=0, stamp_end=0)
                consolidating_at[demo_id] = state["consolidating"]
                sent[demo_id] = time.perf_counter()
                bus.publish(Keys.DEMONSTRATIONS, event)
                if state["consolidating"]:
                    started = time.perf_counter()
                    await bus.request(Keys.RECOGNIZE, probe, timeout=10)
                    recognize_ms.append(1e3 * (time.perf_counter() - started))
                await asyncio.sleep(max(0.0, sent[demo_id] + 1.0 / rate_hz - time.perf_counter()))
            deadline = time.perf_counter() + 30
            while len(got) < len(sent) and time.perf_counter() < deadline:
                await asyncio.sleep(0.05)
        finally:
            await bus.close()
            session.close()
            proc.terminate()
            proc.wait(10)
    all_ms = [1e3 * (got[d] - sent[d]) for d in sent if d in got]
    during = [1e3 * (got[d] - sent[d]) for d in sent if d in got and consolidating_at[d]]
    return {"all": all_ms, "during": during, "lost": len(sent) - len(all_ms), "recognize": recognize_ms}


def pct(values: list[float], q: float) -> float:
    return round(float(np.percentile(values, q)), 2) if values else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--skip-paper", action="store_true", help="skip the five-fold run")
    ap.add_argument("--rate", type=float, default=20.0, help="demonstrations per second in the latency run")
    args = ap.parse_args()
    default_text = (REPO / "config/default.toml").read_text()
    tomllib.loads(default_text)
    figures: dict[str, float] = {}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        seconds, res = launch(default_text, tmp / "default")
        figures["default_run_seconds"] = round(seconds, 1)
        rows.append(("default run (1 fold)", seconds, res))
        if not args.skip_paper:
            seconds, res = launch((REPO / "config/paper.toml").read_text(), tmp / "paper")
            figures["paper_run_seconds"] = round(seconds, 1)
            figures["paper_accuracy"] = res["accuracy_mean"]
            figures["paper_ltm"] = [f["ltm_size"] for f in res["folds"]]
            figures["paper_regeneration_success_rate"] = res["regeneration_success_rate"]
            rows.append(("paper run (5 folds)", seconds, res))
        for rate in (0.05, 0.10):
            text = with_params(default_text, "responder", f"error_rate = {rate}")
            seconds, res = launch(text, tmp / f"noise{int(rate * 100)}")
            key = f"noise_{int(rate * 100)}"
            figures[f"accuracy_{key}"] = res["accuracy_mean"]
            figures[f"ltm_{key}"] = res["ltm_mean"]
            figures[f"prototypes_{key}"] = res["folds"][0]["prototypes_per_concept"]
            rows.append((f"third agent wrong {int(rate * 100)} %", seconds, res))
    latency = asyncio.run(latency_run(args.rate))
    figures.update(latency_p50_ms=pct(latency["during"], 50), latency_p99_ms=pct(latency["during"], 99),
                   latency_all_p50_ms=pct(latency["all"], 50), latency_all_p99_ms=pct(latency["all"], 99),
                   latency_samples_during_consolidation=len(latency["during"]), latency_lost=latency["lost"],
                   recognize_during_consolidation_p50_ms=pct(latency["recognize"], 50),
                   recognize_during_consolidation_p99_ms=pct(latency["recognize"], 99))

    print(f"{'run':<26} {'seconds':>8} {'accuracy':>9} {'WM':>6} {'LTM':>6} {'regen':>6}")
    for name, seconds, res in rows:
        print(f"{name:<26} {seconds:>8.1f} {100 * res['accuracy_mean']:>8.1f}% {res['wm_mean']:>6.1f} "
              f"{res['ltm_mean']:>6.1f} {100 * res['regeneration_success_rate']:>5.0f}%")
    print(f"\nrecognition latency at {args.rate:g} demos/s: during consolidation p50 {figures['latency_p50_ms']} ms, "
          f"p99 {figures['latency_p99_ms']} ms ({len(latency['during'])} samples); all p50 "
          f"{figures['latency_all_p50_ms']} ms, p99 {figures['latency_all_p99_ms']} ms; lost {latency['lost']}")
    print(f"memory/recognize while consolidating: p50 {figures['recognize_during_consolidation_p50_ms']} ms, p99 "
          f"{figures['recognize_during_consolidation_p99_ms']} ms ({len(latency['recognize'])} requests)")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
