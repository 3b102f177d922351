"""A folder of CSV files, one demonstration each, labelled by the folder's ``labels.csv``.

The format a user can write from any tool: each demonstration a CSV whose header names its joints
(an optional ``t`` column gives each frame's time in seconds), and ``labels.csv`` naming each file
with its effect (and action, which defaults to the effect). The dataset holds the demonstrations
in ``labels.csv``'s order.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cil.behaviours.dataset import DemoDataset
from cil.datasets.assemble import ConceptOfEffect, assemble, rate_of_steps
from cil.datasets.errors import dataset_error
from cil.datasets.tables import number, read_table
from cil.sim.recording import DEFAULT_RATE_HZ

LABELS = "labels.csv"
TIME_COLUMN = "t"
#: how far a time step, or a file's rate, may stray from the median step, or the first file's rate
RATE_TOLERANCE = 0.05


@dataclass(frozen=True)
class Label:
    """One line of labels.csv: which file, what it did, and where the line is."""

    line: int
    file: str
    effect: str
    action: str


@dataclass(frozen=True)
class Recording:
    """One CSV demonstration: its joints, its frames (T, D), its time steps (None without ``t``)."""

    path: Path
    header_line: int
    joints: tuple[str, ...]
    frames: np.ndarray
    steps: np.ndarray | None


def read_labels(folder: Path) -> list[Label]:
    """labels.csv of ``folder``, checked against the CSV files beside it: each listed once, each there."""
    path = folder / LABELS
    if not path.is_file():
        raise dataset_error(folder, None, f"no {LABELS} in the folder",
                            f"add {LABELS} with the header file,effect[,action] and one line per demonstration CSV")
    table = read_table(path, ("file", "effect"), ("action",))
    labels: list[Label] = []
    first_line: dict[str, int] = {}
    for line, row in table.rows:
        name, effect = table.cell(row, "file"), table.cell(row, "effect")
        if not name:
            raise dataset_error(path, line, "no file named", "write the demonstration's CSV file name in column file")
        if not effect:
            raise dataset_error(path, line, f"{name} has no effect",
                                "write the effect the demonstration produced in column effect (e.g. happy)")
        if name in first_line:
            raise dataset_error(path, line, f"{name} is listed twice (first on line {first_line[name]})",
                                "list each demonstration once")
        if not (folder / name).is_file():
            raise dataset_error(path, line, f"{name} is not in {folder}",
                                f"put {name} in the folder, or delete the line")
        first_line[name] = line
        labels.append(Label(line, name, effect, table.cell(row, "action") or effect))
    if not labels:
        raise dataset_error(path, table.header_line, "no demonstrations listed",
                            "add one line file,effect per demonstration CSV")
    unlisted = sorted(p.name for p in folder.glob("*.csv") if p.name != LABELS and p.name not in first_line)
    if unlisted:
        raise dataset_error(folder / unlisted[0], None, f"not in {LABELS} ({len(unlisted)} such file(s): {unlisted})",
                            f"add a line '{unlisted[0]},EFFECT' to {path}, or move the file out of the folder")
    return labels


def read_recording(path: Path) -> Recording:
    """One demonstration CSV: a header of joint names (and maybe ``t``), then one frame per row."""
    table = read_table(path)
    time_at = table.column(TIME_COLUMN)
    joints = tuple(c for c in table.header if c != TIME_COLUMN)
    if not joints:
        raise dataset_error(path, table.header_line, "no joint columns",
                            "name each joint in the header row, e.g. RShoulderPitch,RShoulderRoll")
    if not table.rows:
        raise dataset_error(path, None, "an empty demonstration: no rows below the header",
                            f"record at least one frame, or delete the file and its line in {LABELS}")
    values = np.array([[number(path, line, column, cell) for column, cell in zip(table.header, row)]
                       for line, row in table.rows])
    columns = [i for i, c in enumerate(table.header) if c != TIME_COLUMN]
    steps = None if time_at is None else _steps(path, [line for line, _ in table.rows], values[:, time_at])
    return Recording(path, table.header_line, joints, values[:, columns], steps)


def _steps(path: Path, lines: list[int], times: np.ndarray) -> np.ndarray:
    """The time steps of one file, each after the last and all about equal (a fixed rate)."""
    steps = np.diff(times)
    for k, step in enumerate(steps):
        if step <= 0:
            raise dataset_error(path, lines[k + 1],
                                f"t = {float(times[k + 1])!r} does not come after {float(times[k])!r}",
                                "give each frame a later time than the one before, in seconds")
    if len(steps):
        median = float(np.median(steps))
        for k, step in enumerate(steps):
            if abs(step - median) > RATE_TOLERANCE * median:
                raise dataset_error(path, lines[k + 1], f"time step {step:.6g} s strays more than "
                                    f"{RATE_TOLERANCE:.0%} from the file's median step {median:.6g} s",
                                    "resample the recording at a fixed rate, or drop the t column and pass the rate")
    return steps


def _rate(recordings: list[Recording], rate_hz: float | None) -> float:
    """One rate for the dataset: the files' ``t`` columns', which must agree (with ``rate_hz`` too
    when given), else ``rate_hz``, else the rate cil record-demos samples at."""
    timed = [r for r in recordings if r.steps is not None and len(r.steps)]
    if not timed:
        return DEFAULT_RATE_HZ if rate_hz is None else rate_hz
    reference = rate_of_steps(timed[0].steps)
    for recording in timed:
        rate = rate_of_steps(recording.steps)
        if abs(rate - reference) > RATE_TOLERANCE * reference:
            raise dataset_error(recording.path, None, f"its t column says {rate:g} Hz, {timed[0].path.name}'s "
                                f"{reference:g} Hz", "record every demonstration at one rate")
    if rate_hz is not None and abs(rate_hz - reference) > RATE_TOLERANCE * reference:
        raise dataset_error(timed[0].path, None,
                            f"its t column says {reference:g} Hz, the rate given is {rate_hz:g} Hz",
                            "drop the rate argument (the t column gives it), or correct it")
    return reference


def read_csv_folder(folder: str | Path, *, rate_hz: float | None = None,
                    concept_of_effect: ConceptOfEffect | None = None) -> DemoDataset:
    """The demonstrations of a CSV folder, in ``labels.csv``'s order; ``DatasetError`` names the file,
    line and fix of anything that keeps it from being read."""
    folder = Path(folder)
    labels = read_labels(folder)
    recordings = [read_recording(folder / label.file) for label in labels]
    first = recordings[0]
    for recording in recordings[1:]:
        if recording.joints != first.joints:
            raise dataset_error(recording.path, recording.header_line, f"joints {','.join(recording.joints)} differ "
                                f"from {first.path.name}'s {','.join(first.joints)}",
                                "give every demonstration the same joint columns, in the same order")
    return assemble([r.frames for r in recordings], [label.effect for label in labels],
                    [label.action for label in labels], _rate(recordings, rate_hz), first.joints, concept_of_effect)
