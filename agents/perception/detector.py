"""Find the third agent's face in a camera frame, and cut it out for Eigenfaces.

The paper crops the face before Eigenfaces. OpenCV's Haar cascade (the classic cropper) found
the face with an IoU >= 0.5 in only 41 % of our rendered 160x120 frames and 40 % at 320x240
(docs/perception.md): tilted, small or unevenly lit cartoon faces are outside what it was
trained on. This detector instead uses what the scene does guarantee: the face
is the one large skin-coloured region, on a grey, unsaturated background. It classifies pixels
by hue and saturation (both independent of the brightness gain the lighting applies), cleans
the mask with morphology and takes the largest plausible blob. Its bounding box is the face box;
an ellipse fitted to the blob gives the face's roll and proportions, which `crop_face` undoes
so that eyes, brows and mouth land on the same crop pixels whatever the pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

Box = tuple[int, int, int, int]


@dataclass(frozen=True)
class SkinDetectorParams:
    """Thresholds of the skin detector; OpenCV HSV units (hue 0..180, saturation/value 0..255)."""

    blur_px: int = 5  # odd; averages the sensor noise before pixels are classified
    hue_max: int = 25  # skin hues run from red (0) towards orange (about 12)
    min_saturation: int = 38
    min_value: int = 28
    #: Morphology kernel as a fraction of the frame height (so 160x120 and 320x240 agree).
    morph_fraction: float = 0.03
    #: Smallest blob taken for a face, as a fraction of the frame area.
    min_area_fraction: float = 0.02
    #: Allowed blob height / width (faces are upright-ish ellipses).
    aspect_range: tuple[float, float] = (0.8, 2.2)


@dataclass(frozen=True)
class CropParams:
    """How a face crop is normalised for Eigenfaces."""

    size: int = 48  # square side, pixels
    #: Gaussian sigma, in source pixels per crop pixel, applied before shrinking a big face
    #: (the affine warp samples, it does not average).
    antialias: float = 0.5


DEFAULT_DETECTOR = SkinDetectorParams()
DEFAULT_CROP = CropParams()


@dataclass(frozen=True)
class FaceLocation:
    """Where a face is: its upright ellipse (centre, semi-axes, roll) and its bounding box."""

    centre: tuple[float, float]
    #: (across, along) the face, pixels: semi-width and semi-height of the upright face.
    semi_axes: tuple[float, float]
    #: Clockwise on screen, degrees, the same sense as `cv2.ellipse`'s angle.
    roll_deg: float
    box: Box

    @classmethod
    def from_box(cls, box: Box) -> "FaceLocation":
        """An upright face filling `box` (for callers that only have a box)."""
        x, y, w, h = box
        return cls((x + w / 2.0, y + h / 2.0), (w / 2.0, h / 2.0), 0.0, box)


def skin_mask(image: np.ndarray, params: SkinDetectorParams = DEFAULT_DETECTOR) -> np.ndarray:
    """uint8 mask (255 = skin) of a BGR frame, after noise averaging and morphology."""
    blurred = cv2.GaussianBlur(image, (params.blur_px, params.blur_px), 0)
    hsv = cv2.cvtColor(blurred, cv2.COLOR_BGR2HSV)
    mask = cv2.inRange(hsv, (0, params.min_saturation, params.min_value), (params.hue_max, 255, 255))
    k = max(3, int(round(params.morph_fraction * image.shape[0])) | 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    return cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel)


def locate_face(image: np.ndarray, params: SkinDetectorParams = DEFAULT_DETECTOR) -> FaceLocation | None:
    """The largest face-shaped skin blob as a `FaceLocation`, or None if there is none."""
    mask = skin_mask(image, params)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    min_area = params.min_area_fraction * image.shape[0] * image.shape[1]
    lo, hi = params.aspect_range
    best, best_area = None, min_area
    for contour in contours:
        area = cv2.contourArea(contour)
        _, _, w, h = cv2.boundingRect(contour)
        if area >= best_area and lo <= h / w <= hi and len(contour) >= 5:
            best, best_area = contour, area
    if best is None:
        return None
    x, y, w, h = cv2.boundingRect(best)
    # The hull ignores notches a brow or shadow may bite into the rim.
    (cx, cy), (d_first, d_second), angle = cv2.fitEllipse(cv2.convexHull(best))
    across, along, roll = _upright(d_first / 2.0, d_second / 2.0, angle)
    return FaceLocation((cx, cy), (across, along), roll, (int(x), int(y), int(w), int(h)))


def _upright(semi_first: float, semi_second: float, angle_deg: float) -> tuple[float, float, float]:
    """cv2.fitEllipse's (first axis, second axis, angle in [0, 180)) -> (across, along, roll).

    The roll is folded into (-45, 45]: the face axis nearest to vertical is "along" the face.
    """
    roll = angle_deg - 180.0 if angle_deg > 90.0 else angle_deg
    if abs(roll) > 45.0:
        return semi_second, semi_first, roll - float(np.sign(roll)) * 90.0
    return semi_first, semi_second, roll


def detect_face(image: np.ndarray, params: SkinDetectorParams = DEFAULT_DETECTOR) -> Box | None:
    """Box (x, y, w, h) of the face in a BGR frame, or None; found without any hint."""
    face = locate_face(image, params)
    return None if face is None else face.box


@lru_cache(maxsize=4)
def _crop_basis(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Elliptical face mask of a (size, size) crop, and the plane basis [1, u, v] inside it."""
    coords = (np.arange(size) + 0.5) / size * 2.0 - 1.0
    u, v = np.meshgrid(coords, coords)
    mask = u**2 + v**2 <= 1.0
    return mask, np.stack([np.ones(mask.sum()), u[mask], v[mask]], axis=1)


