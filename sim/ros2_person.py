"""A scripted person beside the stand-in NAO: the teacher's hand and the third person's reactions.

On a real robot nobody sends the body hand paths on the bus: a person takes the arm and moves it,
and another (or the same) reacts with a face in front of the camera or a caress on the head. This
person does that to the stand-in (``sim.ros2_standin.StandInNao``) from outside its ROS 2 face:
each demonstration is the hand path the teacher agent would send (the same seeded variation of
the lesson's gesture, ``sim.recording``), played through ``guide`` as a hand would; each reaction
is the lesson's response to the action, the face rendered as ``sim.faces`` renders it for the
third agent and held before the camera (``show``), or a caress of the pad (``touch``). So what the
ROS 2 body perceives comes only from the robot's topics.

What the person did is the ground truth (``Shown``: demonstration id, action, effect, split) that
the teacher agent publishes on the evaluation key: ``play`` yields it, demonstration by
demonstration, for whoever evaluates. The fold's order is the paper's protocol
(``behaviours.protocol``), as the teacher's.

Once taught, the robot performs what it learned by itself, and the person reacts to that too, as
the third agent does in the simulated setting: ``watch`` follows the arm while ``/joint_angles``
targets move it (not while the person's hand does), names the action with the third agent's own
recogniser (``sim.action_recognition``: templates it performs in a simulator of its own, DTW over
hand paths) and gives the lesson's response to it. That reaction is the result of a regeneration.

The same person stands before the camera for ``cil enrol`` (``hold``): each face it is asked for,
held for as long as it is asked, a new view of it every moment, as a person enrolled moves a little.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from cil.behaviours.gestures import draw_variation
from cil.behaviours.ids import episode_demo_id
from cil.behaviours.lesson import Lesson
from cil.behaviours.protocol import fold_plan
from cil.sim.action_recognition import ActionRecogniser
from cil.sim.faces import render_view
from cil.sim.nao_model import PERCEIVED_JOINTS
from cil.sim.recording import demo_rng, guidance_path, start_posture

if TYPE_CHECKING:
    from cil.sim.ros2_standin import StandInNao

Split = Literal["train", "test"]


@dataclass(frozen=True)
class Demonstration:
    """One demonstration to give: its opaque id, the action and which repetition of it (its seed)."""

    demo_id: str
    action: str
    repetition: int
    split: Split


@dataclass(frozen=True)
class Shown:
    """What the person did for one demonstration: the ground truth of it."""

    demo_id: str
    action: str
    effect: str
    split: Split


def fold_episode(fold: int) -> str:
    """The episode a fold is taught as (the teacher agent's names: fold1 upward)."""
    return f"fold{fold + 1}"


@dataclass(frozen=True)
class Reacted:
    """What the person made of one of the robot's own motions: the action it saw (and how sure it
    was, ``ActionRecogniser.recognise``'s confidence), the effect it reacted with, the frames seen."""

    action: str
    confidence: float
    effect: str
    frames: int


def still_since(samples: np.ndarray, tolerance_rad: float) -> int:
    """Where the arm came to rest: the first of the last samples (T, J) that all stay within
    ``tolerance_rad`` of the final one, each joint (0 when the arm never moved)."""
    samples = np.asarray(samples, dtype=float)
    if samples.ndim != 2 or len(samples) < 1:
        raise ValueError(f"samples must have shape (T>=1, joints), got {samples.shape}")
    away = np.flatnonzero(np.abs(samples - samples[-1]).max(axis=1) > tolerance_rad)
    return int(away[-1]) + 1 if len(away) else 0


def fold_demonstrations(lesson: Lesson, per_action: int, folds: int, fold: int, seed: int,
                        actions: Sequence[str] | None = None) -> list[Demonstration]:
    """Fold ``fold``'s training demonstrations in their learning order, then its held-out ones:
    the split and order the teacher agent and ``cil experiment`` use for the same seed, of the
    lesson's ``actions`` (default all). The n-th is named as a robot taught by hand names the n-th
    demonstration of the fold's episode (``behaviours.ids.episode_demo_id``)."""
    unknown = [a for a in actions or () if a not in lesson.actions]
    if unknown:
        raise ValueError(f"actions {unknown} are not in the lesson; its actions: {list(lesson.actions)}")
    labels = [(action, k) for action in (actions or lesson.actions) for k in range(per_action)]
    plan = fold_plan(tuple(a for a, _ in labels), folds, seed)[fold]
    played = [(split, i) for split, order in (("train", plan.train_order), ("test", plan.test)) for i in order]
    return [Demonstration(episode_demo_id(fold_episode(fold), n), *labels[i], split)
            for n, (split, i) in enumerate(played, 1)]


class ScriptedPerson:
    """Teaches the stand-in ``nao`` by hand and reacts as the lesson says (see the module doc).

    ``seed`` draws each demonstration's variation (as the teacher's ``seed``), ``face_seed`` each
    face shown; ``face_s`` is how long a face stays before the camera and ``pause_s`` the wait
    after each reaction (both in the stand-in's simulated seconds, so a faster stand-in is taught
    faster), ``rate_hz`` the robot's perception rate the hand path is drawn for. Once ``stop`` is
    set (the stand-in's own), a wait ends at once with ``InterruptedError``: a stopped robot's clock
    no longer runs, and the person must not wait ``timeout_s`` for it.
    """

    def __init__(self, nao: StandInNao, lesson: Lesson, *, seed: int = 0, face_seed: int = 0,
                 face_s: float = 1.0, pause_s: float = 0.5, caress_strokes: int = 1, rate_hz: float = 50.0,
                 poll_s: float = 0.01, timeout_s: float = 60.0, stop: threading.Event | None = None) -> None:
        if face_s <= 0 or pause_s < 0 or caress_strokes < 1 or rate_hz <= 0 or poll_s <= 0 or timeout_s <= 0:
            raise ValueError(f"face_s ({face_s}), rate_hz ({rate_hz}), poll_s ({poll_s}) and timeout_s "
                             f"({timeout_s}) must be > 0, pause_s ({pause_s}) >= 0, caress_strokes "
                             f"({caress_strokes}) >= 1")
        self.nao, self.lesson = nao, lesson
        self.seed, self.face_seed = seed, face_seed
        self.face_s, self.pause_s, self.caress_strokes = face_s, pause_s, caress_strokes
        self.rate_hz, self.poll_s, self.timeout_s = rate_hz, poll_s, timeout_s
        self.stop = stop or threading.Event()
        self.views = 0  # faces shown so far: each a new view of the person (its own seed)
        self._recogniser: Future[ActionRecogniser] | None = None  # what watching names actions by

    def demonstrate(self, action: str, repetition: int) -> None:
        """Guide the arm through ``action``'s gesture (its ``repetition``-th variation) and let go;
        returns when the hand has left the arm."""
        gesture = self.lesson.gesture_of(action)
        variation = draw_variation(gesture, demo_rng(self.seed, action, repetition), self.lesson.variation)
        targets = guidance_path(gesture, variation, self.rate_hz, self.nao.sim.config.time_step_s,
                                self.lesson.variation)
        self.nao.guide(targets, start_posture(variation))
        self._wait(lambda: not self.nao.guiding, f"the hand through {action}")

    def react(self, action: str) -> str:
        """The lesson's response to ``action``: its face before the camera, or a caress; the effect."""
        entry = self.lesson.entry_for_action(action)
        if entry.response == "caress":
            self.nao.touch(self.caress_strokes)
        else:
            self.nao.show(self.face_view(entry.effect), self.face_s)
        self.wait_robot_time(self.face_s + self.pause_s)
        return entry.effect

    def face_view(self, expression: str) -> np.ndarray:
        """A new view of the person making ``expression`` (RGB, the camera's size): each view its own
        seed (``face_seed``, then how many came before), so no two are the same picture."""
        self.views += 1
        bgr, _ = render_view(self.lesson.face_shape(expression), np.random.default_rng([self.face_seed, self.views]),
                             size=self.nao.camera_size)
        return np.ascontiguousarray(bgr[:, :, ::-1])

    def hold(self, expression: str, duration_s: float, view_s: float,
             superseded: Callable[[], bool] = lambda: False) -> int:
        """Make ``expression`` before the camera for ``duration_s`` of the robot's time, as a person
        asked by ``cil enrol`` would, moving a little: a new view every ``view_s``. Ends early once
        ``superseded()`` (the next prompt came); returns how many views were shown."""
        if duration_s <= 0 or view_s <= 0:
            raise ValueError(f"duration_s ({duration_s}) and view_s ({view_s}) must be > 0")
        until = self.nao.time_s + duration_s
        views = 0
        while (left := until - self.nao.time_s) > 0 and not superseded():
            # each view stays up past the next one's time, so the camera never sees the world between
            self.nao.show(self.face_view(expression), min(2 * view_s, left))
            views += 1
            self.wait_robot_time(min(view_s, left))
        return views

    def play(self, demonstrations: Iterable[Demonstration]) -> Iterator[Shown]:
        """Give each demonstration and react to it; yield its ground truth once the reaction is over."""
        for demo in demonstrations:
            self.demonstrate(demo.action, demo.repetition)
            yield Shown(demo.demo_id, demo.action, self.react(demo.action), demo.split)

    def prepare_to_watch(self) -> None:
        """Build the recogniser watching needs (the third agent's, for the lesson's gestures), on a
        thread of its own, from now: built when ``watch`` begins, a person reacted to the robot's
        first motion seconds late, after perception had stopped waiting for it."""
        if self._recogniser is None:
            pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="person-templates")
            self._recogniser = pool.submit(ActionRecogniser.build, self.lesson.gestures_by_action,
                                           ranges=self.lesson.variation)
            pool.shutdown(wait=False)  # its thread ends with the build

    def watch(self, quiet_s: float = 0.5, still_rad: float = 0.01) -> Iterator[Reacted]:
        """React to each of the robot's own motions, once, as the lesson says, until ``stop`` is set.

        A motion begins with a ``/joint_angles`` target the stand-in takes while no hand guides
        it, and ends when none has come for ``quiet_s`` of robot time and the arm has stayed
        within ``still_rad`` over that time (the last targets are still being approached after
        they stop coming). What the person saw is the four perceived joints' measured angles at
        ``rate_hz`` over it, the still end cut off; an arm that never moved, or that a hand took
        meanwhile (targets are not followed then), gets no reaction. The recogniser is built
        while the person already watches unless ``prepare_to_watch`` began it earlier: the robot
        may begin its first motion at once, and a motion seen from its middle would be misread.
        """
        if quiet_s <= 0 or still_rad <= 0:
            raise ValueError(f"quiet_s ({quiet_s}) and still_rad ({still_rad}) must be > 0")
        self.prepare_to_watch()
        assert self._recogniser is not None
        return self._reactions(self._recogniser, quiet_s, still_rad)  # checked now, not at the first motion

    def _reactions(self, recogniser: Future[ActionRecogniser], quiet_s: float, still_rad: float) -> Iterator[Reacted]:
        try:
            while True:
                samples = self._own_motion(quiet_s, still_rad)
                if samples is None or (moved := still_since(samples, still_rad)) == 0:
                    continue
                action, confidence = recogniser.result().recognise(samples[: moved + 1])
                yield Reacted(action, confidence, self.react(action), moved + 1)
        except InterruptedError:
            return

    def _own_motion(self, quiet_s: float, still_rad: float) -> np.ndarray | None:
        """The next motion's samples (T, 4), the arm's still end included; None if a hand took the arm.

        Samples are due every 1 / ``rate_hz`` of robot time; one this thread was too late for
        repeats the angles it reads next, so the motion keeps its duration."""
        nao = self.nao
        taken = nao.targets_taken
        while nao.guiding or nao.targets_taken == taken:
            if nao.guiding:
                taken = nao.targets_taken  # not followed while guided: no motion of the robot's
            self._check_stop("the robot's next motion")
            time.sleep(self.poll_s)
        period, quiet_frames = 1.0 / self.rate_hz, max(2, round(quiet_s * self.rate_hz))
        due = last_target_s = nao.time_s
        samples: list[np.ndarray] = []
        while True:
            self._check_stop("the robot's motion to end")
            if nao.guiding:
                return None
            now = nao.time_s
            if nao.targets_taken != taken:
                taken, last_target_s = nao.targets_taken, now
            if now >= due:
                angles = nao.angles(PERCEIVED_JOINTS)
                while due <= now:
                    samples.append(angles)
                    due += period
                if (now - last_target_s >= quiet_s and len(samples) >= quiet_frames
                        and len(samples) - still_since(np.array(samples), still_rad) >= quiet_frames):
                    return np.array(samples)
            time.sleep(self.poll_s)

    def wait_robot_time(self, seconds: float) -> None:
        """Wait ``seconds`` of the stand-in's simulated time (its clock runs on its own thread)."""
        until = self.nao.time_s + seconds
        self._wait(lambda: self.nao.time_s >= until, f"{seconds} s of the robot's time")

    def _wait(self, done: Callable[[], bool], what: str) -> None:
        deadline = time.monotonic() + self.timeout_s
        while not done():
            self._check_stop(what)
            if time.monotonic() > deadline:
                raise TimeoutError(f"{what} did not finish within {self.timeout_s} s (is the stand-in running?)")
            time.sleep(self.poll_s)

    def _check_stop(self, what: str) -> None:
        if self.stop.is_set():
            raise InterruptedError(f"stopped while waiting for {what}")
