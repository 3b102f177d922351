"""Where a person's demonstration begins and ends when nobody marks it: rules on the robot's own senses.

When a person moves the robot's arm by hand (stiffness off), no teacher agent sends begin and end
marks: the robot must find them itself. Two rules, both pure state machines on stamped samples
(no clock, no I/O), so they are tested without a robot:

- ``StillnessRule`` (the default): a demonstration is a stretch of motion between two stillnesses.
  The arm moves when its fastest joint's speed, measured over ``window_s`` (so that an encoder's
  jitter of a few milliradians per sample is not motion), exceeds ``move_speed``; the
  demonstration ends at the first sample slower than ``still_speed`` once the arm has stayed that
  slow for ``still_s``, back-dated by ``window_s``: the speed over the window falls below
  ``still_speed`` up to a window after the arm stopped, and a third person reacts as it stops (a
  reaction seen before a demonstration's end is not its reaction). A motion shorter than
  ``min_duration_s`` (a bump) is not a demonstration.
  Love's caress touches the head, not the arm, so it cannot trigger this rule.
- ``ButtonRule``: a demonstration is the time a head button (the rear one by default) is held.
  A caress strokes the pad, so the button held must be one the caress does not press.

Each returns ``Boundary`` values: the phase and the stamp on the joint stream's own clock, which
is what perception's segmenter cuts by.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np


@dataclass(frozen=True)
class Boundary:
    """A demonstration begins or ends at ``stamp`` (the robot's clock)."""

    phase: Literal["begin", "end"]
    stamp: float


@dataclass(frozen=True)
class StillnessParams:
    """Speeds in rad/s of the fastest joint, times in seconds of the robot's clock.

    A person guiding a NAO's arm moves it at 0.5-3 rad/s; a resting arm's encoders jitter by
    about 0.005 rad per sample, 0.025 rad/s over 0.2 s. The thresholds sit between, with a
    hysteresis (``still_speed`` < ``move_speed``) so that a slow turn of the hand does not split one
    demonstration in two.
    """

    move_speed: float = 0.2
    still_speed: float = 0.1
    window_s: float = 0.2
    still_s: float = 0.5
    min_duration_s: float = 0.4
    max_duration_s: float = 30.0

    def __post_init__(self) -> None:
        if not 0 < self.still_speed <= self.move_speed:
            raise ValueError(f"need 0 < still_speed ({self.still_speed}) <= move_speed ({self.move_speed})")
        if min(self.window_s, self.still_s) <= 0 or not 0 <= self.min_duration_s < self.max_duration_s:
            raise ValueError(f"need window_s ({self.window_s}), still_s ({self.still_s}) > 0 and 0 <= "
                             f"min_duration_s ({self.min_duration_s}) < max_duration_s ({self.max_duration_s})")


class StillnessRule:
    """Feed it the arm's joint samples in stream order; it says where demonstrations begin and end.

    A begin is told once the motion has lasted ``min_duration_s`` (its stamp is the motion's first
    sample, earlier than the moment it is told: the segmenter keeps history for that); an end once
    the arm has been still for ``still_s`` (stamped a window before its first slow sample). A motion reaching ``max_duration_s`` ends there, and
    whatever motion follows is a new demonstration.
    """

    def __init__(self, params: StillnessParams = StillnessParams()) -> None:
        self.params = params
        self._window: deque[tuple[float, np.ndarray]] = deque()
        self._begin: float | None = None  # the motion's first sample, while the arm moves
        self._told = False  # its begin was told
        self._still_since: float | None = None  # first slow sample of a stillness within the motion
        self._last_stamp = -np.inf

    @property
    def moving(self) -> bool:
        """A motion is under way (told or not yet)."""
        return self._begin is not None

    def speed(self) -> float:
        """The fastest joint's speed over the window (rad/s): 0 before two samples."""
        (t0, q0), (t1, q1) = self._window[0], self._window[-1]
        return float(np.max(np.abs(q1 - q0)) / (t1 - t0)) if t1 > t0 else 0.0

    def feed(self, stamp: float, positions: Sequence[float] | np.ndarray) -> list[Boundary]:
        """One sample; the boundaries it decides (none, a begin, an end, or a begin and its end).

        A sample not newer than the last one is ignored (a duplicate or a restarted stream's
        overlap); a non-finite angle raises ValueError.
        """
        q = np.asarray(positions, dtype=np.float64)
        if not np.isfinite(q).all():
            raise ValueError(f"non-finite joint angles at {stamp}: {q.tolist()}")
        if stamp <= self._last_stamp:
            return []
        self._last_stamp = stamp
        self._window.append((stamp, q))
        while self._window[0][0] < stamp - self.params.window_s:
            self._window.popleft()
        return self._step(stamp, self.speed())

    def _step(self, stamp: float, speed: float) -> list[Boundary]:
        p = self.params
        if self._begin is None:
            if speed > p.move_speed:
                self._begin, self._told, self._still_since = stamp, False, None
            return self._tell_begin(stamp)
        if stamp - self._begin >= p.max_duration_s:
            return self._end(stamp)
        if speed < p.still_speed:
            self._still_since = stamp if self._still_since is None else self._still_since
            if stamp - self._still_since >= p.still_s:
                return self._end(max(self._begin, self._still_since - p.window_s))
        elif speed > p.move_speed:
            self._still_since = None
        return self._tell_begin(stamp)

    def _tell_begin(self, stamp: float) -> list[Boundary]:
        if (self._begin is None or self._told or self._still_since is not None  # a pause may be its end
                or stamp - self._begin < self.params.min_duration_s):
            return []
        self._told = True
        return [Boundary("begin", self._begin)]

    def _end(self, end: float) -> list[Boundary]:
        """The motion ends at ``end``; one that was too short ends unseen."""
        begin, told = self._begin, self._told
        assert begin is not None
        self._begin, self._told, self._still_since = None, False, None
        if end - begin < self.params.min_duration_s:
            return []
        return ([] if told else [Boundary("begin", begin)]) + [Boundary("end", end)]


class ButtonRule:
    """A demonstration is the time ``sensor`` is held: its press begins one, its release ends it.

    Other sensors are not this rule's (the caress's pad is perception's). A press while held or a
    release while not held (a repeated or lost edge) changes nothing.
    """

    def __init__(self, sensor: str = "rear") -> None:
        self.sensor = sensor
        self._held = False

    def feed(self, stamp: float, sensor: str, pressed: bool) -> list[Boundary]:
        if sensor != self.sensor or pressed == self._held:
            return []
        self._held = pressed
        return [Boundary("begin" if pressed else "end", stamp)]
