"""A lesson: what the robot is taught, as one file of data.

The concepts (each with the effect the robot perceives, how the third person shows it and the
actions that cause it), the teacher's gestures for those actions, the faces the third person
makes and how much the teacher varies. The paper's Table I ships as ``table1.toml`` beside this
module; a config names another file once (``[shared] lesson``). A lesson may ``extends = "table1"``
(or another file) and give only what it adds or changes. The lesson is the single place
where action names, concept names, effect labels, gestures and expressions are tied together.

``lesson_problems`` is what ``cil launch`` runs before any agent starts: it needs numpy and
pydantic only (no simulator, camera or learner), and each problem names the file, the entry and
the fix.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from cil.behaviours.expressions import NEUTRAL, ExpressionShape
from cil.behaviours.gestures import Gesture, VariationRanges
from cil.behaviours.labels import EffectLabel
from cil.behaviours.reach import unreachable
from cil.runtime.checks import Problem

DEFAULT_LESSON_PATH = Path(__file__).with_name("table1.toml")


class LessonError(ValueError):
    """A lesson file that cannot be taught; the message names the file, the entry and the fix."""


class Concept(BaseModel):
    """One row of Table I: a concept, its effect, how the third person shows it, its actions."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(min_length=1)
    effect: EffectLabel = Field(description="label the robot perceives for this concept (lower case, no spaces)")
    response: Literal["face", "caress"] = Field(
        description="face: the third person shows the expression named by effect ([face.<effect>]); "
        "caress: it strokes the robot's head tactile sensor")
    actions: tuple[str, ...] = Field(min_length=1)


class Lesson(BaseModel):
    """All concepts, the gesture of each of their actions, and the faces their effects show."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    concept: tuple[Concept, ...] = Field(min_length=1)
    gesture: dict[str, Gesture] = Field(default_factory=dict, description="the teacher's gesture of each action, by action name")
    face: dict[str, ExpressionShape] = Field(
        default_factory=dict, description="each expression a 'face' concept shows: what it changes of the neutral face")
    variation: VariationRanges = Field(default_factory=VariationRanges,
                                       description="how much one demonstration differs from the nominal gesture")

    @model_validator(mode="after")
    def _consistent(self) -> Lesson:
        if NEUTRAL in (e.effect for e in self.concept):
            raise ValueError(f"effect {NEUTRAL!r} is the third person's face when it does not react: name the "
                             "concept's effect otherwise")
        seen: dict[str, str] = {}
        for entry in self.concept:
            for action in entry.actions:
                if action in seen:
                    raise ValueError(f"action {action!r} is in both concepts {seen[action]!r} and {entry.name!r}: "
                                     "an action causes one effect; keep it in one of them")
                seen[action] = entry.name
        for field in ("name", "effect"):
            values = [getattr(e, field) for e in self.concept]
            twice = sorted({v for v in values if values.count(v) > 1})
            if twice:
                raise ValueError(f"concept {field}s {twice} appear more than once: each concept has its own {field}")
        missing = [a for a in seen if a not in self.gesture]
        if missing:
            raise ValueError(f"actions {missing} have no gesture: add a [gesture.<action>] table for each "
                             f"(the lesson's gestures: {sorted(self.gesture)})")
        unused = sorted(set(self.gesture) - set(seen))
        if unused:
            raise ValueError(f"gestures {unused} belong to no concept: add them to a concept's actions or remove them")
        touched = [e.name for e in self.concept if e.response == "caress"]
        if len(touched) > 1:
            raise ValueError(f"concepts {touched} are all shown by a caress: the robot feels one touch, so only one "
                             "concept can be; show the others with a face")
        shown = {e.effect for e in self.concept if e.response == "face"}
        undefined = sorted(shown - set(self.face))
        if undefined:
            raise ValueError(f"'face' concepts show expressions {undefined} that the lesson does not define: add a "
                             "[face.<expression>] table for each (fields of ExpressionShape; omitted ones stay neutral)")
        if NEUTRAL in self.face:
            raise ValueError(f"[face.{NEUTRAL}] cannot be redefined: it is the face model's defaults, which every "
                             "expression changes; remove it")
        unused = sorted(set(self.face) - shown)
        if unused:
            raise ValueError(f"faces {unused} are shown by no concept: give a 'face' concept that effect, or remove them")
        return self

    @property
    def actions(self) -> tuple[str, ...]:
        """Every action, in lesson order."""
        return tuple(a for entry in self.concept for a in entry.actions)

    @property
    def gestures_by_action(self) -> dict[str, Gesture]:
        """Each action's gesture, in lesson order (the file may list its gesture tables in another)."""
        return {a: self.gesture[a] for a in self.actions}

    @property
    def effects(self) -> tuple[str, ...]:
        return tuple(entry.effect for entry in self.concept)

    @property
    def expressions(self) -> tuple[str, ...]:
        """The faces the third person can show: neutral (not reacting) first, then the lesson's, in concept order."""
        return (NEUTRAL,) + tuple(e.effect for e in self.concept if e.response == "face")

    @property
    def touch_effect(self) -> str | None:
        """The effect a caress on the robot's head means (love in Table I); None if no concept is shown so."""
        return next((e.effect for e in self.concept if e.response == "caress"), None)

    @property
    def faces(self) -> dict[str, ExpressionShape]:
        """Every face the third person can show (``expressions``, in that order) with its shape."""
        return {e: self.face_shape(e) for e in self.expressions}

    def face_shape(self, expression: str) -> ExpressionShape:
        if expression == NEUTRAL:
            return ExpressionShape()
        try:
            return self.face[expression]
        except KeyError:
            raise KeyError(f"unknown expression {expression!r}; the lesson's: {list(self.expressions)}") from None

    def gesture_of(self, action: str) -> Gesture:
        try:
            return self.gesture[action]
        except KeyError:
            raise KeyError(f"unknown action {action!r}; the lesson's: {list(self.actions)}") from None

    def entry_for_action(self, action: str) -> Concept:
        for entry in self.concept:
            if action in entry.actions:
                return entry
        raise KeyError(f"unknown action {action!r}; the lesson's: {list(self.actions)}")

    def entry_for_effect(self, effect: str) -> Concept:
        for entry in self.concept:
            if entry.effect == effect:
                return entry
        raise KeyError(f"unknown effect {effect!r}; the lesson's: {list(self.effects)}")

    def concept_of(self, action: str) -> str:
        return self.entry_for_action(action).name

    def effect_of(self, action: str) -> str:
        return self.entry_for_action(action).effect


