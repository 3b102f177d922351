"""Named memory presets: the paper's literal reading and the defaults, in the CLI, the agent and the configs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pydantic import ValidationError

from cil.agents.memory.agent import MemoryAgentParams
from cil.agents.memory.params import PAPER_MAX_MEMBERS, PRESETS, MemoryParams, preset_params
from cil.experiment.baselines import BASELINES, NEVER
from cil.runtime.config import ConfigError, load_config, validate_agent_params

REPO = Path(__file__).resolve().parents[1]


#: The paper preset as Table III was reproduced with (docs/results.md), field by field.
PAPER = {"n_states": 10, "frames_per_state": None, "k_cutoff": 0.5, "num_th": 3, "min_exemplars_with_prototype": 1, "min_exemplars_alone": 3,
         "topology": "left_to_right", "covariance_type": "diag", "covar_floor": "input_units", "min_covar": 0.03,
         "n_iter": 5, "tol": 1e-2, "ll_min_mode": "raw", "max_members": PAPER_MAX_MEMBERS, "distance_samples": 1, "distance_length": None,
         "merge_tolerance": None, "join_tolerance": None, "recall_scope": "ltm", "recall_end": "any_state", "recall_weights": "none", "dispute_tolerance": 0.25,
         "generation_smoothing": 0.5}
#: The baselines' HMMs and recall as docs/results.md's baselines were measured with.
REFERENCE = {**PAPER, "num_th": NEVER, "ll_min_mode": "per_frame", "max_members": NEVER, "distance_samples": 3,
             "recall_scope": "concept"}
#: A valid value other than the default for every MemoryParams field.
ALTERED = {"n_states": 4, "frames_per_state": 9.0, "k_cutoff": 1.5, "num_th": 5, "min_exemplars_with_prototype": 2, "min_exemplars_alone": 4,
           "topology": "ergodic", "covariance_type": "full", "covar_floor": "input_units", "min_covar": 0.5, "n_iter": 2, "tol": 0.5,
           "ll_min_mode": "raw", "max_members": 7, "distance_samples": 2, "distance_length": 40,
           "merge_tolerance": 0.2, "join_tolerance": 0.3, "recall_scope": "concept", "recall_end": "any_state", "recall_weights": "none", "dispute_tolerance": 0.7,
           "generation_smoothing": 2.0}


@pytest.fixture
def altered_defaults():
    """MemoryParams with every default changed (ALTERED), restored afterwards; yields the real defaults."""
    fields = MemoryParams.model_fields
    saved = {name: field.default for name, field in fields.items()}
    try:
        for name, field in fields.items():
            field.default = ALTERED[name]  # KeyError: a new field needs an altered value here
        MemoryParams.model_rebuild(force=True)
        yield saved
    finally:
        for name, field in fields.items():
            field.default = saved[name]
        MemoryParams.model_rebuild(force=True)


def baseline_params() -> dict[str, MemoryParams]:
    """The MemoryParams each HMM baseline learns with, as BASELINES builds it."""
    return {"no_consolidation": BASELINES["no_consolidation"](0).memory.params,
            "hmm_per_concept": BASELINES["hmm_per_concept"](0).params}


def test_paper_preset_takes_every_choice_the_paper_writes() -> None:
    paper = MemoryParams.paper()
    assert paper.model_dump() == PAPER
    assert (paper.n_states, paper.k_cutoff, paper.num_th) == (10, 0.5, 3)  # section IV-A
    assert PRESETS["default"]() == MemoryParams() and PRESETS["paper"]() == paper


def test_joint_angles_preset_is_the_defaults_with_one_variance_per_state() -> None:
    """Not pinned: it is the defaults for data in one unit, and moves when they do."""
    joint_angles = preset_params("joint_angles")
    assert joint_angles == PRESETS["joint_angles"]() == MemoryParams(covariance_type="spherical", join_tolerance=0.1)
    assert PRESETS["joint_angles"]().model_fields_set == {"covariance_type", "join_tolerance"}
    assert MemoryAgentParams(preset="joint_angles").memory == joint_angles


def test_references_pin_every_field_and_stay_when_every_default_changes(altered_defaults) -> None:
    assert all(ALTERED[name] != default for name, default in altered_defaults.items())
    assert MemoryParams().model_dump() == ALTERED  # every default really moved
    assert preset_params("paper").model_dump() == PAPER
    assert preset_params("joint_angles").model_dump() == {**ALTERED, "covariance_type": "spherical", "join_tolerance": 0.1}
    for name, params in baseline_params().items():
        assert params.model_fields_set == set(MemoryParams.model_fields), name
        assert params.model_dump() == REFERENCE, name
    with pytest.raises(TypeError, match=r"missing \['tol'\]"):
        MemoryParams.pinned(**{k: v for k, v in PAPER.items() if k != "tol"})


def test_preset_params_overrides_and_names_an_unknown_preset() -> None:
    assert preset_params("paper", recall_scope="concept").recall_scope == "concept"
    assert preset_params("paper", recall_scope="concept").merge_tolerance is None
    with pytest.raises(ValueError, match=r"unknown memory preset 'papr'; known: \['default', 'joint_angles', 'paper'\]"):
        preset_params("papr")


def test_memory_agent_params_preset_is_the_base_and_explicit_fields_override() -> None:
    assert MemoryAgentParams().memory == MemoryParams()
    assert MemoryAgentParams(preset="paper").memory == MemoryParams.paper()
    mixed = MemoryAgentParams.model_validate({"preset": "paper", "memory": {"recall_scope": "concept"}}).memory
    assert mixed == MemoryParams.paper().model_copy(update={"recall_scope": "concept"})
    explicit = MemoryAgentParams(preset="paper", memory=MemoryParams(merge_tolerance=0.05)).memory
    assert explicit.merge_tolerance == 0.05 and explicit.recall_scope == "ltm"
    with pytest.raises(ValidationError, match=r"preset: unknown memory preset 'best'"):
        MemoryAgentParams(preset="best")


def test_configs_run_their_presets_and_a_bad_preset_names_the_file_and_field() -> None:
    for name, expected in (("paper", MemoryParams.paper()), ("default", MemoryParams())):
        config = load_config(REPO / "config" / f"{name}.toml")
        index, spec = next((i, a) for i, a in enumerate(config.agents) if a.name == "memory")
        assert validate_agent_params(spec, f"{name}.toml", index).memory == expected
    spec = spec.model_copy(update={"params": {"preset": "nope"}})
    with pytest.raises(ConfigError, match=r"(?s)bad\.toml.*memory.*unknown memory preset 'nope'"):
        validate_agent_params(spec, "bad.toml", index)


@pytest.mark.slow
def test_cil_experiment_runs_a_preset_over_several_seeds(tmp_path: Path, capsys) -> None:
    from cil.experiment.synthetic import synthetic_dataset
    from cil.runtime.cli import main

    for seed in (0, 1):
        synthetic_dataset(per_action=2, seed=seed).save(tmp_path / f"demos-{seed}.npz")
    out = tmp_path / "out"
    argv = ["experiment", "--preset", "paper", "--seeds", "0", "1", "--folds", "2", "--workers", "1",
            "--dataset", str(tmp_path / "demos-{seed}.npz"), "--baselines", "no_consolidation", "--out", str(out)]
    assert main(argv) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["params"] == MemoryParams.paper().model_dump(mode="json")
    assert results["seeds"] == [0, 1]
    assert [(f["seed"], f["fold"]) for f in results["folds"]] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert len(results["baselines"]["no_consolidation"]["folds"]) == 4
    assert "no_consolidation: accuracy" in capsys.readouterr().out
    assert main(["experiment", "--preset", "best", "--out", str(out)]) == 2
    assert "--preset: unknown preset 'best'; use one of ['default', 'joint_angles', 'paper']" in capsys.readouterr().err
