"""`cil teach`: hand a user's recordings to a running memory, one demonstration at a time.

Each demonstration goes to ``memory/learn``, which answers once it is learned and saved (the score
it got before learning: recognised right, wrong, or as nothing). The memory is idempotent by
``demo_id``, so each demonstration's id is derived from the demonstration itself: a second run, or
a run after one stopped half-way, teaches nothing twice. The memory answers an id it processed
before with the score recorded then; ``cil teach`` tells those apart by the memory's count of
learned demonstrations (``memory/snapshot``, asked after each answer: the memory saves itself
then, as it has just done after learning), which only a new one moves, and says "already
learned" (another teacher teaching the memory at the same moment could make one look new).
Asking again is safe, so a request nothing answers is asked again; an error reply is not.
"""

from __future__ import annotations

import argparse
import asyncio
import hashlib
import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cil.datasets.cli import add_reader_args
from cil.datasets.formats import FORMATS
from cil.runtime.connect import add_connection_args

if TYPE_CHECKING:
    import numpy as np

    from cil.behaviours.dataset import DemoDataset
    from cil.messages import DemonstrationEvent
    from cil.runtime.bus import Bus

ID_PREFIX = "teach-"
RETRY_PAUSE_S = 1.0  # between two attempts of a request no memory answered


def register(sub: Any) -> None:
    """`cil teach` (entry point ``teach`` of group ``cil.commands``)."""
    p = sub.add_parser("teach", help="teach a running memory the demonstrations of your recordings",
                       description="Read FILE (as cil experiment --dataset does) and send each demonstration to the "
                       "memory of the system at --connect (memory/learn), printing the score each got before it "
                       "was learned. Demonstrations learned before (by an earlier run) are not learned again.",
                       epilog="example (docs/datasets.md): cil teach my-demos/ --connect tcp/127.0.0.1:7447")
    p.add_argument("recording", metavar="FILE", help=FORMATS)
    add_reader_args(p)
    p.add_argument("--limit", type=int, metavar="N", help="teach only the first N demonstrations (a later run "
                   "teaches the others: the first N are then already learned)")
    p.add_argument("--timeout", type=float, default=60.0, metavar="S",
                   help="seconds to wait for each answer (default: %(default)s)")
    p.add_argument("--attempts", type=int, default=3, metavar="N", help="times to ask before giving up, when no "
                   "memory answers (asking again is safe: the memory learns a demonstration once) "
                   "(default: %(default)s)")
    add_connection_args(p)
    p.set_defaults(run=run)


def demo_id(sequence: np.ndarray, effect: str, joints: Sequence[str]) -> str:
    """An id made of what the demonstration is (its effect, joints and frames), not of where it
    sits: reordering a labels file or renaming a CSV teaches nothing twice, an edited demonstration
    is a new one. Opaque as the teacher's ids are (``behaviours.ids``): it spells no label."""
    import numpy as np

    from cil.behaviours.ids import opaque_ids

    digest = hashlib.sha256(json.dumps([effect, list(joints), list(sequence.shape)]).encode())
    digest.update(np.ascontiguousarray(sequence, dtype="<f8").tobytes())
    rng = np.random.default_rng(int.from_bytes(digest.digest()[:16], "little"))
    return opaque_ids(rng, 1, prefix=ID_PREFIX)[0]


def events(dataset: DemoDataset, path: Path) -> list[DemonstrationEvent]:
    """The dataset's demonstrations as the memory takes them; ``ConfigError`` for an effect the
    wire does not carry."""
    from pydantic import ValidationError

    from cil.messages import DemonstrationEvent
    from cil.runtime.config import ConfigError
    from cil.runtime.wire import NDArray

    out = []
    for k, (x, effect) in enumerate(zip(dataset.sequences, dataset.effect)):
        try:
            out.append(DemonstrationEvent(
                demo_id=demo_id(x, effect, dataset.joints), source="teacher", sequence=NDArray.from_numpy(x),
                joints=dataset.joints, effect=effect, confidence=1.0, stamp_begin=0.0,
                stamp_end=len(x) / dataset.rate_hz))
        except ValidationError:
            raise ConfigError(f"{path}: demonstration {k + 1}'s effect {effect!r} is not a label the memory takes "
                              "(lower case letters, digits, _ and -, starting with a letter, at most 32); rename it "
                              "in the recording's labels") from None
    return out


