"""``read_dataset``: one call for any recording a user brings, the reader picked by the path."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from cil.behaviours.dataset import DEFAULT_JOINTS, DemoDataset
from cil.datasets.assemble import ConceptOfEffect
from cil.datasets.csv_folder import read_csv_folder
from cil.datasets.errors import dataset_error
from cil.datasets.formats import FORMATS
from cil.datasets.rosbag import DEFAULT_TOPIC, read_rosbag
from cil.datasets.ts import read_ts


def is_rosbag(path: Path) -> bool:
    """A ROS 2 bag: an ``.mcap`` file, or a rosbag2 folder (``metadata.yaml`` beside its ``.mcap``)."""
    if path.is_dir():
        return (path / "metadata.yaml").is_file() and any(path.glob("*.mcap"))
    return path.suffix == ".mcap"


def read_dataset(path: str | Path, *, labels: str | Path | None = None, joints: Sequence[str] | None = None,
                 rate_hz: float | None = None, topic: str | None = None,
                 concept_of_effect: ConceptOfEffect | None = None) -> DemoDataset:
    """The demonstrations at ``path``: a ``.npz`` as written (its own labels), a CSV folder, a
    ``.ts`` file, or a ROS 2 bag cut by the time ranges of ``labels`` (``joints`` and ``topic``
    pick what it reads). Each demonstration's concept is ``concept_of_effect(effect)``, or its
    effect when that is None or raises KeyError. ``DatasetError`` says what is wrong, where, and
    the fix, also for options that do not fit the format."""
    path = Path(path)
    if not path.exists():
        raise dataset_error(path, None, "no such file or folder", f"pass one of: {FORMATS}")
    bag = is_rosbag(path)
    bag_only = {"--labels": labels, "--topic": topic, "--joints": joints}
    given = [flag for flag, value in bag_only.items() if value is not None]
    if not bag and given:
        raise dataset_error(path, None, f"{', '.join(given)} only apply to a ROS 2 bag",
                            "drop them (a CSV folder and a .ts file carry their own labels and columns)")
    if bag:
        if labels is None:
            raise dataset_error(path, None, "a bag needs its labels: the time range and effect of each demonstration",
                                "pass a labels CSV (--labels) with columns start,end,effect[,action]")
        return read_rosbag(path, labels, joints=DEFAULT_JOINTS if joints is None else joints,
                           topic=DEFAULT_TOPIC if topic is None else topic, rate_hz=rate_hz,
                           concept_of_effect=concept_of_effect)
    if path.is_dir():
        return read_csv_folder(path, rate_hz=rate_hz, concept_of_effect=concept_of_effect)
    if path.suffix == ".ts":
        return read_ts(path, rate_hz=rate_hz, concept_of_effect=concept_of_effect)
    if path.suffix == ".npz":
        if rate_hz is not None:
            raise dataset_error(path, None, "a .npz has its own rate", "drop the rate")
        try:
            return DemoDataset.load(path)
        except ValueError as exc:
            raise dataset_error(path, None, str(exc).removeprefix(f"{path}: "),
                                "pass a file written by cil record-demos (DemoDataset.save)") from exc
    raise dataset_error(path, None, f"unknown kind of recording ({path.suffix or 'no suffix'})",
                        f"pass one of: {FORMATS}")