def _where(loc: tuple) -> str:
    """A pydantic error location as the TOML entry it points at (concept[2].effect, gesture.wave.times),
    followed by ': '; nothing for the lesson as a whole."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return f"{out}: " if out else ""


def parse_lesson(data: dict, source: str) -> Lesson:
    """Validate a lesson's data (a file's or one received on the bus); errors name ``source`` and the entry."""
    try:
        return Lesson.model_validate(data)
    except ValidationError as exc:
        errors = "; ".join(f"{_where(e['loc'])}{e['msg'].removeprefix('Value error, ')}" for e in exc.errors())
        raise LessonError(f"{source}: {errors}") from exc


#: What ``extends`` may name besides a file: the lessons shipped with cil.
SHIPPED_LESSONS = {"table1": DEFAULT_LESSON_PATH}


def _read_lesson_data(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    """A lesson file's data with what it ``extends`` merged under it: the base's concepts, then the
    file's (a concept of the same name replaces the base's), and the gesture, face and variation
    tables key by key."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise LessonError(f"{path}: cannot read the lesson: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise LessonError(f"{path}: not valid TOML: {exc}") from exc
    base_name = data.pop("extends", None)
    if base_name is None:
        return data
    if not isinstance(base_name, str):
        raise LessonError(f"{path}: extends: give the lesson it adds to, as a file name or one of {list(SHIPPED_LESSONS)}")
    base_path = SHIPPED_LESSONS.get(base_name) or (path.parent / base_name).resolve()
    if base_path in seen:
        raise LessonError(f"{path}: extends: {base_name!r} extends this lesson again (a cycle): remove one extends")
    base = _read_lesson_data(base_path, seen + (base_path,))
    own = {c.get("name"): c for c in data.get("concept", []) if isinstance(c, dict)}
    merged = [own.pop(c.get("name"), c) for c in base.get("concept", [])] + list(own.values())
    out = {**base, **data, "concept": merged}
    for table in ("gesture", "face", "variation"):
        if isinstance(base.get(table), dict) and isinstance(data.get(table), dict):
            out[table] = {**base[table], **data[table]}
    return out


def lesson_path(name: str | Path) -> Path:
    """A lesson file by its path, or a shipped lesson by its name (``table1``)."""
    return SHIPPED_LESSONS.get(str(name), Path(name))


def load_lesson(path: str | Path = DEFAULT_LESSON_PATH) -> Lesson:
    """Read and validate a lesson file or shipped lesson (and the lesson it ``extends``); errors name
    the file, the entry and the problem."""
    path = lesson_path(path)
    return parse_lesson(_read_lesson_data(path, (path.resolve(),)), str(path))


def lesson_problems(path: str | Path, field: str = "lesson") -> list[Problem]:
    """What keeps the lesson at ``path`` from being taught: it cannot be read, it is inconsistent
    (an action in two concepts or without a gesture, an effect twice, a face it does not define),
    or a gesture at its widest drawn variation leaves the arm's reach or joint limits."""
    fix = f"correct the file, or give {field} = \"table1\" for the paper's Table I ({DEFAULT_LESSON_PATH})"
    path = lesson_path(path)
    try:
        lesson = load_lesson(path)
    except LessonError as exc:
        return [Problem(field, str(exc), fix)]
    problems = []
    for action, gesture in lesson.gesture.items():
        for message in unreachable(gesture, lesson.variation):
            problems.append(Problem(field, f"{path}: gesture.{action}: {message}",
                                    "move its centre or points towards the arm's workspace (docs/lessons.md), "
                                    "or narrow [variation]"))
    return problems


def default_lesson() -> Lesson:
    return load_lesson(DEFAULT_LESSON_PATH)
