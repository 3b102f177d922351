"""Every knob of the concept-memory algorithm, validated once, with the paper's defaults.

Section IV-A of the paper fixes three numbers (10 states, K_cutoff 0.5, Num_th 3) and the
minimum-elements rule; everything else it leaves open is a field here, with its default and
the reason for it in ``docs/memory.md``. The model is frozen so a memory, its copies and a
saved file always agree on what produced them.

Three named presets (``PRESETS``, :func:`preset_params`): ``"default"`` is this class's defaults,
chosen on the tuning seeds of ``experiment.seeds.TUNING_SEEDS`` (100-104), never on the seeds
the results are reported on; ``"joint_angles"`` (:meth:`MemoryParams.joint_angles`) is the
defaults for dimensions that share one unit, such as a robot's joint angles; ``"paper"``
(:meth:`MemoryParams.paper`) takes every choice the paper writes down literally and pins every
other field (:meth:`MemoryParams.pinned`), so it does not move when a default does.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

class MemoryParams(BaseModel):
    """Hyperparameters of :class:`agents.memory.ConceptMemory` (see docs/memory.md for why)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # --- fixed by the paper (section IV-A) ---
    n_states: int = Field(
        10, ge=1, description="HMM states when frames_per_state is None; fewer when a sequence is shorter"
    )
    k_cutoff: float = Field(0.5, description="K_cutoff of eq. 10: D_cutoff = mu_D - K_cutoff * sigma_D")
    num_th: int = Field(3, ge=1, description="a concept consolidates when its exemplars exceed this")
    min_exemplars_with_prototype: int = Field(
        1, ge=1, description="a cluster holding a prototype needs this many exemplars to form"
    )
    min_exemplars_alone: int = Field(
        3, ge=1, description="a cluster without a prototype needs this many exemplars to form"
    )

    # --- left open by the paper ---
    topology: Literal["left_to_right", "ergodic"] = "left_to_right"
    covariance_type: Literal["diag", "spherical", "full"] = Field(
        "diag",
        description="each state's covariance: one variance per dimension (diag), one variance for all dimensions, "
        "their mean (spherical: for dimensions in one unit, such as joint angles), or a full matrix",
    )
    frames_per_state: float | None = Field(
        5.0, gt=0, description="one HMM state per this many frames of the members' mean length; None: n_states"
    )
    covar_floor: Literal["input_units", "seen_variance"] = Field(
        "seen_variance",
        description="min_covar in input units squared, or as a share of each dimension's variance over "
        "every sequence the memory holds",
    )
    min_covar: float = Field(0.1, gt=0, description="variance floor per state and dimension (see covar_floor)")
    n_iter: int = Field(5, ge=0, description="Baum-Welch iterations per (re)training")
    tol: float = Field(1e-2, ge=0, description="Baum-Welch stops early when the log-likelihood gains less")
    ll_min_mode: Literal["per_frame", "raw"] = "per_frame"
    max_members: int = Field(20, ge=1, description="member sequences a prototype keeps (newest win)")
    distance_samples: int = Field(3, ge=1, description="sequences sampled from lambda_1 for eq. 8")
    distance_length: int | None = Field(
        None, ge=1, description="length of each sampled sequence; None: mean member length of lambda_1"
    )
    merge_tolerance: float | None = Field(
        0.03,
        ge=0,
        description="merge two prototypes of a concept when one HMM of both loses at most this much ll_min, "
        "in nats per frame and dimension; None: never (the paper's algorithm as written)",
    )
    join_tolerance: float | None = Field(
        0.15,
        ge=0,
        description="a cluster joins exemplars to a prototype only when the retrained prototype's ll_min is at "
        "most this far below its prototypes' (nats per frame and dimension); else the exemplars form a prototype "
        "of their own if they qualify alone, or wait in WM. None: always (the paper's algorithm as written)",
    )
    recall_scope: Literal["concept", "undisputed", "own_or_undisputed", "ltm"] = Field(
        "own_or_undisputed",
        description="recall over LTM and WM (concept), over LTM and the exemplars no other concept's "
        "prototype explains (undisputed), over LTM and the exemplars no other concept's prototype explains "
        "or one of their own concept's does too (own_or_undisputed), or over LTM only (ltm)",
    )
    recall_end: Literal["last_state", "any_state"] = Field(
        "last_state",
        description="recall scores a left-to-right model by the paths that reach its last state (last_state: the "
        "motion went all through it), or by the paths ending in any state (any_state: hmmlearn's score)",
    )
    recall_weights: Literal["repeat_spread", "none"] = Field(
        "repeat_spread",
        description="recall multiplies each dimension's variances by the share of that dimension's seen variance "
        "by which the repeats of one motion differ (the spread of the prototypes' members' mean frames), "
        "normalised to a geometric mean of 1: a dimension the teacher sets differently each time weighs less "
        "(repeat_spread); none: every model as trained",
    )
    dispute_tolerance: float = Field(
        0.25,
        ge=0,
        description="with recall_scope undisputed or own_or_undisputed: a prototype explains an exemplar it scores "
        "at most this far below its ll_min (mean over the exemplar's members, nats per frame and dimension)",
    )
    generation_smoothing: float = Field(
        0.5, ge=0, description="Gaussian smoothing of a generated motion, in mean state durations"
    )

    @classmethod
    def pinned(cls, **fields: Any) -> MemoryParams:
        """Parameters that name every field: a reference that no change of a default can move.

        The paper preset and the baselines are what a retuned default is measured against, so
        they must not inherit the defaults; a field added here later must be given a value by
        each reference too, so this raises TypeError on any field left out.
        """
        missing = sorted(set(cls.model_fields) - set(fields))
        if missing:
            raise TypeError(f"pinned MemoryParams must name every field; missing {missing}")
        return cls(**fields)

    @classmethod
    def joint_angles(cls) -> MemoryParams:
        """The defaults for dimensions in one unit (docs/memory.md, "Joint angles in one unit").

        A spherical state compares the dimensions in their common unit, as DTW on the angles
        does, where a diagonal one divides each by its own spread and lets a joint that barely
        moves weigh as much as the shoulder; it is free of that unit (radians or millidegrees)
        but not of a unit one dimension alone has. With that metric a prototype can be stricter
        about what joins it (``join_tolerance`` 0.1, which on the one-dimensional UCR sets would
        keep ArrowHead's models over its limit). Chosen on the tuning seeds, as the defaults.
        """
        return cls(covariance_type="spherical", join_tolerance=0.1)

    @classmethod
    def paper(cls) -> MemoryParams:
        """Every choice as the paper writes it (docs/memory.md, "The paper preset"), all pinned.

        Literal readings: 10 states, K_cutoff 0.5, Num_th 3 and the minimum-elements rule
        (IV-A); recall uses LTM prototypes only (III-B), prototypes are never merged beyond
        what clustering does (merge_tolerance None), ll_min is the minimum *log likelihood* of
        the members (raw, not per frame), eq. 8 draws one sequence x^1 from lambda_1, and a
        prototype is trained on all its cluster's elements (no member cap below the
        experiment's size). What the paper does not say (topology, covariance, variance
        floor, Baum-Welch iterations, generation) is pinned to the values Table III was
        reproduced with, so retuning the defaults leaves this preset where it was.
        """
        return cls.pinned(
            n_states=10,
            frames_per_state=None,
            k_cutoff=0.5,
            num_th=3,
            min_exemplars_with_prototype=1,
            min_exemplars_alone=3,
            topology="left_to_right",
            covariance_type="diag",
            covar_floor="input_units",
            min_covar=0.03,
            n_iter=5,
            tol=1e-2,
            ll_min_mode="raw",
            max_members=PAPER_MAX_MEMBERS,
            distance_samples=1,
            distance_length=None,
            merge_tolerance=None,
            join_tolerance=None,
            recall_scope="ltm",
            recall_end="any_state",
            recall_weights="none",
            dispute_tolerance=0.25,  # unused: recall is over LTM only
            generation_smoothing=0.5,
        )


#: No cap in effect: more than any concept of the paper's 135-demonstration experiment holds.
PAPER_MAX_MEMBERS = 1000
#: The named presets: a name picks the base parameters, explicit fields override them.
PRESETS = {"default": MemoryParams, "joint_angles": MemoryParams.joint_angles, "paper": MemoryParams.paper}


def preset_params(name: str, **overrides: Any) -> MemoryParams:
    """The preset ``name`` with ``overrides`` (MemoryParams fields) applied; ValueError on an unknown name."""
    try:
        base = PRESETS[name]()
    except KeyError:
        raise ValueError(f"unknown memory preset {name!r}; known: {sorted(PRESETS)}") from None
    return MemoryParams.model_validate({**base.model_dump(), **overrides})
