"""The demonstration dataset file: what `cil record-demos` writes and `cil experiment` reads.

Format (a NumPy ``.npz``, readable without this package, no pickled objects):

=========  =====================  ==================================================
key        dtype / shape          meaning
=========  =====================  ==================================================
frames     float64 (sum T_i, D)   all demonstrations' joint angles, concatenated, rad
lengths    int64 (N,)             T_i, frames of demonstration i (sum = len(frames))
action     str (N,)               true action of each demonstration (evaluation only)
concept    str (N,)               concept of that action (Table I)
effect     str (N,)               the third agent's effect label for it
rate_hz    float64 ()             sampling rate of the frames
seed       int64 ()               seed the dataset was recorded with
joints     str (D,)               joint names, column order of ``frames``
version    int64 ()               format version (currently 1)
=========  =====================  ==================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cil.behaviours.lesson import Lesson

FORMAT_VERSION = 1
REQUIRED_KEYS = ("frames", "lengths", "action", "concept", "effect", "rate_hz", "seed")
DEFAULT_JOINTS = ("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll")


@dataclass(frozen=True)
class DemoDataset:
    """N demonstrations, each a (T_i, D) array of joint angles with its labels."""

    sequences: tuple[np.ndarray, ...]
    action: tuple[str, ...]
    concept: tuple[str, ...]
    effect: tuple[str, ...]
    rate_hz: float
    seed: int
    joints: tuple[str, ...] = DEFAULT_JOINTS

    def __post_init__(self) -> None:
        n = len(self.sequences)
        for name in ("action", "concept", "effect"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"dataset: {name} has {len(getattr(self, name))} entries, expected {n}")
        for i, seq in enumerate(self.sequences):
            if seq.ndim != 2 or seq.shape[1] != len(self.joints) or seq.shape[0] < 1:
                raise ValueError(
                    f"dataset: demonstration {i} has shape {seq.shape}, expected (T>=1, {len(self.joints)})"
                )

    @classmethod
    def labelled(cls, sequences: tuple[np.ndarray, ...], actions: tuple[str, ...], table: Lesson,
                 rate_hz: float, seed: int, joints: tuple[str, ...] = DEFAULT_JOINTS) -> "DemoDataset":
        """A dataset whose concept and effect labels come from the concept table (Table I)."""
        return cls(sequences=tuple(sequences), action=tuple(actions),
                   concept=tuple(table.concept_of(a) for a in actions),
                   effect=tuple(table.effect_of(a) for a in actions), rate_hz=rate_hz, seed=seed, joints=joints)

    def __len__(self) -> int:
        return len(self.sequences)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        frames = np.concatenate(self.sequences, axis=0) if self.sequences else np.zeros((0, len(self.joints)))
        with path.open("wb") as fh:  # np.savez appends .npz to str paths; a file object keeps the name
            np.savez_compressed(
                fh,
                frames=frames.astype(np.float64),
                lengths=np.array([len(s) for s in self.sequences], dtype=np.int64),
                action=np.array(self.action, dtype=str),
                concept=np.array(self.concept, dtype=str),
                effect=np.array(self.effect, dtype=str),
                rate_hz=np.float64(self.rate_hz),
                seed=np.int64(self.seed),
                joints=np.array(self.joints, dtype=str),
                version=np.int64(FORMAT_VERSION),
            )
        return path

    @classmethod
    def load(cls, path: str | Path) -> "DemoDataset":
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                missing = [k for k in REQUIRED_KEYS if k not in data.files]
                if missing:
                    raise ValueError(f"{path}: not a demonstration dataset, missing keys {missing}")
                version = int(data["version"]) if "version" in data.files else FORMAT_VERSION
                if version != FORMAT_VERSION:
                    raise ValueError(f"{path}: dataset format version {version}, this build reads {FORMAT_VERSION}")
                frames = np.asarray(data["frames"], dtype=np.float64)
                lengths = np.asarray(data["lengths"], dtype=np.int64)
                joints = tuple(str(j) for j in data["joints"]) if "joints" in data.files else DEFAULT_JOINTS
                fields = {k: tuple(str(v) for v in data[k]) for k in ("action", "concept", "effect")}
                rate_hz, seed = float(data["rate_hz"]), int(data["seed"])
        except (OSError, EOFError) as exc:
            raise ValueError(f"{path}: cannot read dataset: {exc}") from exc
        except Exception as exc:  # zipfile.BadZipFile and friends from a damaged file
            if isinstance(exc, ValueError):
                raise
            raise ValueError(f"{path}: damaged dataset file: {exc}") from exc
        if frames.ndim != 2 or lengths.ndim != 1 or int(lengths.sum()) != len(frames) or (lengths < 1).any():
            raise ValueError(
                f"{path}: lengths (sum {int(lengths.sum())}) do not split frames of shape {frames.shape}"
            )
        if not np.isfinite(frames).all():
            raise ValueError(f"{path}: frames contain NaN or inf")
        sequences = tuple(np.split(frames, np.cumsum(lengths)[:-1]))
        return cls(sequences=sequences, rate_hz=rate_hz, seed=seed, joints=joints, **fields)
