"""read_dataset picks the reader by the path, and says what it takes when no reader takes it."""

from __future__ import annotations

import pytest

from cil.datasets import DatasetError, read_dataset
from cil.datasets.formats import FORMATS
from tests.support.datasets import recorded


def test_a_npz_is_read_with_its_own_labels(tmp_path):
    dataset = recorded()
    read = read_dataset(dataset.save(tmp_path / "demos.npz"), concept_of_effect=lambda effect: "ignored")
    assert (read.concept, read.effect, read.action) == (dataset.concept, dataset.effect, dataset.action)


@pytest.mark.parametrize(("name", "kwargs", "problem"), [
    ("missing.ts", {}, f"no such file or folder; pass one of: {FORMATS}"),
    ("demos.h5", {}, f"unknown kind of recording (.h5); pass one of: {FORMATS}"),
    ("demos.npz", {"rate_hz": 50.0}, "a .npz has its own rate; drop the rate"),
    ("demos.ts", {"joints": ("a",), "labels": "l.csv"}, "--labels, --joints only apply to a ROS 2 bag; drop them"),
])
def test_a_path_no_reader_takes_is_named_with_the_fix(tmp_path, name, kwargs, problem):
    path = tmp_path / name
    if name != "missing.ts":
        path.write_text("not a recording\n")
    with pytest.raises(DatasetError) as caught:
        read_dataset(path, **kwargs)
    assert str(caught.value).startswith(f"{path}: {problem}")


def test_a_damaged_npz_says_what_numpy_found_and_the_fix(tmp_path):
    path = tmp_path / "demos.npz"
    path.write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(DatasetError, match=r"demos\.npz: .*; pass a file written by cil record-demos \(DemoDataset"):
        read_dataset(path)