def crop_face(
    image: np.ndarray, face: FaceLocation | Box, params: CropParams = DEFAULT_CROP
) -> np.ndarray:
    """The face as a (size, size) float32 image for Eigenfaces: upright, masked, lighting-free.

    The face ellipse is warped onto the crop (undoing roll and proportions), pixels outside
    it are set to 0, and inside it a least-squares plane is subtracted and the rest scaled to
    unit variance. The plane removes the side lighting and the frame's brightness gradient,
    the scaling removes exposure and contrast; what is left is the features. (The textbook
    step, histogram equalisation of the plain box, got 21 % of held-out frames wrong here
    against 0.3 %; see docs/perception.md.)
    """
    if not isinstance(face, FaceLocation):
        face = FaceLocation.from_box(face)
    across, along = face.semi_axes
    if across <= 0 or along <= 0:
        raise ValueError(f"crop_face: face must have positive size, got semi-axes {face.semi_axes}")
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    grey = grey.astype(np.float32)
    shrink = 2.0 * along / params.size
    if shrink > 1.0:
        grey = cv2.GaussianBlur(grey, (0, 0), params.antialias * shrink)
    phi = np.deg2rad(face.roll_deg)
    cos, sin = float(np.cos(phi)), float(np.sin(phi))
    sx, sy = 2.0 * across / params.size, 2.0 * along / params.size
    # crop pixel (j, i) -> frame point: centre + R(roll) @ diag(sx, sy) @ ((j, i) - crop centre)
    linear = np.array([[cos * sx, -sin * sy], [sin * sx, cos * sy]])
    offset = np.asarray(face.centre) - linear @ np.full(2, (params.size - 1) / 2.0)
    warp = np.hstack([linear, offset[:, None]])
    patch = cv2.warpAffine(
        grey, warp, (params.size, params.size),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE,
    )
    mask, plane = _crop_basis(params.size)
    values = patch[mask].astype(np.float64)
    values -= plane @ np.linalg.lstsq(plane, values, rcond=None)[0]
    out = np.zeros((params.size, params.size), dtype=np.float32)
    out[mask] = values / max(float(values.std()), 1e-6)
    return out
