"""Saving and loading a memory, and rejecting bad input without changing anything."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cil.agents.memory import ConceptMemory, MemoryParams
from cil.experiment.synthetic import gesture


@pytest.fixture(scope="module")
def memory() -> ConceptMemory:
    """A memory with prototypes and exemplars in two concepts."""
    rng = np.random.default_rng(0)
    mem = ConceptMemory(MemoryParams(k_cutoff=-10.0), seed=3)
    for _ in range(4):
        mem.observe(gesture("fist_up_down", rng), "happy")
    mem.observe(gesture("cut_through", rng), "disgusted")
    mem.observe(gesture("cut_through", rng), "disgusted")
    assert mem.ltm_size == 1 and mem.wm_size == 2
    return mem


def test_round_trip_recognises_bit_identically(memory: ConceptMemory, tmp_path: Path) -> None:
    path = memory.save(tmp_path / "memory.npz")
    loaded = ConceptMemory.load(path)
    assert loaded.snapshot() == memory.snapshot()
    assert loaded.params == memory.params and loaded.seed == memory.seed
    rng = np.random.default_rng(1)
    for action in ("fist_up_down", "cut_through", "air_kiss"):
        x = gesture(action, rng)
        assert loaded.recognize(x) == memory.recognize(x)  # exact float equality
    np.testing.assert_array_equal(loaded.generate("happy"), memory.generate("happy"))
    np.testing.assert_array_equal(loaded.prototype_distances().distances, memory.prototype_distances().distances)
    # Learning goes on identically after the round trip.
    x = gesture("fist_up_down", rng)
    a, b = memory.copy(), loaded
    ra, rb = a.observe(x, "happy"), b.observe(x, "happy")
    assert (ra.outcome, ra.element_id, ra.log_likelihood) == (rb.outcome, rb.element_id, rb.log_likelihood)
    assert a.snapshot() == b.snapshot()


def test_empty_memory_round_trips(tmp_path: Path) -> None:
    loaded = ConceptMemory.load(ConceptMemory(seed=5).save(tmp_path / "empty.npz"))
    assert (loaded.wm_size, loaded.ltm_size, loaded.seed, loaded.n_dims) == (0, 0, 5, None)


def test_file_holds_no_pickles(memory: ConceptMemory, tmp_path: Path) -> None:
    path = memory.save(tmp_path / "memory.npz")
    with np.load(path, allow_pickle=False) as data:
        manifest = json.loads(str(data["manifest"][()]))
        assert manifest["format"] == "concept-memory" and manifest["version"] == 1
        assert all(data[name].dtype != object for name in data.files)


def test_a_file_from_before_the_scale_free_floor_keeps_its_units(memory: ConceptMemory, tmp_path: Path) -> None:
    """Params saved without covar_floor / frames_per_state / join_tolerance / recall_weights are read
    as the memory learned and recalled with them (before join_tolerance, whatever clustered with a
    prototype joined it; before recall_weights, recall read every model as trained)."""

    def drop_new_fields(arrays):
        manifest = json.loads(str(arrays["manifest"][()]))
        for field in ("covar_floor", "frames_per_state", "join_tolerance", "recall_weights"):
            del manifest["params"][field]
        arrays["manifest"] = np.array(json.dumps(manifest))

    old = _rewrite(memory.save(tmp_path / "memory.npz"), tmp_path / "old.npz", drop_new_fields)
    params = ConceptMemory.load(old).params
    assert (params.covar_floor, params.frames_per_state, params.min_covar) == ("input_units", None, memory.params.min_covar)
    assert params.join_tolerance is None and memory.params.join_tolerance is not None
    assert params.recall_weights == "none" and memory.params.recall_weights == "repeat_spread"


def _rewrite(path: Path, out: Path, change) -> Path:
    with np.load(path, allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    change(arrays)
    with out.open("wb") as fh:
        np.savez(fh, **arrays)
    return out


def _edit_manifest(key: str, value):
    def change(arrays):
        manifest = json.loads(str(arrays["manifest"][()]))
        manifest[key] = value
        arrays["manifest"] = np.array(json.dumps(manifest))

    return change


def _first_element(arrays) -> str:
    return next(name for name in arrays if name.endswith(".transmat")).split(".")[0]


DAMAGE = {
    "version": _edit_manifest("version", 99),
    "format": _edit_manifest("format", "something-else"),
    "params": _edit_manifest("params", {"n_states": -1}),
    "transmat-rows": lambda a: a.__setitem__(f"{_first_element(a)}.transmat", a[f"{_first_element(a)}.transmat"] * 2),
    "covars-not-pd": lambda a: a.__setitem__(f"{_first_element(a)}.covars", -a[f"{_first_element(a)}.covars"]),
    "nan-member": lambda a: a.__setitem__(f"{_first_element(a)}.m0", np.full((5, 4), np.nan)),
    "missing-array": lambda a: a.pop(f"{_first_element(a)}.means"),
    "no-manifest": lambda a: a.pop("manifest"),
}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_damaged_content_is_rejected(memory: ConceptMemory, tmp_path: Path, damage: str) -> None:
    path = _rewrite(memory.save(tmp_path / "memory.npz"), tmp_path / "damaged.npz", DAMAGE[damage])
    with pytest.raises(ValueError, match="damaged memory file"):
        ConceptMemory.load(path)


def test_truncated_or_foreign_files_are_rejected(memory: ConceptMemory, tmp_path: Path) -> None:
    data = memory.save(tmp_path / "memory.npz").read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(data[: len(data) // 2])
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a memory at all")
    for path in (truncated, garbage, tmp_path / "missing.npz"):
        with pytest.raises(ValueError, match="not a readable memory file"):
            ConceptMemory.load(path)
    flipped = bytearray(data)
    # the zip CRC catches a flipped byte of a member (a local header's extra field has none)
    flipped[data.index(b"\x93NUMPY", len(data) // 2) + 64] ^= 0xFF
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(bytes(flipped))
    with pytest.raises(ValueError, match="memory file"):
        ConceptMemory.load(corrupt)
    assert zipfile.is_zipfile(tmp_path / "memory.npz")


BAD_INPUT = {
    "nan": (np.full((20, 4), np.nan), "must be finite"),
    "inf": (np.array([[np.inf, 0, 0, 0]] * 5), "must be finite"),
    "empty-T": (np.zeros((0, 4)), "T >= 1 frames"),
    "empty-D": (np.zeros((5, 0)), "D >= 1"),
    "wrong-D": (np.zeros((20, 3)), "D=4 columns"),
    "1-D": (np.zeros(20), "must be 2-D"),
    "3-D": (np.zeros((2, 20, 4)), "must be 2-D"),
    "text": ([["a", "b"]], "numeric"),
    "huge": (np.full((5, 4), 1e200), r"\|x\| <= 1e\+100"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUT))
def test_bad_input_raises_and_leaves_memory_unchanged(memory: ConceptMemory, case: str) -> None:
    x, message = BAD_INPUT[case]
    before = memory.snapshot()
    with pytest.raises(ValueError, match=message):
        memory.observe(x, "happy")
    with pytest.raises(ValueError, match=message):
        memory.recognize(x)
    assert memory.snapshot() == before


@pytest.mark.parametrize("effect", ["", None, 3])
def test_bad_effect_raises(memory: ConceptMemory, effect) -> None:
    before = memory.snapshot()
    with pytest.raises(ValueError, match="effect must be a non-empty str"):
        memory.observe(np.zeros((10, 4)), effect)
    assert memory.snapshot() == before


@pytest.mark.parametrize("seed", [-1, 1.5, "0", True])
def test_bad_seed_raises(seed) -> None:
    with pytest.raises(ValueError, match="seed must be a non-negative int"):
        ConceptMemory(seed=seed)


def test_params_are_validated() -> None:
    with pytest.raises(ValueError, match="n_states"):
        MemoryParams(n_states=0)
    with pytest.raises(ValueError, match="topology"):
        MemoryParams(topology="circular")
    with pytest.raises(ValueError, match="extra"):
        MemoryParams(unknown=1)
