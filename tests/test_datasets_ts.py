"""A UEA/UCR .ts file read as the dataset it was written from (cases of unequal lengths, floats bit
for bit), and each way a case or the header can be wrong named with its line and fix."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cil.behaviours.dataset import DemoDataset
from cil.datasets import DatasetError, read_dataset
from tests.support.datasets import recorded, write_ts

HEADER = "@problemName toy\n@timeStamps false\n@univariate false\n@classLabel true up down\n@data\n"


@pytest.fixture(scope="module")
def dataset() -> DemoDataset:
    return recorded()


def test_a_ts_file_reads_back_as_the_npz(dataset, tmp_path):
    dataset.save(tmp_path / "demos.npz")
    npz = read_dataset(tmp_path / "demos.npz")
    read = read_dataset(write_ts(dataset, tmp_path / "demos.ts"), rate_hz=npz.rate_hz)
    assert len({len(x) for x in read.sequences}) > 1  # unequal lengths
    for x, y in zip(read.sequences, npz.sequences):
        assert np.array_equal(x, y)
    # the class label is the effect and the action; the dimensions are d0, d1, ...
    assert read.action == read.effect == npz.action
    assert read.joints == ("d0", "d1", "d2", "d3")
    assert read.rate_hz == 50.0


def test_the_rate_is_one_hertz_unless_given_and_comments_and_case_are_free(tmp_path):
    path = tmp_path / "toy.ts"
    path.write_text("# a comment\n@ProblemName toy\n@TIMESTAMPS false\n@classlabel true up down\n@data\n"
                    "1,2,3:4,5,6:up\n\n# between cases\n7,8:9,10:down\n")
    read = read_dataset(path)
    assert read.rate_hz == 1.0
    assert [x.tolist() for x in read.sequences] == [[[1, 4], [2, 5], [3, 6]], [[7, 9], [8, 10]]]
    assert read.effect == ("up", "down")


def _error(path: Path, text: str) -> str:
    path.write_text(text)
    with pytest.raises(DatasetError) as caught:
        read_dataset(path)
    return str(caught.value)


@pytest.mark.parametrize(("cases", "line", "problem"), [
    ("1,2:3,4:up\n1,?,3:4,5,6:down\n", 7, ("dimension d0 has a missing value '?' (value 2): NaN is not allowed in "
                                           "a demonstration; fill the missing values (e.g. interpolate them) or drop "
                                           "the case")),
    ("1,2:3,4:sideways\n", 6, "class label 'sideways' is not among @classLabel's ['up', 'down']; add it to the @cl"),
    ("1,2:3,x:up\n", 6, "column d1: 'x' is not a number"),
    ("1,2:3,NaN:up\n", 6, "column d1: NaN is not finite"),
    ("1,2,3:4,5:up\n", 6, "its dimensions have [3, 2] values; give every dimension of a case as many values"),
    ("1,2:3,4:up\n1,2:up\n", 7, "1 dimension(s), the first case (line 6) has 2; give every case the same dimensions"),
    ("1,2:3,4:up\n1,2,:up\n", 7, "column d0: '' is not a number"),
])
def test_a_bad_case_is_named_with_its_line(tmp_path, cases, line, problem):
    path = tmp_path / "bad.ts"
    assert _error(path, HEADER + cases).startswith(f"{path}:{line}: {problem}")


@pytest.mark.parametrize(("text", "where", "problem"), [
    ("@problemName toy\n@data\n1,2:up\n", "", "no @classLabel line: the cases have no class labels (effects); add @"),
    ("@classLabel false\n@data\n1,2\n", ":1", "@classLabel names no labels"),
    ("@timeStamps true\n@classLabel true up\n@data\n(0,1),(1,2):up\n", ":1",
     "@timeStamps true: timestamped values are not read; export the archive without timestamps"),
    ("@classLabel true up\n1,2:up\n", ":2", "'1,2:up' before @data"),
    ("@classLabel true up\n", "", "no @data line"),
    ("@classLabel true up\n@data\n", ":2", "no cases below @data"),
])
def test_a_bad_header_is_named(tmp_path, text, where, problem):
    path = tmp_path / "bad.ts"
    assert _error(path, text).startswith(f"{path}{where}: {problem}")
