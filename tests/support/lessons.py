"""Lessons for tests: parts of Table I, as objects and as files."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

from cil.behaviours.lesson import Lesson, default_lesson

TABLE_I = default_lesson()


def subset_lesson(actions: Iterable[str], lesson: Lesson = TABLE_I) -> Lesson:
    """``lesson`` with only these actions: the concepts they belong to, their gestures and faces."""
    keep = set(actions)
    concepts = [c.model_copy(update={"actions": tuple(a for a in c.actions if a in keep)})
                for c in lesson.concept if keep & set(c.actions)]
    return Lesson(concept=tuple(concepts), gesture={a: lesson.gesture[a] for a in lesson.actions if a in keep},
                  face={c.effect: lesson.face[c.effect] for c in concepts if c.effect in lesson.face},
                  variation=lesson.variation)


def lesson_toml(*concepts: tuple[str, str, str, list[str]], source: Lesson = TABLE_I) -> str:
    """A lesson file of (name, effect, response, actions) rows, with Table I's gesture of each action
    and face of each effect where Table I has one (an unknown one is left out: the file is then wrong)."""
    text = "".join(f'[[concept]]\nname = "{n}"\neffect = "{e}"\nresponse = "{r}"\nactions = {json.dumps(a)}\n\n'
                   for n, e, r, a in concepts)
    for action in dict.fromkeys(a for *_, actions in concepts for a in actions):
        if action in source.gesture:
            g = source.gesture[action]
            text += (f"[gesture.{action}]\ncentre = {json.dumps(g.centre)}\npoints = {json.dumps(g.points)}\n"
                     f"times = {json.dumps(g.times)}\nelbow_swivel = {g.elbow_swivel!r}\n\n")
    for effect in dict.fromkeys(e for _, e, r, _ in concepts if r == "face"):
        if effect in source.face:
            text += f"[face.{effect}]\n" + "".join(
                f"{k} = {json.dumps(v)}\n" for k, v in source.face[effect].model_dump(exclude_defaults=True).items()) + "\n"
    return text


def write_lesson(path: Path, *concepts: tuple[str, str, str, list[str]]) -> Path:
    path.write_text(lesson_toml(*concepts), encoding="utf-8")
    return path
