"""`cil transfer`: move what one robot knows to another over the network.

One command, two requests: it asks robot B's memory what it knows (``<B>/memory/export``, no
sequences), then asks it to import from robot A (``<B>/memory/import`` with ``source = A``: B's
memory fetches A's concept document itself), and prints what B knew before and after. The
concepts are named as the lesson the system serves (``lesson``) names them, and ``--concepts``
takes either names (anger) or effects (angry) of that lesson. Any Zenoh client can do the same
with the services (docs/wire.md).
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from cil.runtime.config import ConfigError
from cil.runtime.connect import add_connection_args

if TYPE_CHECKING:  # every cil command registers this one: its messages load when it runs
    from cil.behaviours.lesson import Lesson
    from cil.messages import ImportReply
    from cil.runtime.bus import Bus


def register(sub: Any) -> None:
    """`cil transfer` (entry point ``transfer`` of group ``cil.commands``)."""
    p = sub.add_parser("transfer", help="move one robot's concepts into another robot's memory",
                       description="Robot TO's memory imports the concepts of robot FROM's memory (both running "
                       "on one Zenoh network, under their own namespaces); prints what TO knew before and after.",
                       epilog="example (nao3 learns what nao1 knows; docs/fleet.md): "
                       "cil transfer --connect tcp/127.0.0.1:7447 --from nao1 --to nao3")
    p.add_argument("--from", dest="source", required=True, metavar="NS_A", help="namespace of the robot that knows")
    p.add_argument("--to", dest="target", required=True, metavar="NS_B", help="namespace of the robot that learns")
    p.add_argument("--concepts", nargs="+", metavar="CONCEPT", help="only these concepts, by name (anger) or effect "
                   "(angry) in the lesson the system serves")
    p.add_argument("--sequences", action="store_true",
                   help="send the prototypes' member sequences too (larger; otherwise B samples pseudo-members from "
                   "each prototype's HMM when it must retrain one; an exemplar always carries its demonstration)")
    p.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for each answer (default: %(default)s)")
    add_connection_args(p)
    p.set_defaults(run=run)


def describe(prototypes: dict[str, int], lesson: Lesson | None) -> str:
    def name(effect: str) -> str:
        concept = next((c.name for c in lesson.concept if c.effect == effect), None) if lesson else None
        return f"{concept} ({effect}" if concept else f"{effect} ("

    return ", ".join(f"{name(effect)}, {n} prototype{'s' if n != 1 else ''})"
                     for effect, n in prototypes.items()) or "nothing"


async def served_lesson(bus: Bus, timeout: float) -> Lesson | None:
    """The lesson the system serves (in any namespace); None if none is. Two different ones are refused."""
    from cil.messages import Keys
    from cil.runtime.schemas import Empty

    replies = await bus.request_all(Keys.LESSON, Empty(), Keys.LESSON.key("*"), timeout=min(timeout, 3.0))
    lessons = {r.lesson.model_dump_json(): r for r in replies}
    if len(lessons) > 1:
        sources = ", ".join(r.source for r in lessons.values())
        raise ConfigError(f"the network serves {len(lessons)} different lessons ({sources}): transfer between robots "
                          "taught by one lesson")
    return replies[0].lesson if replies else None


def effects_named(concepts: list[str] | None, lesson: Lesson | None) -> list[str] | None:
    """``--concepts`` as effect labels: names and effects of the lesson; as given when no lesson is served."""
    if concepts is None or lesson is None:
        return concepts
    by_name = {c.name: c.effect for c in lesson.concept}
    unknown = [c for c in concepts if c not in by_name and c not in lesson.effects]
    if unknown:
        raise ConfigError(f"--concepts: {unknown} are not in the system's lesson: name its concepts "
                          f"{list(by_name)} or their effects {list(lesson.effects)}")
    return [by_name.get(c, c) for c in concepts]


async def transfer(bus: Bus, source: str, target: str, concepts: list[str] | None, sequences: bool, timeout: float,
                   out: Callable[[str], None]) -> ImportReply:
    """Print what ``target`` knows, import ``source``'s concepts into it, print what it knows now."""
    from cil.messages import ExportRequest, ImportRequest, Keys

    lesson = await served_lesson(bus, timeout)
    effects = effects_named(concepts, lesson)
    before = await bus.request(Keys.MEMORY_EXPORT, ExportRequest(), namespace=target, timeout=timeout)
    out(f"{target} knew: {describe(before.prototypes_per_effect, lesson)}")
    reply = await bus.request(Keys.MEMORY_IMPORT, ImportRequest(source=source, effects=effects, sequences=sequences),
                              namespace=target, timeout=timeout)
    out(f"{target} imported from {source}: added {', '.join(reply.added) or 'none'}; merged "
        f"{', '.join(reply.merged) or 'none'}; {reply.prototypes_imported} prototypes, {reply.exemplars_imported} "
        f"exemplars, {reply.duplicates} already known")
    out(f"{target} knows: {describe(reply.prototypes_after, lesson)} (WM {reply.wm_size}, LTM {reply.ltm_size})")
    return reply


def run(args: argparse.Namespace) -> int:
    from cil.runtime.bus import Bus, RequestError
    from cil.runtime.connect import open_tool_session

    if args.source == args.target:
        raise ConfigError(f"--from and --to are both {args.source!r}: name two robots")

    async def main() -> int:
        session = await asyncio.to_thread(open_tool_session, args)
        bus = Bus(session, args.target, "cil-transfer")
        try:
            await asyncio.sleep(0.3)  # let declarations propagate
            await transfer(bus, args.source, args.target, args.concepts, args.sequences, args.timeout,
                           lambda line: print(line, flush=True))
            return 0
        except RequestError as exc:
            print(f"cil transfer: {exc}", file=sys.stderr, flush=True)
            return 1
        finally:
            await bus.close()
            await asyncio.to_thread(session.close)

    return asyncio.run(main())
