"""The cache of derived arrays: a second call reads what the first computed, to the bit; another
spec, library version or code is another file; a broken file or folder costs only the time."""

from __future__ import annotations

import importlib.metadata
import logging
import os
import subprocess
import sys

import numpy as np
import pytest

from cil.agents.perception.expression import ExpressionParams, ExpressionRecogniser
from cil.behaviours.lesson import load_lesson
from cil.runtime.cache import CACHE_DIR_ENV, KEPT_PER_KIND, cache_key, cached_arrays, code_digest, library_version
from cil.sim.action_recognition import ActionRecogniser, ActionRecognitionParams

PACKAGES = ("cil.signals",)


class Builder:
    """A build that counts its calls."""

    def __init__(self, value: float = 1.5) -> None:
        self.calls, self.value = 0, value

    def __call__(self) -> dict[str, np.ndarray]:
        self.calls += 1
        return {"x": np.arange(5) * self.value, "names": np.array(["a", "bc"])}


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv(CACHE_DIR_ENV, str(folder))
    return folder


def same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_a_second_call_reads_the_first_ones_arrays_and_another_spec_builds_again(cache):
    build = Builder()
    first = cached_arrays("thing", {"n": 5, "seed": 1}, build, PACKAGES)
    second = cached_arrays("thing", {"seed": 1, "n": 5}, build, PACKAGES)  # the same spec, keys in another order
    assert build.calls == 1 and same(first, second) and same(first, Builder()())
    assert [p.name for p in cache.iterdir()] == [cache_key("thing", {"n": 5, "seed": 1}, PACKAGES)]
    cached_arrays("thing", {"n": 5, "seed": 2}, build, PACKAGES)
    cached_arrays("thing", {"n": 5, "seed": 1}, build, PACKAGES, libraries=("numpy",))
    assert build.calls == 3 and len(list(cache.iterdir())) == 3


def test_a_change_to_any_file_of_the_packages_is_another_key(tmp_path, monkeypatch):
    package = tmp_path / "digested_pkg"
    (package / "data").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "data" / "table.txt").write_text("1 2 3")
    monkeypatch.syspath_prepend(str(tmp_path))
    before = code_digest(("digested_pkg",))
    (package / "data" / "table.txt").write_text("1 2 4")
    code_digest.cache_clear()
    changed = code_digest(("digested_pkg",))
    assert changed != before
    (package / "__pycache__").mkdir()
    (package / "__pycache__" / "x.pyc").write_bytes(b"bytecode")
    code_digest.cache_clear()
    assert code_digest(("digested_pkg",)) == changed  # bytecode is not code
    with pytest.raises(ValueError, match="not_a_package: not an installed package"):
        code_digest(("not_a_package",))


def test_an_unreadable_file_is_computed_again_and_replaced(cache, caplog):
    build = Builder()
    cache.mkdir()
    path = cache / cache_key("thing", {"n": 5}, PACKAGES)
    path.write_bytes(b"not a zip file")
    with caplog.at_level(logging.WARNING, logger="cil.runtime.cache"):
        arrays = cached_arrays("thing", {"n": 5}, build, PACKAGES)
    assert same(arrays, Builder()()) and build.calls == 1
    assert f"{path}: unreadable" in caplog.text
    assert same(cached_arrays("thing", {"n": 5}, build, PACKAGES), arrays) and build.calls == 1
    assert [p.name for p in cache.iterdir()] == [path.name]  # no temporary file left


def test_a_folder_that_cannot_be_written_or_an_empty_setting_only_costs_the_time(tmp_path, monkeypatch, caplog):
    blocked = tmp_path / "a file"
    blocked.write_text("")
    monkeypatch.setenv(CACHE_DIR_ENV, str(blocked / "cache"))
    build = Builder()
    with caplog.at_level(logging.WARNING, logger="cil.runtime.cache"):
        assert same(cached_arrays("thing", {}, build, PACKAGES), Builder()())
    assert "not kept" in caplog.text
    monkeypatch.setenv(CACHE_DIR_ENV, "")
    cached_arrays("thing", {}, build, PACKAGES)
    cached_arrays("thing", {}, build, PACKAGES)
    assert build.calls == 3


def test_a_spec_the_cache_cannot_key_on_is_refused(cache):
    with pytest.raises(TypeError, match="cannot key on a Builder"):
        cached_arrays("thing", {"build": Builder()}, Builder(), PACKAGES)


def test_a_read_face_space_and_gesture_templates_are_the_built_ones_to_the_bit(cache, monkeypatch):
    lesson = load_lesson()
    params = ExpressionParams(per_expression=6, n_components=8)
    built = ExpressionRecogniser.rendered(lesson.faces, params).classifier.to_arrays()
    read = ExpressionRecogniser.rendered(lesson.faces, params).classifier.to_arrays()
    gestures = {action: lesson.gesture_of(action) for action in lesson.actions[:3]}
    templates = ActionRecognitionParams(templates_per_action=2)
    first = ActionRecogniser.build(gestures, templates)
    again = ActionRecogniser.build(gestures, templates)
    assert sorted(p.name.split("-")[0] for p in cache.iterdir()) == ["face", "gesture"]
    monkeypatch.setenv(CACHE_DIR_ENV, "")
    assert same(read, built) and same(ExpressionRecogniser.rendered(lesson.faces, params).classifier.to_arrays(), built)
    fresh = ActionRecogniser.build(gestures, templates)
    for other in (again, fresh):
        assert other.labels == first.labels
        assert all(np.array_equal(a, b) for a, b in zip(other._paths, first._paths, strict=True))
    reordered = dict(reversed(list(gestures.items())))
    monkeypatch.setenv(CACHE_DIR_ENV, str(cache))
    assert ActionRecogniser.build(reordered, templates).labels != first.labels  # order is part of the key


def test_a_librarys_version_is_read_from_its_metadata_without_importing_it():
    """Importing pybullet prints its build time: an agent that reads its templates from the cache
    must not print it."""
    probe = ("import sys\nfrom cil.runtime.cache import library_version\n"
             "print(library_version('pybullet'), library_version('cv2'))\n"
             "assert 'pybullet' not in sys.modules and 'cv2' not in sys.modules\n")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    pybullet, cv2 = done.stdout.split()
    assert pybullet == importlib.metadata.version("pybullet") and cv2.startswith("opencv-python")
    with pytest.raises(ValueError, match="no_such_library: no installed distribution provides it"):
        library_version("no_such_library")


def test_of_each_kind_the_files_used_last_are_kept(cache):
    build = Builder()
    for seed in range(KEPT_PER_KIND):
        cached_arrays("thing", {"seed": seed}, build, PACKAGES)
    first = cache / cache_key("thing", {"seed": 0}, PACKAGES)
    old = first.stat().st_mtime - 60
    for path in cache.iterdir():
        os.utime(path, (old, old))
    cached_arrays("thing", {"seed": 0}, build, PACKAGES)  # read: used last
    cached_arrays("other", {}, build, PACKAGES)
    cached_arrays("thing", {"seed": KEPT_PER_KIND}, build, PACKAGES)  # one too many: the one used longest ago goes
    assert build.calls == KEPT_PER_KIND + 2
    kept = {p.name for p in cache.glob("thing-*.npz")}
    assert len(kept) == KEPT_PER_KIND and first.name in kept and (cache / cache_key("other", {}, PACKAGES)).exists()
