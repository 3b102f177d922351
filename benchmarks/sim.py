"""Benchmark of the simulated NAO: how much faster than real time the dataset is recorded.

Run from the repository root: ``python benchmarks/sim.py [--runs 3] [--per-action 15]``.
Records the demonstration dataset (9 actions x per-action demos) a few times and reports the
median wall time as a multiple of the motion's real duration. Also reports the cost of one
camera frame and the recording's fidelity: the mean and 95th-percentile gap, in joint angle,
between the default physics step and a 1 kHz reference with 50 solver iterations (same demos).
The last line is one JSON object (``realtime_factor``, ...) for CI or a README to pick up.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np


from cil.behaviours.gestures import draw_variation  # noqa: E402
from cil.behaviours.lesson import default_lesson  # noqa: E402
from cil.sim.nao import NaoSim, SimConfig  # noqa: E402
from cil.sim.recording import demo_rng, record_dataset, record_demonstration  # noqa: E402

REFERENCE = SimConfig(time_step_s=1.0 / 1000.0, solver_iterations=50, ik_iterations=4)
FIDELITY_DEMOS_PER_ACTION = 2
CAMERA_FRAMES = 50


def fidelity(config: SimConfig) -> tuple[float, float]:
    """Mean and 95th percentile |q - q_reference| (rad) over a few demos of every action."""
    gaps = []
    lesson = default_lesson()
    with NaoSim(config) as fast, NaoSim(REFERENCE) as reference:
        for k in range(FIDELITY_DEMOS_PER_ACTION):
            for action in lesson.actions:
                gesture = lesson.gesture_of(action)
                variation = draw_variation(gesture, demo_rng(0, action, k))
                q = record_demonstration(fast, gesture, variation)
                gaps.append(np.abs(q - record_demonstration(reference, gesture, variation)).ravel())
    all_gaps = np.concatenate(gaps)
    return float(all_gaps.mean()), float(np.percentile(all_gaps, 95))


def camera_ms() -> float:
    with NaoSim() as sim:
        sim.reset_hand_at([0.17, -0.04, 0.20])
        started = time.perf_counter()
        for _ in range(CAMERA_FRAMES):
            sim.camera_image()
        return (time.perf_counter() - started) / CAMERA_FRAMES * 1e3


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--per-action", type=int, default=15)
    args = parser.parse_args(argv)

    config = SimConfig()
    walls, factors, motion, frames, demos = [], [], 0.0, 0, 0
    for run in range(args.runs):
        started = time.perf_counter()
        dataset = record_dataset(per_action=args.per_action, seed=run, config=config)
        walls.append(time.perf_counter() - started)
        motion = sum(len(s) - 1 for s in dataset.sequences) / dataset.rate_hz
        factors.append(motion / walls[-1])
        frames, demos = sum(len(s) for s in dataset.sequences), len(dataset)
        print(f"run {run + 1}/{args.runs}: {demos} demos, {motion:.1f} s of motion in {walls[-1]:.2f} s", file=sys.stderr)
    wall = statistics.median(walls)
    gap_mean, gap_p95 = fidelity(config)
    result = {
        "realtime_factor": round(statistics.median(factors), 1),
        "dataset_seconds": round(wall, 3),
        "motion_seconds_last_run": round(motion, 1),
        "demonstrations": demos,
        "frames": frames,
        "time_step_s": config.time_step_s,
        "solver_iterations": config.solver_iterations,
        "ik_iterations": config.ik_iterations,
        "gap_to_1khz_mean_rad": round(gap_mean, 4),
        "gap_to_1khz_p95_rad": round(gap_p95, 4),
        "camera_frame_ms": round(camera_ms(), 2),
    }
    width = max(map(len, result))
    print(f"{'simulated NAO recording':<{width}}  value")
    for key, value in result.items():
        print(f"{key:<{width}}  {value}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
