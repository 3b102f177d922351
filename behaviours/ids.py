"""Opaque ids for demonstrations and motor commands: random, and unable to carry a label.

An id that encodes the dataset index, the action or the effect (``fold1-0003``,
``fold1-regen-angry``) lets any agent that reads it learn the answer without perceiving it;
nothing does today, but nothing should be able to. So ids are drawn from a seeded generator
(a run is reproducible) over twenty consonants: no digit, so an id holds no number, and no
vowel, so it can spell none of the actions, effects or concepts.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable

import numpy as np

ALPHABET = "bcdfghjklmnpqrstvwxz"
LENGTH = 10  # 20**10 ~ 1e13 ids: a run's few hundred never collide by chance (and are checked)


def opaque_ids(rng: np.random.Generator, n: int, prefix: str = "", taken: Iterable[str] = ()) -> list[str]:
    """``n`` distinct ids ``prefix + token``, none of them in ``taken``."""
    seen = set(taken)
    out: list[str] = []
    while len(out) < n:
        ident = prefix + "".join(ALPHABET[i] for i in rng.integers(len(ALPHABET), size=LENGTH))
        if ident not in seen:
            seen.add(ident)
            out.append(ident)
    return out


def episode_demo_id(episode: str, ordinal: int, prefix: str = "h-") -> str:
    """The opaque id of an episode's ``ordinal``-th demonstration (from 1), drawn from the episode's
    name alone: a robot taught by hand names what a person did this way, and whoever keeps the
    ground truth (the scripted person, a person's notes) names the n-th demonstration the same."""
    if ordinal < 1:
        raise ValueError(f"ordinal counts from 1, got {ordinal}")
    return opaque_ids(np.random.default_rng(zlib.crc32(episode.encode())), ordinal, prefix)[-1]
