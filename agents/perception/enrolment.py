"""A person's expressions, enrolled from the robot's camera: labelled frames -> Eigenfaces -> a file.

The paper's robot read a real person's faces with Eigenfaces trained on that person. Ours learns the
simulated third person from a gallery it renders (``expression.build_gallery``); a person of flesh
is enrolled instead: ``cil enrol`` asks for each expression in turn and keeps the camera frames in
which a face was found, and this module turns them into the face space perception reads with
(``PerceptionParams.faces``). The frames go through the same detector and crop as live frames
(``expression.face_crop``), so an enrolled face and a live one are normalised alike.

The file is an ``.npz``: the format version, the expressions it reads, the lesson they were
enrolled for, the frames kept per expression, the crop size and the classifier's learned arrays
(``EigenfaceClassifier.to_arrays``), not the frames: a person's pictures do not travel with the
file, and perception starts without retraining. Pure: numpy and the classifier, no Zenoh; the
detector (OpenCV) is imported only by ``enrol``, so a config check can read a file without it.
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cil.agents.perception.eigenfaces import EigenfaceClassifier
from cil.runtime.checks import Problem

#: what ``save_enrolment`` writes; a file of another version is refused (enrol the person again)
FORMAT_VERSION = 1
_CLASSIFIER = "classifier_"  # prefix of the classifier's arrays in the file


class EnrolmentError(ValueError):
    """An enrolment that cannot be trained or a file that cannot be read; the message says which and why."""


@dataclass(frozen=True)
class Enrolment:
    """A person's trained face space and what it covers."""

    classifier: EigenfaceClassifier
    #: the lesson's expressions it reads, in the order they were enrolled
    expressions: tuple[str, ...]
    #: the lesson they were enrolled for (its file, or where the bus's lesson came from)
    lesson: str
    #: frames with a face kept per expression
    frames: dict[str, int]
    #: side of the square crops the classifier was trained on (``CropParams.size``)
    crop_size: int


def enrol(frames: Mapping[str, Sequence[np.ndarray]], lesson: str, *, min_frames: int, n_components: int = 50,
          rule: str = "nearest_neighbour", crop_size: int = 48) -> Enrolment:
    """Train on labelled BGR frames (expression -> frames), each cut out as perception cuts live
    frames; a frame without a face is left out, and an expression left with fewer than
    ``min_frames`` is refused (``EnrolmentError``)."""
    from cil.agents.perception.detector import DEFAULT_DETECTOR, CropParams
    from cil.agents.perception.expression import face_crop

    crop = CropParams(size=crop_size)
    crops = {expression: [c for c in (face_crop(f, DEFAULT_DETECTOR, crop) for f in shown) if c is not None]
             for expression, shown in frames.items()}
    return train_enrolment(crops, lesson, min_frames=min_frames, n_components=n_components, rule=rule)


def train_enrolment(crops: Mapping[str, Sequence[np.ndarray]], lesson: str, *, min_frames: int,
                    n_components: int = 50, rule: str = "nearest_neighbour") -> Enrolment:
    """Train the face space on face crops per expression (``expression.face_crop``'s)."""
    if min_frames < 1:
        raise EnrolmentError(f"min_frames must be at least 1, got {min_frames}")
    if len(crops) < 2:
        raise EnrolmentError(f"an enrolment needs at least 2 expressions to tell apart, got {list(crops)}")
    few = {expression: len(shown) for expression, shown in crops.items() if len(shown) < min_frames}
    if few:
        raise EnrolmentError("; ".join(f"expression {e!r}: a face was found in {n} frames, {min_frames} are needed"
                                     for e, n in few.items())
                             + ": show it longer, or nearer and facing the camera")
    sizes = {np.shape(c) for shown in crops.values() for c in shown}
    if len(sizes) != 1 or len(next(iter(sizes))) != 2 or next(iter(sizes))[0] != next(iter(sizes))[1]:
        raise EnrolmentError(f"face crops must all be square and of one size, got sizes {sorted(sizes)}")
    total = sum(len(shown) for shown in crops.values())
    if not 1 <= n_components < total:
        raise EnrolmentError(f"n_components {n_components} must be in [1, {total - 1}] for {total} frames: "
                             "keep more frames per expression, or ask for fewer components")
    labels = [expression for expression, shown in crops.items() for _ in shown]
    classifier = EigenfaceClassifier(rule)
    try:
        classifier.train([c for shown in crops.values() for c in shown], labels, n_components)
    except ValueError as exc:  # the frames repeat one another: their space is smaller than asked
        raise EnrolmentError(f"{exc} ({total} frames): keep more varied frames (the person moving a little), or "
                             "ask for fewer components") from None
    return Enrolment(classifier, tuple(crops), lesson, {e: len(s) for e, s in crops.items()},
                     int(next(iter(sizes))[0]))


