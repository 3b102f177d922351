"""Perception and the third agent: speed of the expression pipeline and three accuracies.

- frames_per_s: detect + crop + Eigenfaces on one core, held-out 160x120 frames;
- expression_accuracy: the full pipeline on held-out frames (a seed the gallery never saw), over
  every expression of the lesson, and per expression (per_expression);
- action_accuracy: the third agent's DTW recogniser on held-out recorded demonstrations;
- bus_effects_correct / bus_demos: a run through Zenoh (teacher, body, third agent,
  perception, all launched from one config in this process) in which each demonstration
  event should carry the effect the lesson expects.

    python benchmarks/perception.py [--lesson FILE] [--frames 1000] [--per-action 15] [--bus-per-action 3]

Last line: one JSON object.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import tempfile
import time
from pathlib import Path


from cil.experiment.perception import (action_accuracy, expression_accuracy, frames_per_s,  # noqa: E402
                                        held_out_demos, held_out_views, recognition_ms)
from cil.agents.perception.expression import ExpressionRecogniser  # noqa: E402
from cil.sim.action_recognition import ActionRecogniser  # noqa: E402
from cil.behaviours.lesson import DEFAULT_LESSON_PATH, Lesson, load_lesson  # noqa: E402
from cil.runtime.agent import Agent  # noqa: E402
from cil.runtime.config import parse_config  # noqa: E402
from cil.runtime.launcher import launch  # noqa: E402
from cil.messages import DemonstrationEvent, EvalLabel, Keys

SEEN: dict[str, list] = {"events": [], "labels": []}


class BusCollector(Agent):
    """Stands where the memory would: collects demonstration events (and the labels, to score)."""

    subscribes = (Keys.DEMONSTRATIONS, Keys.EVAL_LABELS)

    async def setup(self) -> None:
        self.bus.subscribe(Keys.DEMONSTRATIONS, self._event)
        self.bus.subscribe(Keys.EVAL_LABELS, self._label)

    async def _event(self, msg: DemonstrationEvent) -> None:
        SEEN["events"].append(msg)

    async def _label(self, msg: EvalLabel) -> None:
        SEEN["labels"].append(msg)


def bus_run(per_action: int, lesson_path: Path, lesson: Lesson) -> tuple[int, int, float]:
    config = {
        "namespace": "bench", "zenoh": {"listen": ["tcp/127.0.0.1:0"]}, "rerun": {"sink": "off"},
        "launch": {"processes": "single"}, "shared": {"lesson": str(lesson_path)},
        "agents": [
            {"name": "collector", "class": "__main__:BusCollector"},
            {"name": "body", "class": "cil.agents.body.agent:BodyAgent"},
            {"name": "responder", "class": "cil.agents.responder.agent:ResponderAgent"},
            {"name": "perception", "class": "cil.agents.perception.agent:PerceptionAgent"},
            {"name": "teacher", "class": "cil.agents.teacher.agent:TeacherAgent", "ends_run": True,
             "params": {"per_action": per_action, "seed": 7, "protocol": "train_all", "wait_for": "demonstration",
                        "announce_episodes": False,
                        "wait_for_agents": ["body", "responder", "perception", "collector"]}},
        ],
    }
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as run_dir:
        asyncio.run(launch(parse_config(config, "benchmark"), Path(run_dir), out=lambda _: None))
    seconds = time.perf_counter() - started
    truth = {label.demo_id: lesson.effect_of(label.action) for label in SEEN["labels"]}
    correct = sum(e.effect == truth.get(e.demo_id) for e in SEEN["events"])
    return correct, len(truth), seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lesson", type=Path, default=DEFAULT_LESSON_PATH, help="the lesson whose expressions and actions "
                    "are measured (default: Table I)")
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--per-action", type=int, default=15, help="held-out demonstrations per action")
    ap.add_argument("--bus-per-action", type=int, default=3, help="demonstrations per action through the bus")
    args = ap.parse_args()

    lesson = load_lesson(args.lesson)
    t = time.perf_counter()
    expressions = ExpressionRecogniser.rendered(lesson.faces)
    gallery_s = time.perf_counter() - t
    views = list(held_out_views(lesson.faces, args.frames))
    fps = frames_per_s(expressions, views)
    expr_acc = expression_accuracy(expressions, views)
    per_expression = {e: expression_accuracy(expressions, [v for v in views if v.expression == e])
                      for e in lesson.expressions}
    t = time.perf_counter()
    actions = ActionRecogniser.build(lesson.gestures_by_action, ranges=lesson.variation)
    templates_s = time.perf_counter() - t
    demos = held_out_demos(args.per_action, lesson=lesson)
    act_acc = action_accuracy(actions, demos)
    dtw_ms = recognition_ms(actions, demos)
    bus_correct, bus_demos, bus_s = bus_run(args.bus_per_action, args.lesson, lesson)

    rows = [
        ("expression pipeline", f"{fps:,.0f} frames/s", f"gallery built in {gallery_s:.1f} s"),
        ("expression accuracy", f"{100 * expr_acc:.2f} %", f"{len(views)} held-out frames"),
        *((f"  {name}", f"{100 * acc:.2f} %", "") for name, acc in per_expression.items()),
        ("action accuracy", f"{100 * act_acc:.2f} %", f"{len(demos)} held-out demonstrations, {dtw_ms:.1f} ms each"),
        ("action templates", f"{templates_s:.1f} s", "recorded in the third agent's own simulator"),
        ("effects over the bus", f"{bus_correct}/{bus_demos}", f"teacher->body->third agent->perception, {bus_s:.1f} s"),
    ]
    for name, value, note in rows:
        print(f"{name:<22} {value:>16}   {note}")
    print(json.dumps({"frames_per_s": round(fps, 1), "expression_accuracy": expr_acc,
                      "per_expression": per_expression, "action_accuracy": act_acc,
                      "bus_effects_correct": bus_correct, "bus_demos": bus_demos, "dtw_ms": round(dtw_ms, 2),
                      "bus_seconds": round(bus_s, 1), "held_out_frames": len(views), "held_out_demos": len(demos)}))


if __name__ == "__main__":
    main()
