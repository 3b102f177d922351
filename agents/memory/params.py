"""Every knob of the concept-memory algorithm, validated once, with the paper's defaults.

Section IV-A of the paper fixes three numbers (10 states, K_cutoff 0.5, Num_th 3) and the
minimum-elements rule; everything else it leaves open is a field here, with its default and
the reason for it in ``docs/memory.md``. The model is frozen so a memory, its copies and a
saved file always agree on what produced them.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

class MemoryParams(BaseModel):
    """Hyperparameters of :class:`agents.memory.ConceptMemory` (see docs/memory.md for why)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # --- fixed by the paper (section IV-A) ---
    n_states: int = Field(10, ge=1, description="HMM states; fewer when a sequence is shorter")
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
    covariance_type: Literal["diag", "full"] = "diag"
    min_covar: float = Field(0.03, gt=0, description="variance floor per state and dimension, input units squared")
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
    recall_scope: Literal["concept", "ltm"] = "concept"
    generation_smoothing: float = Field(
        0.5, ge=0, description="Gaussian smoothing of a generated motion, in mean state durations"
    )
