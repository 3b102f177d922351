"""The saved-memory file: one .npz archive, no pickled objects, versioned.

=====================  ================  ==================================================
entry                  dtype / shape     meaning
=====================  ================  ==================================================
manifest               str ()            JSON: format, version, params, seed, next_id,
                                         n_dims, concepts, and per WM/LTM element its id,
                                         effect, n_seen and number of members
e{id}.startprob        float64 (S,)      start probabilities of element ``id``
e{id}.transmat         float64 (S, S)    transition matrix
e{id}.means            float64 (S, D)    state means
e{id}.covars           float64 (S, D, D) state covariances (always full matrices)
e{id}.ll_min           float64 ()        minimum member log-likelihood (ll_min)
e{id}.m{k}             float64 (T_k, D)  k-th member sequence, oldest first
e{id}.frames           int64 ()          only for an element with a member summary (its
e{id}.frame_mean       float64 (D,)      members are pseudo-members, ``MemberSummary``): its
e{id}.frame_var        float64 (D,)      members' frame count, mean and variance, and the
e{id}.spread           float64 (D,)      spread of their mean frames (absent: one member)
=====================  ================  ==================================================

The manifest says which elements have a summary (``"summary": true``); a file written before
summaries existed has none, and reads as it did.

Arrays are stored exactly, so a loaded memory recognises bit-identically. Reading checks
the zip's CRCs (numpy), then every shape and probability constraint, and reports damage as
ValueError naming the file and the entry.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from cil.agents.memory._input import as_sequence
from cil.agents.memory._model import GaussianHmm
from cil.agents.memory._state import Element, MemberSummary, MemoryState
from cil.agents.memory.params import MemoryParams

FORMAT = "concept-memory"
VERSION = 1
_MODEL_ARRAYS = ("startprob", "transmat", "means", "covars")
#: Fields a file written before they existed leaves out, with the value its memory learned with:
#: read with today's defaults instead, an old memory's min_covar would change its meaning.
WRITTEN_BEFORE = {"frames_per_state": None, "covar_floor": "input_units", "join_tolerance": None,
                 "recall_weights": "none"}


def _element_meta(e: Element) -> dict:
    return {"id": e.id, "effect": e.effect, "n_seen": e.n_seen, "n_members": len(e.members),
            "summary": e.summary is not None}


def write(path: Path, state: MemoryState) -> Path:
    """Write ``state`` to ``path`` atomically (a temporary file renamed into place)."""
    manifest = {
        "format": FORMAT,
        "version": VERSION,
        "params": state.params.model_dump(mode="json"),
        "seed": state.seed,
        "next_id": state.next_id,
        "n_dims": state.n_dims,
        "concepts": list(state.concepts),
        "wm": [_element_meta(e) for e in state.wm],
        "ltm": [_element_meta(e) for e in state.ltm],
    }
    arrays: dict[str, np.ndarray] = {"manifest": np.array(json.dumps(manifest))}
    for e in state.wm + state.ltm:
        for name in _MODEL_ARRAYS:
            arrays[f"e{e.id}.{name}"] = getattr(e.model, name)
        arrays[f"e{e.id}.ll_min"] = np.float64(e.ll_min)
        for k, member in enumerate(e.members):
            arrays[f"e{e.id}.m{k}"] = member
        if e.summary is not None:
            arrays[f"e{e.id}.frames"] = np.int64(e.summary.frames)
            arrays[f"e{e.id}.frame_mean"] = e.summary.frame_mean
            arrays[f"e{e.id}.frame_var"] = e.summary.frame_var
            if e.summary.spread is not None:
                arrays[f"e{e.id}.spread"] = e.summary.spread
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("wb") as fh:  # a file object keeps numpy from appending ".npz" to the name
        # stored, not deflated: member sequences are noisy floats that zlib shrinks by ~5 % for 4x
        # the time, and the memory agent writes a snapshot after every demonstration
        np.savez(fh, **arrays)
    os.replace(tmp, path)
    return path


def read(path: Path) -> MemoryState:
    """Read and fully validate a file written by :func:`write`."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (OSError, EOFError, zipfile.BadZipFile, ValueError) as exc:
        raise ValueError(f"{path}: not a readable memory file: {exc}") from exc
    try:
        return _decode(arrays)
    except (KeyError, TypeError, ValueError, ValidationError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: damaged memory file: {exc}") from exc


def _decode(arrays: dict[str, np.ndarray]) -> MemoryState:
    manifest = json.loads(str(arrays["manifest"][()]))
    if manifest.get("format") != FORMAT:
        raise ValueError(f"format must be {FORMAT!r}, got {manifest.get('format')!r}")
    if manifest.get("version") != VERSION:
        raise ValueError(f"version {manifest.get('version')!r} is not supported, this build reads {VERSION}")
    params = MemoryParams.model_validate({**WRITTEN_BEFORE, **manifest["params"]})
    n_dims = manifest["n_dims"]
    concepts = tuple(str(c) for c in manifest["concepts"])
    wm = tuple(_decode_element(arrays, meta, n_dims, concepts) for meta in manifest["wm"])
    ltm = tuple(_decode_element(arrays, meta, n_dims, concepts) for meta in manifest["ltm"])
    ids = [e.id for e in wm + ltm]
    next_id = int(manifest["next_id"])
    if len(set(ids)) != len(ids) or any(i >= next_id for i in ids):
        raise ValueError(f"element ids must be unique and below next_id={next_id}, got {ids}")
    if (n_dims is None) != (not concepts) or (concepts and not (wm or ltm)):
        raise ValueError("n_dims, concepts and elements must be all empty or all present")
    return MemoryState(
        params=params,
        seed=int(manifest["seed"]),
        concepts=concepts,
        wm=wm,
        ltm=ltm,
        next_id=next_id,
        n_dims=None if n_dims is None else int(n_dims),
    )


def _decode_element(arrays: dict[str, np.ndarray], meta: dict, n_dims: int, concepts: tuple[str, ...]) -> Element:
    key = f"e{int(meta['id'])}"
    if meta["effect"] not in concepts:
        raise ValueError(f"{key}: effect {meta['effect']!r} is not one of the concepts {list(concepts)}")
    model = GaussianHmm(**{name: arrays[f"{key}.{name}"] for name in _MODEL_ARRAYS})
    if model.n_dims != n_dims:
        raise ValueError(f"{key}: means must have n_dims={n_dims} columns, got {model.n_dims}")
    members = tuple(as_sequence(arrays[f"{key}.m{k}"], n_dims, f"{key}.m{k}") for k in range(int(meta["n_members"])))
    if not members:
        raise ValueError(f"{key}: an element needs at least one member sequence")
    ll_min = float(arrays[f"{key}.ll_min"])
    if not np.isfinite(ll_min):
        raise ValueError(f"{key}.ll_min must be finite, got {ll_min}")
    return Element(
        id=int(meta["id"]), effect=str(meta["effect"]), model=model, members=members, ll_min=ll_min,
        n_seen=int(meta["n_seen"]), summary=_decode_summary(arrays, key, n_dims) if meta.get("summary") else None,
    )


def _decode_summary(arrays: dict[str, np.ndarray], key: str, n_dims: int) -> MemberSummary:
    try:
        return MemberSummary.checked(arrays[f"{key}.frames"][()], arrays[f"{key}.frame_mean"],
                                     arrays[f"{key}.frame_var"], arrays.get(f"{key}.spread"), n_dims)
    except ValueError as exc:
        raise ValueError(f"{key}.{exc}") from exc
