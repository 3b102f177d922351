"""A folder of CSV files read as the dataset cil record-demos wrote, bit for bit, and every way a
hand-made folder can be wrong named with its file, line and fix."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from cil.behaviours.dataset import DemoDataset
from cil.datasets import DatasetError, read_dataset
from cil.datasets.csv_folder import read_csv_folder
from tests.support.datasets import assert_same_demonstrations, demo_name, lesson_concept, recorded, write_csv_folder


@pytest.fixture(scope="module")
def dataset() -> DemoDataset:
    return recorded()


@pytest.fixture
def folder(dataset: DemoDataset, tmp_path: Path) -> Path:
    """The first three demonstrations as a CSV folder, to break."""
    small = DemoDataset(dataset.sequences[:3], dataset.action[:3], dataset.concept[:3], dataset.effect[:3],
                        dataset.rate_hz, dataset.seed, dataset.joints)
    return write_csv_folder(small, tmp_path / "demos")


@pytest.mark.parametrize("times", [False, True], ids=["no-t-column", "t-column"])
def test_a_csv_folder_reads_back_as_the_npz(dataset, tmp_path, times):
    folder = write_csv_folder(dataset, tmp_path / "demos", times=times)
    dataset.save(tmp_path / "demos.npz")
    from_npz = read_dataset(tmp_path / "demos.npz")
    read = read_dataset(folder, concept_of_effect=lesson_concept)
    assert_same_demonstrations(read, from_npz)
    assert_same_demonstrations(read, dataset)


def test_the_action_defaults_to_the_effect_and_an_unknown_effect_is_its_own_concept(folder):
    (folder / "labels.csv").write_text(f"file,effect\n{demo_name(0)},angry\n{demo_name(1)},angry\n"
                                       f"{demo_name(2)},surprised\n")
    read = read_dataset(folder, concept_of_effect=lesson_concept)
    assert read.action == ("angry", "angry", "surprised")
    assert read.concept == ("anger", "anger", "surprised")  # Table I knows angry, not surprised
    assert read_dataset(folder).concept == read.effect  # no table: each effect its own concept


def test_without_t_the_rate_is_the_argument_or_cil_record_demos_rate(folder):
    assert read_csv_folder(folder).rate_hz == 50.0
    assert read_csv_folder(folder, rate_hz=30.0).rate_hz == 30.0


def _edit(path: Path, line: int, text: str) -> None:
    lines = path.read_text().splitlines()
    lines[line - 1] = text
    path.write_text("\n".join(lines) + "\n")


def _error(folder: Path, **kwargs) -> str:
    with pytest.raises(DatasetError) as caught:
        read_dataset(folder, **kwargs)
    return str(caught.value)


def test_a_csv_with_other_joints_is_named_with_its_header_line(folder):
    _edit(folder / demo_name(1), 1, "RShoulderPitch,RShoulderRoll,RElbowYaw,LElbowRoll")
    message = _error(folder)
    assert message.startswith(f"{folder / demo_name(1)}:1: joints RShoulderPitch,RShoulderRoll,RElbowYaw,LElbowRoll "
                              f"differ from {demo_name(0)}'s")
    assert "give every demonstration the same joint columns" in message


@pytest.mark.parametrize(("cell", "problem"), [
    ("0.1x", "column RShoulderRoll: '0.1x' is not a number"),
    ("nan", "column RShoulderRoll: nan is not finite (NaN and inf are not allowed)"),
    ("-inf", "column RShoulderRoll: -inf is not finite"),
    ("", "column RShoulderRoll: '' is not a number"),
])
def test_a_bad_cell_is_named_with_its_file_line_and_column(folder, cell, problem):
    _edit(folder / demo_name(2), 5, f"0.5,{cell},0.2,0.3")
    message = _error(folder)
    assert message.startswith(f"{folder / demo_name(2)}:5: {problem}")
    assert "; " in message


def test_a_row_of_too_few_cells_is_named(folder):
    _edit(folder / demo_name(0), 3, "0.5,0.2")
    assert _error(folder).startswith(f"{folder / demo_name(0)}:3: 2 cells, the header has 4; give every row one cell")


def test_an_empty_demonstration_is_named(folder):
    (folder / demo_name(1)).write_text("RShoulderPitch,RShoulderRoll,RElbowYaw,RElbowRoll\n")
    assert _error(folder) == (f"{folder / demo_name(1)}: an empty demonstration: no rows below the header; record at "
                              "least one frame, or delete the file and its line in labels.csv")


def test_a_csv_not_in_labels_is_named(folder):
    (folder / "extra.csv").write_text((folder / demo_name(0)).read_text())
    assert _error(folder) == (f"{folder / 'extra.csv'}: not in labels.csv (1 such file(s): ['extra.csv']); add a "
                              f"line 'extra.csv,EFFECT' to {folder / 'labels.csv'}, or move the file out of the folder")


def test_a_labels_line_naming_a_missing_file_is_named(folder):
    (folder / demo_name(2)).unlink()
    assert _error(folder) == (f"{folder / 'labels.csv'}:4: {demo_name(2)} is not in {folder}; put {demo_name(2)} in "
                              "the folder, or delete the line")


def test_a_labels_line_without_effect_is_named(folder):
    _edit(folder / "labels.csv", 3, f"{demo_name(1)},,hit_head")
    assert _error(folder).startswith(f"{folder / 'labels.csv'}:3: {demo_name(1)} has no effect; write the effect")


@pytest.mark.parametrize(("text", "problem"), [
    ("file,action\n", "header file,action lacks column(s) ['effect']"),
    ("file,effect,mood\n", "unknown column(s) ['mood']"),
])
def test_a_labels_header_is_checked(folder, text, problem):
    (folder / "labels.csv").write_text(text)
    assert _error(folder).startswith(f"{folder / 'labels.csv'}:1: {problem}; ")


def test_a_file_listed_twice_is_named(folder):
    labels = folder / "labels.csv"
    labels.write_text(labels.read_text() + f"{demo_name(0)},happy\n")
    assert _error(folder).startswith(f"{labels}:5: {demo_name(0)} is listed twice (first on line 2)")


def test_a_folder_without_labels_says_what_to_add(folder):
    (folder / "labels.csv").unlink()
    assert _error(folder).startswith(f"{folder}: no labels.csv in the folder; add labels.csv with the header "
                                     "file,effect[,action]")


def test_times_must_increase_and_keep_one_step(dataset, tmp_path):
    small = DemoDataset(dataset.sequences[:2], dataset.action[:2], dataset.concept[:2], dataset.effect[:2],
                        dataset.rate_hz, dataset.seed, dataset.joints)
    folder = write_csv_folder(small, tmp_path / "timed", times=True)
    frame = ",".join(repr(float(v)) for v in small.sequences[0][4])
    _edit(folder / demo_name(0), 6, f"0.07,{frame}")  # the frame at 0.08 s says 0.07 s
    assert re.match(rf"{re.escape(str(folder / demo_name(0)))}:6: time step 0\.01 s strays more than 5% from "
                    r"the file's median step 0\.02 s; resample", _error(folder))
    _edit(folder / demo_name(0), 6, f"0.06,{frame}")
    assert _error(folder).startswith(f"{folder / demo_name(0)}:6: t = 0.06 does not come after 0.06")


def test_files_of_two_rates_or_a_rate_against_t_are_refused(dataset, tmp_path):
    small = DemoDataset(dataset.sequences[:2], dataset.action[:2], dataset.concept[:2], dataset.effect[:2],
                        dataset.rate_hz, dataset.seed, dataset.joints)
    folder = write_csv_folder(small, tmp_path / "timed", times=True)
    assert _error(folder, rate_hz=30.0).startswith(f"{folder / demo_name(0)}: its t column says 50 Hz, the rate given "
                                                   "is 30 Hz; drop the rate argument")
    text = (folder / demo_name(1)).read_text().splitlines()
    slow = [text[0]] + [f"{k / 25.0!r},{line.partition(',')[2]}" for k, line in enumerate(text[1:])]
    (folder / demo_name(1)).write_text("\n".join(slow) + "\n")
    assert _error(folder).startswith(f"{folder / demo_name(1)}: its t column says 25 Hz, {demo_name(0)}'s 50 Hz; "
                                     "record every demonstration at one rate")


def test_bag_options_on_a_folder_are_refused(folder):
    assert _error(folder, topic="/joint_states").startswith(f"{folder}: --topic only apply to a ROS 2 bag; drop them")
