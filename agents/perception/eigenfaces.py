"""Eigenfaces (Turk & Pentland 1991) for facial expressions: PCA face space + nearest neighbour.

The paper reads the third agent's expression with "the simple algorithm of Eigenfaces". Crops
are flattened, mean-subtracted and projected onto the top principal components of a labelled
gallery; a new crop takes the label of its nearest gallery face ("nearest_neighbour") or of
the nearest class mean ("class_mean") in that space. Pure numpy; deterministic because the
eigendecomposition of the same gallery is the same.

The components come from Turk & Pentland's own shortcut: with N gallery faces of D pixels and
N << D, the eigenvectors v of the N x N matrix A A^T give the eigenfaces A^T v. On this 2-core
machine under load that took 0.2 s for 750 faces of 48x48 where an SVD of A took 16 s,
most of it OpenBLAS threads fighting for cores, so training runs on one BLAS thread.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from threadpoolctl import threadpool_limits

from cil.signals.confidence import margin_confidence

RULES = frozenset({"nearest_neighbour", "class_mean"})


class EigenfaceClassifier:
    """Face-space classifier. `train` learns the space; `predict` labels one crop.

    Learned state ends in ``_``: ``mean_`` (D,), ``components_`` (K, D), ``labels_``
    (class names), and the gallery's (or class means') coordinates ``points_`` (M, K) with
    their class indices ``point_labels_`` (M,).
    """

    def __init__(self, rule: str = "nearest_neighbour") -> None:
        if rule not in RULES:
            raise ValueError(f"Unknown rule {rule!r}; known: {sorted(RULES)}")
        self.rule = rule

    def train(self, crops: Sequence[np.ndarray], labels: Sequence[str], n_components: int) -> "EigenfaceClassifier":
        """Learn the face space from equally sized crops and their labels; returns self."""
        if len(crops) != len(labels):
            raise ValueError(f"train: {len(crops)} crops but {len(labels)} labels")
        names = sorted(set(labels))
        if len(names) < 2:
            raise ValueError(f"train: needs at least 2 classes, got {names}")
        data = np.stack([np.asarray(c, dtype=np.float64).ravel() for c in crops])
        if not 1 <= n_components < len(data):
            raise ValueError(f"n_components must be in [1, {len(data) - 1}], got {n_components}")
        self.mean_ = data.mean(axis=0)
        with threadpool_limits(limits=1, user_api="blas"):
            self.components_ = _eigenfaces(data - self.mean_, n_components)
        self.labels_ = tuple(names)
        index = np.array([names.index(label) for label in labels])
        coords = self.project(data)
        if self.rule == "class_mean":
            self.points_ = np.stack([coords[index == k].mean(axis=0) for k in range(len(names))])
            self.point_labels_ = np.arange(len(names))
        else:
            self.points_ = coords
            self.point_labels_ = index
        return self

    def project(self, crops: np.ndarray) -> np.ndarray:
        """Face-space coordinates (N, K) of flattened crops (N, D) or one crop (any 2-D shape)."""
        flat = np.asarray(crops, dtype=np.float64).reshape(-1, self.mean_.size)
        return (flat - self.mean_) @ self.components_.T

    def predict(self, crop: np.ndarray) -> tuple[str, float]:
        """(label, confidence): the nearest class and how clearly it beats the runner-up.

        Confidence is `margin_confidence` of the distances to the winning class and to the
        nearest other class.
        """
        if not hasattr(self, "components_"):
            raise RuntimeError("EigenfaceClassifier: call train() before predict()")
        dist = np.linalg.norm(self.points_ - self.project(crop), axis=1)
        per_class = np.full(len(self.labels_), np.inf)
        np.minimum.at(per_class, self.point_labels_, dist)
        order = np.argsort(per_class)
        return self.labels_[order[0]], margin_confidence(per_class[order[0]], per_class[order[1]])


    def to_arrays(self) -> dict[str, np.ndarray]:
        """The learned state as named arrays (what ``numpy.savez`` writes): a trained classifier
        kept in a file is read back by ``from_arrays`` without its gallery."""
        if not hasattr(self, "components_"):
            raise RuntimeError("EigenfaceClassifier: call train() before to_arrays()")
        return {"rule": np.array(self.rule), "labels": np.array(self.labels_), "mean": self.mean_,
                "components": self.components_, "points": self.points_, "point_labels": self.point_labels_}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> EigenfaceClassifier:
        """The classifier ``to_arrays`` wrote; ``ValueError`` naming the array that is missing or
        inconsistent."""
        missing = [name for name in _ARRAYS if name not in arrays]
        if missing:
            raise ValueError(f"missing arrays {missing}")
        out = cls(str(arrays["rule"]))
        out.labels_ = tuple(str(label) for label in arrays["labels"])
        out.mean_ = np.asarray(arrays["mean"], dtype=np.float64)
        out.components_ = np.asarray(arrays["components"], dtype=np.float64)
        out.points_ = np.asarray(arrays["points"], dtype=np.float64)
        out.point_labels_ = np.asarray(arrays["point_labels"], dtype=np.int64)
        k, d = out.components_.shape if out.components_.ndim == 2 else (0, 0)
        if (out.mean_.shape != (d,) or out.points_.ndim != 2 or out.points_.shape[1] != k
                or out.point_labels_.shape != (len(out.points_),) or len(out.labels_) < 2
                or not ((out.point_labels_ >= 0) & (out.point_labels_ < len(out.labels_))).all()):
            raise ValueError(f"inconsistent shapes: mean {out.mean_.shape}, components {out.components_.shape}, "
                             f"points {out.points_.shape}, point_labels {out.point_labels_.shape} for "
                             f"{len(out.labels_)} labels")
        return out


_ARRAYS = ("rule", "labels", "mean", "components", "points", "point_labels")


def _eigenfaces(centred: np.ndarray, n_components: int) -> np.ndarray:
    """Top principal axes (K, D), by decreasing variance, of mean-free rows (N, D)."""
    gram = centred @ centred.T
    eigenvalues, eigenvectors = np.linalg.eigh(gram)  # ascending
    top = np.argsort(eigenvalues)[::-1][:n_components]
    if eigenvalues[top[-1]] <= 1e-12 * max(eigenvalues[top[0]], 1e-300):
        raise ValueError(f"the gallery spans fewer than {n_components} dimensions")
    axes = centred.T @ eigenvectors[:, top]  # (D, K), column k has norm sqrt(eigenvalue k)
    return (axes / np.sqrt(eigenvalues[top])).T
