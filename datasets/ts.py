"""A UEA/UCR time-series archive file (``.ts``, the sktime/aeon text format), read without aeon.

The format: ``#`` comment lines, header lines (``@problemName``, ``@timeStamps``, ``@univariate``,
``@classLabel true a b c``, ...), ``@data``, then one case per line: its dimensions separated by
``:``, each dimension's values by ``,``, the class label last. Each case is one demonstration, its
class label both its effect and its action; its dimensions are the joints ``d0, d1, ...``. Cases
may differ in length; within a case every dimension has as many values.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cil.behaviours.dataset import DemoDataset
from cil.datasets.assemble import ConceptOfEffect, assemble
from cil.datasets.errors import dataset_error, unreadable
from cil.datasets.tables import number

#: the archive's own rate is not in the file: one sample a second unless the caller knows better
DEFAULT_RATE_HZ = 1.0
MISSING = "?"


def _header(path: Path, lines: list[str]) -> tuple[dict[str, tuple[int, list[str]]], int]:
    """The ``@`` lines before ``@data`` (tag -> its line and words) and the line ``@data`` is on."""
    tags: dict[str, tuple[int, list[str]]] = {}
    for n, text in enumerate(lines, start=1):
        text = text.strip()
        if not text or text.startswith("#"):
            continue
        if not text.startswith("@"):
            raise dataset_error(path, n, f"{text[:40]!r} before @data",
                                "start the file with its @ header lines, then @data, then one case per line")
        tag, *words = text.split()
        if tag.lower() == "@data":
            return tags, n
        tags[tag.lower()] = (n, words)
    raise dataset_error(path, None, "no @data line", "end the header with @data and put the cases below it")


def _flag(path: Path, tags: dict[str, tuple[int, list[str]]], tag: str) -> bool:
    line, words = tags.get(tag, (None, ["false"]))
    if not words or words[0].lower() not in ("true", "false"):
        raise dataset_error(path, line, f"{tag} needs true or false, got {' '.join(words)!r}",
                            f"write {tag} true or false")
    return words[0].lower() == "true"


def _class_labels(path: Path, tags: dict[str, tuple[int, list[str]]]) -> list[str]:
    if "@classlabel" not in tags:
        raise dataset_error(path, None, "no @classLabel line: the cases have no class labels (effects)",
                            "add @classLabel true LABEL1 LABEL2 ... before @data, and each case's label last")
    line, words = tags["@classlabel"]
    if not _flag(path, tags, "@classlabel") or len(words) < 2:
        raise dataset_error(path, line, "@classLabel names no labels: each case needs one as its effect",
                            "write @classLabel true LABEL1 LABEL2 ... and end each case with its label")
    return words[1:]


def _case(path: Path, line: int, text: str, labels: list[str]) -> tuple[np.ndarray, str]:
    """One case: its (T, D) values and its label."""
    *dimensions, label = [part.strip() for part in text.split(":")]
    if not dimensions:
        raise dataset_error(path, line, "a case with a label but no values",
                            "write the values of each dimension, then ':' and the class label")
    if label not in labels:
        raise dataset_error(path, line, f"class label {label!r} is not among @classLabel's {labels}",
                            "add it to the @classLabel line, or correct the case's label")
    series = []
    for d, dimension in enumerate(dimensions):
        cells = [cell.strip() for cell in dimension.split(",")]
        if MISSING in cells:
            raise dataset_error(path, line, f"dimension d{d} has a missing value '?' (value "
                                f"{cells.index(MISSING) + 1}): NaN is not allowed in a demonstration",
                                "fill the missing values (e.g. interpolate them) or drop the case")
        if cells == [""]:
            raise dataset_error(path, line, f"dimension d{d} has no values", "write at least one value per dimension")
        series.append([number(path, line, f"d{d}", cell) for cell in cells])
    lengths = {len(s) for s in series}
    if len(lengths) > 1:
        raise dataset_error(path, line, f"its dimensions have {[len(s) for s in series]} values",
                            "give every dimension of a case as many values (one per frame)")
    return np.array(series, dtype=np.float64).T, label


def read_ts(path: str | Path, *, rate_hz: float | None = None,
            concept_of_effect: ConceptOfEffect | None = None) -> DemoDataset:
    """Every case of a ``.ts`` file, in its order; ``DatasetError`` names the line and the fix."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise unreadable(path, exc) from exc
    except UnicodeDecodeError as exc:
        raise dataset_error(path, None, f"not a text file ({exc.reason})", "pass a .ts text file") from exc
    tags, data_line = _header(path, lines)
    if _flag(path, tags, "@timestamps"):
        raise dataset_error(path, tags["@timestamps"][0], "@timeStamps true: timestamped values are not read",
                            "export the archive without timestamps (values only), a fixed rate per file")
    labels = _class_labels(path, tags)
    cases: list[tuple[int, np.ndarray, str]] = []
    for n, text in enumerate(lines[data_line:], start=data_line + 1):
        if not text.strip() or text.strip().startswith("#"):
            continue
        x, label = _case(path, n, text.strip(), labels)
        if cases and x.shape[1] != cases[0][1].shape[1]:
            raise dataset_error(path, n, f"{x.shape[1]} dimension(s), the first case (line {cases[0][0]}) has "
                                f"{cases[0][1].shape[1]}", "give every case the same dimensions")
        cases.append((n, x, label))
    if not cases:
        raise dataset_error(path, data_line, "no cases below @data", "write one case per line below @data")
    sequences, effects = [x for _, x, _ in cases], [label for _, _, label in cases]
    joints = [f"d{d}" for d in range(cases[0][1].shape[1])]
    return assemble(sequences, effects, effects, DEFAULT_RATE_HZ if rate_hz is None else rate_hz, joints,
                    concept_of_effect)

