"""`cil experiment --dataset` on the same demonstrations as a .npz, a CSV folder and a ROS 2 bag
gives the same results.json; `--test` keeps a .ts archive's own split (one fold); a recording that
cannot be read is a clean error (file:line: problem; fix, exit 2), not a traceback."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cil.behaviours.dataset import DemoDataset
from cil.runtime.cli import main
from tests.support.datasets import recorded, write_csv_folder, write_rosbag, write_ts

pytestmark = pytest.mark.slow

TIMING = ("seconds", "_ms")


def untimed(value: object) -> object:
    """results.json without what the clock decides."""
    if isinstance(value, dict):
        return {k: untimed(v) for k, v in value.items() if not any(t in k for t in TIMING)}
    if isinstance(value, list):
        return [untimed(v) for v in value]
    return value


def experiment(out: Path, *args: str) -> dict:
    assert main(["experiment", "--folds", "2", "--workers", "1", "--baselines", "--out", str(out), *args]) == 0
    return json.loads((out / "results.json").read_text())


def halves(dataset: DemoDataset) -> tuple[DemoDataset, DemoDataset]:
    """Every action's first demonstration to train on, its second to test on (the round-robin order)."""
    n = len(dataset) // 2
    train, test = (DemoDataset(dataset.sequences[part], dataset.action[part], dataset.concept[part],
                               dataset.effect[part], dataset.rate_hz, dataset.seed, dataset.joints)
                   for part in (slice(0, n), slice(n, None)))
    return train, test


def test_the_same_demonstrations_in_any_format_give_the_same_results(tmp_path):
    dataset = recorded()
    npz = dataset.save(tmp_path / "demos.npz")
    folder = write_csv_folder(dataset, tmp_path / "demos")
    bag, labels = write_rosbag(dataset, tmp_path / "bag", tmp_path / "ranges.csv")
    reference = untimed(experiment(tmp_path / "npz", "--dataset", str(npz)))
    assert reference["n_demonstrations"] == len(dataset) and len(reference["folds"]) == 2
    assert untimed(experiment(tmp_path / "csv", "--dataset", str(folder))) == reference
    assert untimed(experiment(tmp_path / "bag", "--dataset", str(bag), "--labels", str(labels))) == reference


def test_test_keeps_an_archives_own_split(tmp_path, capsys):
    train, test = halves(recorded())
    k_fold = experiment(tmp_path / "folds", "--dataset", str(recorded().save(tmp_path / "demos.npz")))
    results = experiment(tmp_path / "split", "--dataset", str(write_ts(train, tmp_path / "X_TRAIN.ts")),
                         "--test", str(write_ts(test, tmp_path / "X_TEST.ts")))
    assert set(results) == set(k_fold)  # the same results.json
    assert len(results["folds"]) == 1 and results["n_demonstrations"] == len(train) + len(test)
    fold = results["folds"][0]
    assert len(fold["scores"]) == len(train)  # every training demonstration learned (and scored first)
    assert "over 1 folds" in capsys.readouterr().out


def test_an_unreadable_recording_is_a_clean_error(tmp_path, capsys):
    folder = write_csv_folder(halves(recorded())[0], tmp_path / "demos")
    (folder / "demo003.csv").write_text("RShoulderPitch,RShoulderRoll,RElbowYaw,RElbowRoll\n0.1,0.2,oops,0.4\n")
    assert main(["experiment", "--dataset", str(folder), "--out", str(tmp_path / "out"), "--baselines"]) == 2
    err = capsys.readouterr().err
    assert err == (f"cil experiment: {folder / 'demo003.csv'}:2: column RElbowYaw: 'oops' is not a number; write a "
                   "decimal number such as 0.25\n")
    assert main(["experiment", "--dataset", str(folder), "--test", str(tmp_path / "bag.mcap"), "--out",
                 str(tmp_path / "out")]) == 2
    assert "a bag's ranges are --dataset's --labels" in capsys.readouterr().err
