"""`cil enrol`: teach perception a person's faces from the robot's camera, on a running system.

The robot reads the third person's reactions with Eigenfaces, which must have seen that person's
faces. ``cil enrol`` joins the system (as ``cil teach`` does), takes the lesson in force (its lesson
service, or ``--lesson``), and asks for each expression perception must read (``Lesson.expressions``:
neutral and the faces of the lesson's concepts; love is the caress, not a face): it prints
``show <expression>``, puts the same on ``perception/enrol/prompt`` (``EnrolPrompt``, for a screen
before the person, or the stand-in's scripted person) and keeps frames of ``scene/view`` in which a
face is found. In a terminal it waits for Enter before each expression and keeps ``--frames`` of
them; without one (or with ``--each-s``) it takes each expression for a fixed time and keeps
``--frames`` spread over it. ``agents.perception.enrolment`` trains the face space and writes the
file that perception's ``faces`` param names. Decoding, face finding and training run off the
event loop.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from collections.abc import Awaitable, Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cil.runtime.connect import add_connection_args

if TYPE_CHECKING:
    import numpy as np

    from cil.behaviours.lesson import Lesson
    from cil.messages import CameraFrame
    from cil.runtime.bus import Bus

#: seconds each expression is taken for without a terminal, when --each-s does not say
DEFAULT_EACH_S = 10.0
#: how long the lesson service is waited for
LESSON_TIMEOUT_S = 3.0
#: Eigenfaces kept, as perception's rendered gallery keeps (``PerceptionParams.n_components``)
DEFAULT_COMPONENTS = 50
#: after opening the session, before the first prompt: the subscribers' routes being set up
JOIN_S = 0.3


def register(sub: Any) -> None:
    """`cil enrol` (entry point ``enrol`` of group ``cil.commands``)."""
    p = sub.add_parser("enrol", help="enrol a person's faces from the robot's camera for perception to read",
                       description="For each expression of the lesson in force (neutral and its concepts' faces), ask "
                       "the person before the robot to show it (printed, and on perception/enrol/prompt), keep N "
                       "frames of scene/view in which a face is found, then train Eigenfaces on them into FILE, "
                       "for perception's faces param. In a terminal it waits for Enter before each expression; "
                       "without one, or with --each-s, it takes each for a fixed time.",
                       epilog="example (docs/ros2.md): cil enrol --connect tcp/127.0.0.1:7447 --out me.npz")
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="the enrolment file to write (.npz)")
    p.add_argument("--frames", type=int, default=40, metavar="N", help="frames with a face kept per expression "
                   "(default: %(default)s; 40 read 98.4 %% of held-out rendered faces, docs/ros2.md)")
    p.add_argument("--each-s", type=float, metavar="SECONDS", help="take each expression for this long, without "
                   f"waiting for Enter (default without a terminal: {DEFAULT_EACH_S:g})")
    p.add_argument("--lesson", type=Path, metavar="FILE", help="the lesson whose faces to enrol, or table1 "
                   "(default: the one the system serves)")
    p.add_argument("--settle-s", type=float, default=1.0, metavar="SECONDS", help="after each prompt, frames "
                   "are not taken for this long: the face changing (default: %(default)s)")
    p.add_argument("--timeout", type=float, default=60.0, metavar="SECONDS", help="in a terminal: the longest "
                   "an expression may take to give N frames (default: %(default)s)")
    p.add_argument("--components", type=int, metavar="K", help="Eigenfaces kept, fewer than all the frames kept "
                   f"(default: {DEFAULT_COMPONENTS}, or half the frames when they are fewer)")
    add_connection_args(p)
    p.set_defaults(run=run)


async def lesson_to_enrol(bus: Bus, path: Path | None, out: Callable[[str], None]) -> tuple[Lesson, str]:
    """The lesson whose faces are enrolled and where it came from: ``path``, else the system's, else
    Table I (said, since perception of a system that serves another one would refuse the file)."""
    from cil.behaviours.lesson import DEFAULT_LESSON_PATH, load_lesson
    from cil.messages import Keys
    from cil.runtime.bus import RequestError
    from cil.runtime.schemas import Empty

    if path is not None:
        return load_lesson(path), str(path)
    deadline = asyncio.get_running_loop().time() + LESSON_TIMEOUT_S
    while True:  # asked again while nothing answers: a session just opened may not reach the service yet
        try:
            reply = await bus.request(Keys.LESSON, Empty(), timeout=LESSON_TIMEOUT_S)
        except RequestError as exc:
            if asyncio.get_running_loop().time() < deadline:
                await asyncio.sleep(JOIN_S)
                continue
            out(f"no lesson served in namespace {bus.namespace!r} ({exc}): enrolling Table I's faces "
                "(--lesson FILE for another)")
            return load_lesson(DEFAULT_LESSON_PATH), "table1"
        return reply.lesson, reply.source


def spread(items: Sequence[Any], n: int) -> list[Any]:
    """``n`` of ``items`` evenly spread over them (all when there are no more than ``n``): frames kept
    from the whole time an expression was held, not its first moments."""
    import numpy as np

    if len(items) <= n:
        return list(items)
    return [items[int(i)] for i in np.linspace(0, len(items) - 1, n).round()]


async def take_faces(bus: Bus, expressions: Sequence[str], frames: int, each_s: float | None, settle_s: float,
                     timeout_s: float, out: Callable[[str], None],
                     ready: Callable[[], Awaitable[None]] | None = None) -> dict[str, list[np.ndarray]]:
    """Ask for each expression in turn and keep its face crops from ``scene/view``: ``frames`` within
    ``timeout_s`` after ``ready()`` (the person pressed Enter), or, with ``each_s``, ``frames`` spread
    over ``each_s`` seconds."""
    from cil.agents.perception.expression import face_crop
    from cil.messages import EnrolPrompt, Keys
    from cil.runtime.schemas import Delivery

    views: asyncio.Queue[CameraFrame] = asyncio.Queue()
    taking = asyncio.Event()  # frames are kept only while one expression is taken: none pile up meanwhile

    async def on_view(frame: CameraFrame) -> None:
        if taking.is_set():
            views.put_nowait(frame)

    bus.subscribe(Keys.SCENE_VIEW, on_view, delivery=Delivery.LOSSLESS, depth=256)
    loop = asyncio.get_running_loop()
    kept: dict[str, list[np.ndarray]] = {}
    for index, expression in enumerate(expressions, start=1):
        head = f"show {expression} ({index}/{len(expressions)})"
        if ready is not None:
            out(f"{head}, then press Enter")
            await ready()
        else:
            out(f"{head} for {settle_s + each_s:g} s")
        taking_s = each_s if each_s is not None else timeout_s
        bus.publish(Keys.ENROL_PROMPT, EnrolPrompt(expression=expression, index=index, count=len(expressions),
                                                   hold_s=settle_s + taking_s))
        await asyncio.sleep(settle_s)  # the face before this one, or none: not this expression's
        taking.set()
        crops: list[np.ndarray] = []
        seen, step = 0, max(1, frames // 4)
        deadline = loop.time() + taking_s
        while (each_s is not None or len(crops) < frames) and (left := deadline - loop.time()) > 0:
            try:
                frame = await asyncio.wait_for(views.get(), left)
            except TimeoutError:
                break
            seen += 1
            crop = await asyncio.to_thread(lambda f=frame: face_crop(f.image.to_bgr()))
            if crop is not None:
                crops.append(crop)
                if len(crops) % step == 0:
                    out(f"  {expression}: a face in {len(crops)} of {seen} frames")
        taking.clear()
        while not views.empty():  # came while the last were cut out: past this expression's time
            views.get_nowait()
        kept[expression] = spread(crops, frames)
        out(f"  {expression}: kept {len(kept[expression])} frames ({len(crops)} with a face of {seen})")
    return kept


def run(args: argparse.Namespace) -> int:
    from cil.agents.perception.enrolment import EnrolmentError, save_enrolment, train_enrolment
    from cil.messages.perception import MAX_HOLD_S
    from cil.runtime.bus import Bus
    from cil.runtime.config import ConfigError
    from cil.runtime.connect import open_tool_session

    if args.frames < 2:
        raise ConfigError(f"--frames {args.frames}: keep at least 2 frames of each expression")
    for flag, value in (("--each-s", args.each_s), ("--timeout", args.timeout)):
        if value is not None and value <= 0:
            raise ConfigError(f"{flag} {value}: give a time > 0 s")
    if args.settle_s < 0:
        raise ConfigError(f"--settle-s {args.settle_s}: give a time >= 0 s")
    if args.settle_s + max(args.each_s or 0.0, args.timeout) > MAX_HOLD_S:
        raise ConfigError(f"--settle-s, --each-s and --timeout: an expression is asked for at most {MAX_HOLD_S:g} s")
    interactive = args.each_s is None and sys.stdin.isatty()
    each_s = None if interactive else args.each_s or DEFAULT_EACH_S

    def say(line: str) -> None:
        print(line, flush=True)

    async def enter() -> None:
        await asyncio.to_thread(sys.stdin.readline)

    async def main() -> int:
        session = await asyncio.to_thread(open_tool_session, args)
        bus = Bus(session, args.namespace, "cil-enrol")
        try:
            lesson, source = await lesson_to_enrol(bus, args.lesson, say)
            total = args.frames * len(lesson.expressions)
            # half the frames at most by default: a camera gives the same picture twice, and K must not
            # reach the rank of the frames kept
            components = args.components or min(DEFAULT_COMPONENTS, total // 2)
            if not 1 <= components < total:  # said before the person shows anything
                raise ConfigError(f"--components {components}: give 1 to {total - 1}, fewer than the {total} frames "
                                  f"kept ({args.frames} of each of {len(lesson.expressions)} expressions)")
            say(f"enrolling the faces of lesson {source}: {', '.join(lesson.expressions)}; "
                f"{args.frames} frames each" + ("" if interactive else f", {each_s:g} s each"))
            await asyncio.sleep(JOIN_S)
            crops = await take_faces(bus, lesson.expressions, args.frames, each_s, args.settle_s, args.timeout, say,
                                     enter if interactive else None)
        finally:
            await bus.close()
            await asyncio.to_thread(session.close)
        try:
            enrolment = await asyncio.to_thread(train_enrolment, crops, source, min_frames=args.frames,
                                                n_components=components)
        except EnrolmentError as exc:
            print(f"cil enrol: {exc}; nothing written", file=sys.stderr, flush=True)
            return 1
        await asyncio.to_thread(save_enrolment, args.out, enrolment)
        say(f"wrote {args.out}: {len(enrolment.expressions)} expressions x {args.frames} frames; give it to "
            f"perception as faces = \"{args.out}\"")
        return 0

    return asyncio.run(main())
