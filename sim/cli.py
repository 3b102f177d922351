"""`cil record-demos`: record the demonstration dataset through the simulated body."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser("record-demos", help="record the demonstration dataset through the simulated NAO",
                       description="Guide the simulated NAO's arm through every action of the lesson and "
                       "record its measured joint angles (the .npz format in README).")
    p.add_argument("--per-action", type=int, default=15, help="demonstrations per action (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of every demonstration's variation")
    p.add_argument("--rate", type=float, default=50.0, help="perception rate, Hz (default: %(default)s)")
    p.add_argument("--lesson", type=Path, help="lesson file: its concepts, actions and gestures (default: Table I, "
                   "docs/lessons.md)")
    p.add_argument("--out", type=Path, required=True, help="output .npz file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from cil.behaviours.lesson import default_lesson, load_lesson
    from cil.sim.recording import record_dataset

    lesson = load_lesson(args.lesson) if args.lesson else default_lesson()
    total = args.per_action * len(lesson.actions)
    started = time.perf_counter()
    live = sys.stderr.isatty()  # one updating line on a terminal, plain lines in a log

    def progress(line: str) -> None:
        done = int(line.split("/", 1)[0])
        if done % len(lesson.actions) == 0 or done == total:
            print(f"\rrecording {done}/{total}" if live else f"recording {done}/{total}",
                  end="" if live else "\n", file=sys.stderr, flush=True)

    dataset = record_dataset(per_action=args.per_action, seed=args.seed, rate_hz=args.rate, lesson=lesson,
                             progress=progress)
    path = dataset.save(args.out)
    seconds = time.perf_counter() - started
    motion = sum(len(s) for s in dataset.sequences) / dataset.rate_hz
    if live:
        print(file=sys.stderr)
    print(f"wrote {path}: {len(dataset)} demonstrations, {motion:.0f} s of motion in {seconds:.1f} s "
          f"({motion / seconds:.0f}x real time)")
    return 0
