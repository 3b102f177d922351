"""Validation of what callers hand the memory: one place, errors that name the field.

Everything is checked before any state changes, so a rejected call leaves the memory as it
was. The magnitude bound exists because squared deviations of larger values leave float64's
range inside the Gaussian densities; it is far above any joint angle or pixel value.
"""

from __future__ import annotations

import numpy as np

#: Largest |value| accepted in a sequence; squares of deviations must stay finite in float64.
MAX_ABS_VALUE = 1e100


def as_sequence(x: object, n_dims: int | None, name: str = "x") -> np.ndarray:
    """Return x as a read-only float64 (T, D) array, or raise ValueError saying what is wrong.

    An array this function returned (read-only float64, owning its data) is checked again but
    not copied again: a demonstration is decoded once however many calls it goes through.
    """
    if isinstance(x, np.ndarray) and x.dtype == np.float64 and not x.flags.writeable and x.flags.owndata:
        arr = x
    else:
        try:
            arr = np.array(x, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be a numeric (T, D) array: {exc}") from exc
    if arr.ndim != 2:
        raise ValueError(f"{name} must be 2-D with shape (T, D), got {arr.ndim}-D shape {arr.shape}")
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"{name} must have T >= 1 frames and D >= 1 dimensions, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got NaN or inf")
    if np.abs(arr).max() > MAX_ABS_VALUE:
        raise ValueError(f"{name} values must satisfy |x| <= {MAX_ABS_VALUE:g}, got {np.abs(arr).max():g}")
    if n_dims is not None and arr.shape[1] != n_dims:
        raise ValueError(f"{name} must have D={n_dims} columns like this memory's models, got {arr.shape[1]}")
    arr.flags.writeable = False
    return arr


def as_effect(effect: object) -> str:
    """Effects are non-empty strings (the third agent's response label)."""
    if not isinstance(effect, str) or not effect:
        raise ValueError(f"effect must be a non-empty str, got {effect!r}")
    return effect
