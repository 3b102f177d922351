"""Cut demonstrations out of the robot's continuous joint-state stream, by begin/end marks.

Joint states and the teacher's marks travel on different keys, so a mark may arrive slightly
before or after the frames it brackets. Segmentation is therefore by time stamp, never by
arrival order: a demonstration is exactly the frames with begin <= stamp <= end.

- A late ``begin`` is fine: recent frames are kept in a bounded history buffer, and those at
  or after the begin stamp join the demonstration when the mark arrives.
- An early ``end`` is fine: the demonstration stays pending until a frame stamped at or after
  the end arrives (the stream is ordered and the end is inclusive, so none of its frames can
  still be on the way; the body stamps a motion's end with its last frame's stamp, so that
  frame itself completes it), or until ``flush`` is called when the stream has stopped.

Samples are expected in sequence order (one publisher, reliable and ordered transport); a
sample whose sequence number and stamp are both not newer than the last one is a duplicate or
stale and is dropped. A newer stamp with a smaller sequence number is a restarted publisher,
whose numbering starts again. Pure state machine: no clock, no I/O.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass

import numpy as np

DemoId = Hashable


@dataclass(frozen=True)
class Segment:
    """One demonstration's frames, in stream order."""

    demo_id: DemoId
    begin_stamp: float
    end_stamp: float
    stamps: np.ndarray  # (N,)
    seqs: np.ndarray  # (N,) int64
    frames: np.ndarray  # (N, D)
    #: True if frames the demonstration needed had already left the history buffer when its
    #: begin mark arrived (the begin was later than the buffer reaches back).
    truncated: bool


@dataclass(frozen=True)
class SegmenterParams:
    """History kept for late begin marks: 50 Hz x 10 s covers any plausible mark delay."""

    history_frames: int = 500


@dataclass(frozen=True)
class _Sample:
    stamp: float
    seq: int
    positions: np.ndarray


@dataclass
class _OpenDemo:
    begin_stamp: float
    samples: list[_Sample]
    truncated: bool
    end_stamp: float | None = None


class DemoSegmenter:
    """Feed it joint states and marks; it hands back each demonstration once complete."""

    def __init__(self, params: SegmenterParams = SegmenterParams()) -> None:
        if params.history_frames < 1:
            raise ValueError(f"history_frames must be >= 1, got {params.history_frames}")
        self.params = params
        self._history: deque[_Sample] = deque(maxlen=params.history_frames)
        #: Stamp of the newest sample pushed out of the full history, if any.
        self._forgotten_stamp = -np.inf
        self._open: dict[DemoId, _OpenDemo] = {}
        self._last_seq: int | None = None
        self._last_stamp = -np.inf
        self._width: int | None = None
        self.dropped_samples = 0

    @property
    def open_demos(self) -> tuple[DemoId, ...]:
        """Ids begun and not yet completed (including those whose end awaits later frames)."""
        return tuple(self._open)

    def feed_joint_state(self, stamp: float, seq: int, positions: Sequence[float]) -> list[Segment]:
        """Take one joint-state sample; return the demonstrations it completes (often none)."""
        if self._last_seq is not None and seq <= self._last_seq and stamp <= self._last_stamp:
            self.dropped_samples += 1
            return []
        sample = _Sample(float(stamp), int(seq), np.asarray(positions, dtype=float).ravel())
        if self._width is None:
            self._width = sample.positions.size
        elif sample.positions.size != self._width:
            raise ValueError(f"feed_joint_state: {sample.positions.size} positions, the stream has {self._width}")
        self._last_seq, self._last_stamp = sample.seq, max(self._last_stamp, sample.stamp)
        if len(self._history) == self._history.maxlen:
            self._forgotten_stamp = self._history[0].stamp
        self._history.append(sample)
        for demo in self._open.values():
            if sample.stamp >= demo.begin_stamp and (demo.end_stamp is None or sample.stamp <= demo.end_stamp):
                demo.samples.append(sample)
        return self._complete(lambda demo: demo.end_stamp is not None and self._last_stamp >= demo.end_stamp)

    def begin(self, demo_id: DemoId, stamp: float) -> None:
        """A demonstration starts at `stamp`; buffered frames from `stamp` on already belong to it."""
        if demo_id in self._open:
            raise ValueError(f"begin: demonstration {demo_id!r} is already open")
        self._open[demo_id] = _OpenDemo(
            begin_stamp=float(stamp),
            samples=[s for s in self._history if s.stamp >= stamp],
            truncated=self._forgotten_stamp >= stamp,
        )

    def cancel(self, demo_id: DemoId) -> None:
        """Forget an open demonstration (it is being performed again: begin it anew)."""
        self._open.pop(demo_id, None)

    def end(self, demo_id: DemoId, stamp: float) -> Segment | None:
        """The demonstration ends at `stamp`: its segment, or None while later frames are due."""
        demo = self._open.get(demo_id)
        if demo is None or demo.end_stamp is not None:
            raise ValueError(f"end: demonstration {demo_id!r} is not open (never begun, or already ended)")
        if stamp < demo.begin_stamp:
            raise ValueError(f"end: demonstration {demo_id!r} ends at {stamp} before it began at {demo.begin_stamp}")
        demo.end_stamp = float(stamp)
        demo.samples = [s for s in demo.samples if s.stamp <= stamp]
        done = self._complete(lambda d: d is demo and self._last_stamp >= stamp)
        return done[0] if done else None

    def flush(self) -> list[Segment]:
        """Complete every ended demonstration now (the stream has stopped: no frames are due)."""
        return self._complete(lambda demo: demo.end_stamp is not None)

    def _complete(self, is_done: Callable[[_OpenDemo], bool]) -> list[Segment]:
        """Remove and return, as segments, the open demonstrations `is_done` accepts."""
        finished = [(demo_id, demo) for demo_id, demo in self._open.items() if is_done(demo)]
        segments = []
        for demo_id, demo in finished:
            del self._open[demo_id]
            segments.append(
                Segment(
                    demo_id=demo_id,
                    begin_stamp=demo.begin_stamp,
                    end_stamp=float(demo.end_stamp),  # type: ignore[arg-type]  # is_done needs an end
                    stamps=np.array([s.stamp for s in demo.samples], dtype=float),
                    seqs=np.array([s.seq for s in demo.samples], dtype=np.int64),
                    frames=np.array([s.positions for s in demo.samples], dtype=float).reshape(
                        len(demo.samples), self._width or 0
                    ),
                    truncated=demo.truncated,
                )
            )
        return segments