def save_enrolment(path: Path, enrolment: Enrolment) -> None:
    """Write ``enrolment`` to ``path`` (an ``.npz``; its folder is made)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {_CLASSIFIER + name: value for name, value in enrolment.classifier.to_arrays().items()}
    with path.open("wb") as file:  # a file object: savez would add .npz to a path named otherwise
        np.savez_compressed(file, format_version=np.array(FORMAT_VERSION), expressions=np.array(enrolment.expressions),
                            lesson=np.array(enrolment.lesson),
                            frames=np.array([enrolment.frames[e] for e in enrolment.expressions]),
                            crop_size=np.array(enrolment.crop_size), **arrays)


def load_enrolment(path: Path) -> Enrolment:
    """The enrolment ``save_enrolment`` wrote at ``path``; ``EnrolmentError`` naming the file and what
    is wrong with it."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except FileNotFoundError:
        raise EnrolmentError(f"{path}: no such file") from None
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise EnrolmentError(f"{path}: not an enrolment file (.npz): {exc}") from None
    version = arrays.get("format_version")
    if version is None or version.shape != () or int(version) != FORMAT_VERSION:
        raise EnrolmentError(f"{path}: format version {None if version is None else version.tolist()}, this cil reads "
                             f"{FORMAT_VERSION}")
    missing = [name for name in ("expressions", "lesson", "frames", "crop_size") if name not in arrays]
    if missing:
        raise EnrolmentError(f"{path}: lacks {missing}")
    try:
        classifier = EigenfaceClassifier.from_arrays(
            {name.removeprefix(_CLASSIFIER): value for name, value in arrays.items() if name.startswith(_CLASSIFIER)})
    except ValueError as exc:
        raise EnrolmentError(f"{path}: its classifier: {exc}") from None
    expressions = tuple(str(e) for e in arrays["expressions"])
    crop_size = int(arrays["crop_size"])
    if sorted(expressions) != sorted(classifier.labels_) or len(arrays["frames"]) != len(expressions) \
            or classifier.mean_.size != crop_size * crop_size:
        raise EnrolmentError(f"{path}: expressions {list(expressions)}, frames {arrays['frames'].tolist()} and crop "
                             f"size {crop_size} disagree with its classifier ({list(classifier.labels_)}, "
                             f"{classifier.mean_.size} pixels)")
    return Enrolment(classifier, expressions, str(arrays["lesson"]),
                     {e: int(n) for e, n in zip(expressions, arrays["frames"])}, crop_size)


def enrolment_problems(path: Path, needed: Sequence[str], field: str = "faces") -> list[Problem]:
    """Why the file at ``path`` cannot read the expressions ``needed`` (a lesson's), as a config
    check reports it: unreadable, or lacking some."""
    fix = ("enrol the person again for this lesson (cil enrol --connect ENDPOINT --out FILE, docs/ros2.md), or "
           f"leave {field} out to read the rendered faces")
    try:
        enrolment = load_enrolment(path)
    except EnrolmentError as exc:
        return [Problem(field, str(exc), fix)]
    lacking = [e for e in needed if e not in enrolment.expressions]
    if lacking:
        return [Problem(field, f"{path}: enrolled {list(enrolment.expressions)} (lesson {enrolment.lesson}), and "
                        f"the lesson's faces {list(needed)} need {lacking} too", fix)]
    return []
