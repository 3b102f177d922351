"""The concept table (Table I of the paper) as replaceable data.

Action -> concept -> the third agent's response. The default table ships beside this module
as ``concepts.toml``; a config can name another file of the same shape. The table is the
single place where action names, concept names and effect labels are tied together.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from cil.behaviours.gestures import ACTIONS
from cil.runtime.checks import Problem

DEFAULT_TABLE_PATH = Path(__file__).with_name("concepts.toml")

#: Facial expressions the third agent can show; "neutral" is its face when not reacting.
EXPRESSIONS: tuple[str, ...] = ("neutral", "angry", "unhappy", "happy", "disgusted")


class ConceptEntry(BaseModel):
    """One row of Table I."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(min_length=1)
    effect: str = Field(min_length=1, description="label the robot perceives for this concept")
    response: Literal["face", "caress"]
    actions: tuple[str, ...] = Field(min_length=1)

    @model_validator(mode="after")
    def _face_effect_is_an_expression(self) -> "ConceptEntry":
        if self.response == "face" and self.effect not in EXPRESSIONS[1:]:
            raise ValueError(
                f"concept {self.name!r}: a 'face' response needs effect in {list(EXPRESSIONS[1:])}, "
                f"got {self.effect!r}"
            )
        return self


class ConceptTable(BaseModel):
    """All concepts; each action belongs to exactly one concept."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    concept: tuple[ConceptEntry, ...] = Field(min_length=1)

    @model_validator(mode="after")
    def _actions_and_effects_unique(self) -> "ConceptTable":
        seen: dict[str, str] = {}
        for entry in self.concept:
            for action in entry.actions:
                if action in seen:
                    raise ValueError(f"action {action!r} is in both {seen[action]!r} and {entry.name!r}")
                seen[action] = entry.name
        effects = [e.effect for e in self.concept]
        if len(set(effects)) != len(effects):
            raise ValueError(f"effects must be unique across concepts, got {effects}")
        return self

    @property
    def actions(self) -> tuple[str, ...]:
        """Every action, in table order."""
        return tuple(a for entry in self.concept for a in entry.actions)

    @property
    def effects(self) -> tuple[str, ...]:
        return tuple(entry.effect for entry in self.concept)

    def entry_for_action(self, action: str) -> ConceptEntry:
        for entry in self.concept:
            if action in entry.actions:
                return entry
        raise KeyError(f"unknown action {action!r}; known: {list(self.actions)}")

    def entry_for_effect(self, effect: str) -> ConceptEntry:
        for entry in self.concept:
            if entry.effect == effect:
                return entry
        raise KeyError(f"unknown effect {effect!r}; known: {list(self.effects)}")

    def concept_of(self, action: str) -> str:
        return self.entry_for_action(action).name

    def effect_of(self, action: str) -> str:
        return self.entry_for_action(action).effect


def load_concept_table(path: str | Path = DEFAULT_TABLE_PATH) -> ConceptTable:
    """Read and validate a concept table; errors name the file and the problem."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"{path}: cannot read concept table: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from exc
    try:
        return ConceptTable.model_validate(data)
    except ValidationError as exc:
        errors = "; ".join(f"{'.'.join(map(str, e['loc'])) or '<root>'}: {e['msg']}" for e in exc.errors())
        raise ValueError(f"{path}: invalid concept table: {errors}") from exc


def table_problems(path: str | Path, field: str = "concept_table") -> list[Problem]:
    """What keeps the table at ``path`` from being taught, for the ``check`` of each agent that
    takes one (``runtime.checks``): it cannot be read or is invalid (an effect no face shows,
    an action in two concepts), or it names an action no gesture performs."""
    try:
        table = load_concept_table(path)
    except ValueError as exc:
        return [Problem(field, str(exc), f"correct the file, or leave {field} out for Table I ({DEFAULT_TABLE_PATH})")]
    unknown = [a for a in table.actions if a not in ACTIONS]
    if unknown:
        return [Problem(field, f"{path}: actions {unknown} have no gesture (the known ones: {list(ACTIONS)})",
                        "name known actions, or give each new action a gesture in cil.behaviours.gestures")]
    return []


def default_concept_table() -> ConceptTable:
    return load_concept_table(DEFAULT_TABLE_PATH)