class TeachFailed(RuntimeError):
    """No memory answered, or it refused a demonstration; the message says which, and what to check."""


class Refused(TeachFailed):
    """The memory answered with an error: asking again would get the same."""


async def ask(bus: Bus, service: Any, request: Any, timeout: float, attempts: int) -> Any:
    """``service``'s answer to ``request``, asked up to ``attempts`` times while nothing answers
    (silence, or Zenoh's own timeout); ``Refused`` at once for the memory's error reply."""
    from pydantic import ValidationError

    from cil.runtime.schemas import ErrorReport

    key = service.key(bus.namespace)
    for attempt in range(attempts):
        if attempt:
            await asyncio.sleep(RETRY_PAUSE_S)
        replies = await bus.query(key, request, timeout=timeout)
        if replies and replies[0].ok is not None:
            return service.reply.model_validate_json(replies[0].ok.payload.to_bytes())
        if replies:
            try:
                report = ErrorReport.model_validate_json(replies[0].err.payload.to_bytes())
            except ValidationError:
                continue  # Zenoh's own "Timeout": no answer in time
            raise Refused(f"{key} refused it: {report.error.removeprefix('refused: ')}")
    raise TeachFailed(f"no answer on {key} (asked {attempts} times, {timeout:g} s each): is the memory agent running "
                      f"in namespace {bus.namespace!r}? cil status --connect ENDPOINT lists the agents")


@dataclass
class Taught:
    """What a run of ``teach`` did."""

    learned: int = 0
    already: int = 0
    right: int = 0
    wrong: int = 0


async def teach(bus: Bus, demos: list[DemonstrationEvent], timeout: float, attempts: int,
                out: Callable[[str], None]) -> Taught:
    """Send each demonstration to ``memory/learn`` in order, printing its score as it comes."""
    from cil.messages import Keys
    from cil.runtime.schemas import Empty

    async def learned_count() -> int:
        return (await ask(bus, Keys.SNAPSHOT, Empty(), timeout, attempts)).state.demonstrations

    taught = Taught()
    count = await learned_count()
    for k, event in enumerate(demos, start=1):
        head = f"{k}/{len(demos)} {event.demo_id} ({event.effect}, {event.sequence.shape[0]} frames)"
        try:
            score = await ask(bus, Keys.MEMORY_LEARN, event, timeout, attempts)
        except Refused as exc:
            raise Refused(f"demonstration {head}: {exc}") from exc
        now = await learned_count()
        scored = f"score {score.score:+d}, recognised as {score.predicted or 'nothing'}"
        if now > count:
            taught.learned += 1
            taught.right += score.score > 0
            taught.wrong += score.score < 0
            out(f"{head}: learned; {scored} before learning")
        else:
            taught.already += 1
            out(f"{head}: already learned ({scored} then)")
        count = now
    return taught


def run(args: argparse.Namespace) -> int:
    from cil.datasets.cli import read_from_args
    from cil.runtime.bus import Bus
    from cil.runtime.config import ConfigError
    from cil.runtime.connect import open_tool_session

    if args.limit is not None and args.limit < 1:
        raise ConfigError(f"--limit {args.limit}: teach at least 1 demonstration")
    if args.attempts < 1:
        raise ConfigError(f"--attempts {args.attempts}: ask at least once")
    dataset = read_from_args(args.recording, args)
    demos = events(dataset, Path(args.recording))[:args.limit]
    print(f"{args.recording}: {len(dataset)} demonstrations; teaching {len(demos)} to the memory of "
          f"{args.namespace!r}", flush=True)

    async def main() -> int:
        session = await asyncio.to_thread(open_tool_session, args)
        bus = Bus(session, args.namespace, "cil-teach")
        try:
            taught = await teach(bus, demos, args.timeout, args.attempts, lambda line: print(line, flush=True))
        except TeachFailed as exc:
            print(f"cil teach: {exc}", file=sys.stderr, flush=True)
            return 1
        finally:
            await bus.close()
            await asyncio.to_thread(session.close)
        print(f"taught {len(demos)}: {taught.learned} learned now ({taught.right} recognised right before learning, "
              f"{taught.wrong} wrong), {taught.already} already learned", flush=True)
        return 0

    return asyncio.run(main())
