"""How the end of a launched run reaches those who joined it: ``<ns>/run/state``.

The launcher publishes ``RunState`` on its durable key when the run starts (``running``) and when
it ends (``finished``, with how). Agents it launched it stops itself; an agent attached with
``cil attach`` follows the key (the runtime subscribes for it, ``serve_agent``) and stops when the
run it joined finishes, unless ``--stay``; ``cil record --until-finished`` ends on it. Durable, so
one that joins late still learns where the run is from the launcher's cache.

``RunEnd`` is the rule, pure: the first run seen running is the one joined, and only its
``finished`` ends it (a recording replayed into the system carries another run's states); a
``finished`` seen before any ``running`` means the run was over before one joined.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
from collections.abc import Awaitable, Callable
from typing import TypeVar

import zenoh
from pydantic import ValidationError

from cil.runtime.bus import Bus
from cil.runtime.durable import DurableSubscriber
from cil.runtime.schemas import RunState, RuntimeKeys

T = TypeVar("T")


class RunEnd:
    """Which ``RunState`` ends the run one joined."""

    def __init__(self) -> None:
        self.joined: str | None = None

    def ends(self, state: RunState) -> bool:
        if state.phase == "running":
            if self.joined is None:
                self.joined = state.run
            return False
        return self.joined is None or state.run == self.joined


async def until_run_ends(bus: Bus, main: Awaitable[T], log: logging.Logger) -> RunState | None:
    """Await ``main`` until it returns (its result is dropped) or the run this bus's namespace
    runs finishes: then cancel it and return that state."""
    rule, finished = RunEnd(), asyncio.get_running_loop().create_future()

    async def follow(state: RunState) -> None:
        if rule.ends(state) and not finished.done():
            finished.set_result(state)

    bus.subscribe(RuntimeKeys.RUN_STATE, follow)
    work = asyncio.ensure_future(main)
    try:
        await asyncio.wait({work, finished}, return_when=asyncio.FIRST_COMPLETED)
    except asyncio.CancelledError:
        await _cancel(work)
        raise
    if work.done():
        work.result()  # the agent's own end, or its error
        return None
    state = finished.result()
    log.info("the run %s finished (%s): stopping", state.run, state.reason or "no reason given")
    await _cancel(work)
    return state


async def _cancel(work: asyncio.Future) -> None:
    work.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await work


def watch_run_end(session: zenoh.Session, namespace: str, ended: Callable[[RunState], None]) -> DurableSubscriber:
    """Call ``ended(state)`` once, on a Zenoh thread, when the run of ``namespace`` finishes (for a
    tool without an event loop, ``cil record``). Undeclare the returned subscriber when done."""
    rule, once = RunEnd(), threading.Event()
    log = logging.getLogger("cil.run_state")

    def on_sample(sample: zenoh.Sample) -> None:
        try:
            state = RunState.model_validate_json(sample.payload.to_bytes())
        except ValidationError as exc:
            log.warning("ignored a run state that does not decode on %s: %s", sample.key_expr, exc)
            return
        if rule.ends(state) and not once.is_set():
            once.set()
            ended(state)

    return DurableSubscriber(session, RuntimeKeys.RUN_STATE.key(namespace), on_sample,
                             depth=RuntimeKeys.RUN_STATE.depth)
