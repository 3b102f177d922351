"""The third agent's face, rendered as the robot's camera would see it.

The paper's robot reads the third agent's emotional response from a camera image with a face
cropper and Eigenfaces. We have no person, so this module draws one: a shaded skin ellipse with
eyes, brows, nose and mouth, whose brows, eyes and mouth change with the expression. Everything
the robot's perception must cope with varies from frame to frame: who the face looks like
(shape, skin tone, feature sizes and spacing), where it is in the frame, how big, how tilted,
the lighting and the sensor noise. The face is never centred or cropped for the robot: it gets a
full frame on a grey, cluttered background and must find the face itself.

A frame is described by a `FaceScene` (drawn from an rng by `draw_scene`) and rendered by
`render_scene`; `render_view` does both. Tests build scenes at the extremes of `FaceVariation`
to check that perception works everywhere the renderer can put a face.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cil.behaviours.expressions import NEUTRAL_SHAPE, ExpressionShape

#: (width, height) of a frame, pixels.
Size = tuple[int, int]
#: Axis-aligned face box (x, y, w, h), pixels.
Box = tuple[int, int, int, int]
Range = tuple[float, float]

DEFAULT_SIZE: Size = (160, 120)
#: Features are drawn at this many times the output resolution, then area-averaged down:
#: thin brows and mouths stay smooth and keep sub-pixel positions at 160x120.
SUPERSAMPLE = 2


@dataclass(frozen=True)
class FaceVariation:
    """Ranges (lo, hi) every scene parameter is drawn from, uniformly. One place to tune."""

    # identity, face units
    aspect: Range = (0.70, 0.86)  # face semi-width / semi-height
    eye_spacing: Range = (0.27, 0.36)  # eye centre from the midline
    eye_height: Range = (-0.22, -0.12)  # eye centre above the face centre (negative = up)
    eye_size: Range = (0.11, 0.15)  # eye semi-width
    brow_thickness: Range = (0.045, 0.08)
    brow_length: Range = (0.17, 0.24)
    nose_length: Range = (0.22, 0.32)
    mouth_width: Range = (0.24, 0.36)  # mouth half-width
    mouth_height: Range = (0.44, 0.54)  # mouth centre below the face centre
    skin_tone: Range = (0.0, 1.0)  # 0 = lightest, 1 = darkest of SKIN_LIGHT..SKIN_DARK
    expression_intensity: Range = (0.85, 1.15)  # scales the deviation from neutral
    # pose: position is the fraction of the free room left/above the face
    position: Range = (0.0, 1.0)
    scale: Range = (0.42, 0.85)  # face height / frame height
    roll_deg: Range = (-18.0, 18.0)
    # lighting and sensor
    brightness: Range = (0.7, 1.15)
    gradient: Range = (0.0, 0.4)  # gain change across the frame width
    face_light: Range = (0.0, 0.2)  # side lighting on the face itself
    noise_sigma: Range = (0.0, 6.0)  # grey levels
    background: Range = (70.0, 185.0)  # grey level
    clutter_count: tuple[int, int] = (2, 7)  # inclusive


DEFAULT_VARIATION = FaceVariation()

#: BGR, lightest and darkest skin; a tone interpolates between them.
SKIN_LIGHT = np.array([165.0, 190.0, 228.0])
SKIN_DARK = np.array([55.0, 85.0, 140.0])
FRAME_MARGIN_PX = 2


@dataclass(frozen=True)
class FaceStyle:
    """What every face shares: colours (BGR) and the fixed part of the feature layout.

    Lengths are in face units (semi-height = 1) unless named otherwise; factors are relative
    to the identity's own measure they multiply.
    """

    edge_shade: float = 0.78  # skin gain at the rim relative to the centre
    sclera: tuple[float, float, float] = (235.0, 238.0, 240.0)
    iris: tuple[float, float, float] = (30.0, 25.0, 25.0)
    eye_line: tuple[float, float, float] = (40.0, 35.0, 35.0)
    brow: tuple[float, float, float] = (25.0, 30.0, 40.0)
    mouth_inside: tuple[float, float, float] = (35.0, 30.0, 70.0)
    nose_shadow: float = 0.62  # of the skin colour
    lip: tuple[float, float, float] = (0.55, 0.55, 0.75)  # of the skin colour, per channel
    eye_aspect: float = 0.62  # open eye height / width
    iris_size: float = 0.45  # iris radius / eye semi-width (capped by the eye's opening)
    eye_line_width: float = 0.018
    brow_gap: float = 1.25  # brow height above the eye centre, in eye semi-widths
    brow_inner_start: float = 0.6  # inner end's distance inwards from the eye centre, in brow lengths
    brow_span: float = 1.6  # stroke extent, in brow lengths
    brow_arch_gain: float = 4.0  # arch parameter -> peak rise at mid-brow
    nose_start: float = 0.08  # nose top below the eye line
    nose_width: float = 0.03
    wrinkle_width: float = 0.025
    mouth_width_line: float = 0.035


@dataclass(frozen=True)
class ClutterStyle:
    """Background objects: grey boxes, discs and bars with a faint colour cast, never skin-like."""

    grey: Range = (30.0, 220.0)
    tint: float = 0.04  # relative colour cast per channel, +-
    extent: Range = (0.05, 0.3)  # of the frame height
    box_aspect: Range = (0.3, 1.5)
    bar_width_px: tuple[int, int] = (1, 4)  # output pixels, [lo, hi)


FACE_STYLE = FaceStyle()
CLUTTER_STYLE = ClutterStyle()


@dataclass(frozen=True)
class FaceIdentity:
    """Who the face looks like; face units (semi-height = 1)."""

    aspect: float
    eye_spacing: float
    eye_height: float
    eye_size: float
    brow_thickness: float
    brow_length: float
    nose_length: float
    mouth_width: float
    mouth_height: float
    skin_tone: float


@dataclass(frozen=True)
class FacePose:
    """Where the face is: position fractions in [0, 1] of the room the face leaves free."""

    x: float
    y: float
    scale: float
    roll_deg: float


@dataclass(frozen=True)
class Lighting:
    brightness: float
    gradient: float
    gradient_angle_deg: float
    face_light: float
    face_light_angle_deg: float
    noise_sigma: float
    background: float


@dataclass(frozen=True)
class FaceScene:
    """Everything one frame shows; `render_scene` turns it into pixels deterministically."""

    #: the expression shown (a lesson's ``[face.<name>]``), before ``intensity`` scales it
    shape: ExpressionShape
    intensity: float
    identity: FaceIdentity
    pose: FacePose
    lighting: Lighting
    clutter_count: int
    #: Seeds of the clutter layout and of the sensor noise, so a scene stays a small value.
    clutter_seed: int
    noise_seed: int
    size: Size = DEFAULT_SIZE


def _uniform(rng: np.random.Generator, bounds: Range) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def draw_scene(
    shape: ExpressionShape,
    rng: np.random.Generator,
    size: Size = DEFAULT_SIZE,
    variation: FaceVariation = DEFAULT_VARIATION,
) -> FaceScene:
    """Draw a random person, pose and lighting showing the expression ``shape``."""
    v = variation
    identity = FaceIdentity(
        aspect=_uniform(rng, v.aspect),
        eye_spacing=_uniform(rng, v.eye_spacing),
        eye_height=_uniform(rng, v.eye_height),
        eye_size=_uniform(rng, v.eye_size),
        brow_thickness=_uniform(rng, v.brow_thickness),
        brow_length=_uniform(rng, v.brow_length),
        nose_length=_uniform(rng, v.nose_length),
        mouth_width=_uniform(rng, v.mouth_width),
        mouth_height=_uniform(rng, v.mouth_height),
        skin_tone=_uniform(rng, v.skin_tone),
    )
    pose = FacePose(
        x=_uniform(rng, v.position),
        y=_uniform(rng, v.position),
        scale=_uniform(rng, v.scale),
        roll_deg=_uniform(rng, v.roll_deg),
    )
    lighting = Lighting(
        brightness=_uniform(rng, v.brightness),
        gradient=_uniform(rng, v.gradient),
        gradient_angle_deg=_uniform(rng, (0.0, 360.0)),
        face_light=_uniform(rng, v.face_light),
        face_light_angle_deg=_uniform(rng, (0.0, 360.0)),
        noise_sigma=_uniform(rng, v.noise_sigma),
        background=_uniform(rng, v.background),
    )
    return FaceScene(
        shape=shape,
        intensity=_uniform(rng, v.expression_intensity),
        identity=identity,
        pose=pose,
        lighting=lighting,
        clutter_count=int(rng.integers(v.clutter_count[0], v.clutter_count[1] + 1)),
        clutter_seed=int(rng.integers(2**31)),
        noise_seed=int(rng.integers(2**31)),
        size=size,
    )


def render_view(
    shape: ExpressionShape, rng: np.random.Generator, size: Size = DEFAULT_SIZE
) -> tuple[np.ndarray, Box]:
    """A camera frame (H, W, 3) uint8 BGR showing the face, and the face's true box.

    The box is ground truth for tests and evaluation only; the robot never receives it.
    """
    return render_scene(draw_scene(shape, rng, size))


@dataclass(frozen=True)
class _Placement:
    """Face-to-frame mapping at the supersampled resolution."""

    centre: np.ndarray  # (2,) pixels
    semi_height: float  # pixels per face unit
    cos: float
    sin: float

    def to_frame(self, uv: np.ndarray) -> np.ndarray:
        """Face units (..., 2) with v pointing down -> frame pixels (..., 2)."""
        u, v = uv[..., 0], uv[..., 1]
        x = self.centre[0] + self.semi_height * (u * self.cos - v * self.sin)
        y = self.centre[1] + self.semi_height * (u * self.sin + v * self.cos)
        return np.stack([x, y], axis=-1)


def face_half_extent(scene: FaceScene) -> tuple[float, float]:
    """Half width and half height, output pixels, of the tilted face ellipse's bounding box."""
    height = scene.size[1]
    semi_h = scene.pose.scale * height / 2.0
    semi_w = semi_h * scene.identity.aspect
    phi = np.deg2rad(scene.pose.roll_deg)
    half_w = float(np.hypot(semi_w * np.cos(phi), semi_h * np.sin(phi)))
    half_h = float(np.hypot(semi_w * np.sin(phi), semi_h * np.cos(phi)))
    return half_w, half_h


def face_centre(scene: FaceScene) -> tuple[float, float]:
    """Face centre in output pixels: the pose's position fractions of the free room."""
    width, height = scene.size
    half_w, half_h = face_half_extent(scene)
    room_x = width - 2 * (half_w + FRAME_MARGIN_PX)
    room_y = height - 2 * (half_h + FRAME_MARGIN_PX)
    if room_x < 0 or room_y < 0:
        raise ValueError(f"face of scale {scene.pose.scale} does not fit a {width}x{height} frame")
    return (
        FRAME_MARGIN_PX + half_w + scene.pose.x * room_x,
        FRAME_MARGIN_PX + half_h + scene.pose.y * room_y,
    )


def true_box(scene: FaceScene) -> Box:
    """Bounding box of the face ellipse in the rendered frame."""
    cx, cy = face_centre(scene)
    half_w, half_h = face_half_extent(scene)
    x0, y0 = int(round(cx - half_w)), int(round(cy - half_h))
    return x0, y0, int(round(cx + half_w)) - x0, int(round(cy + half_h)) - y0


def render_scene(scene: FaceScene) -> tuple[np.ndarray, Box]:
    """Pixels of a scene (deterministic) and the face's true box."""
    width, height = scene.size
    ss_size = (width * SUPERSAMPLE, height * SUPERSAMPLE)
    cx, cy = face_centre(scene)
    phi = np.deg2rad(scene.pose.roll_deg)
    place = _Placement(
        centre=np.array([cx, cy]) * SUPERSAMPLE,
        semi_height=scene.pose.scale * height / 2.0 * SUPERSAMPLE,
        cos=float(np.cos(phi)),
        sin=float(np.sin(phi)),
    )
    canvas = _background(scene, ss_size)
    _paint_skin(canvas, scene, place)
    _draw_features(canvas, scene, place)
    frame = cv2.resize(canvas, (width, height), interpolation=cv2.INTER_AREA)
    frame = _apply_lighting(frame, scene.lighting, scene.noise_seed)
    return frame, true_box(scene)


def _background(scene: FaceScene, ss_size: Size, style: ClutterStyle = CLUTTER_STYLE) -> np.ndarray:
    """Grey wall with grey boxes, discs and bars: clutter with edges but no skin colour."""
    rng = np.random.default_rng(scene.clutter_seed)
    w, h = ss_size
    canvas = np.full((h, w, 3), scene.lighting.background, dtype=np.float32)
    for _ in range(scene.clutter_count):
        grey = rng.uniform(*style.grey)
        colour = tuple(float(grey * (1.0 + t)) for t in rng.uniform(-style.tint, style.tint, 3))
        kind = rng.integers(3)
        p = (int(rng.integers(w)), int(rng.integers(h)))
        extent = int(rng.uniform(*style.extent) * h)
        if kind == 0:
            q = (p[0] + extent * rng.choice([-1, 1]), p[1] + int(extent * rng.uniform(*style.box_aspect)))
            cv2.rectangle(canvas, p, q, colour, -1)
        elif kind == 1:
            cv2.circle(canvas, p, max(1, extent // 2), colour, -1, cv2.LINE_AA)
        else:
            q = (int(rng.integers(w)), int(rng.integers(h)))
            width = int(rng.integers(style.bar_width_px[0] * SUPERSAMPLE, style.bar_width_px[1] * SUPERSAMPLE))
            cv2.line(canvas, p, q, colour, width, cv2.LINE_AA)
    return canvas


def _skin_colour(identity: FaceIdentity) -> np.ndarray:
    return SKIN_LIGHT + identity.skin_tone * (SKIN_DARK - SKIN_LIGHT)


def _paint_skin(canvas: np.ndarray, scene: FaceScene, place: _Placement) -> None:
    """Fill the face ellipse with skin, darker towards the rim and lit from one side."""
    x, y, w, h = (int(round(t * SUPERSAMPLE)) for t in true_box(scene))
    x0, y0 = max(0, x - 1), max(0, y - 1)
    x1, y1 = min(canvas.shape[1], x + w + 1), min(canvas.shape[0], y + h + 1)
    dx = np.arange(x0, x1, dtype=np.float32)[None, :] - np.float32(place.centre[0])
    dy = np.arange(y0, y1, dtype=np.float32)[:, None] - np.float32(place.centre[1])
    # frame -> face units (inverse rotation)
    u = (dx * place.cos + dy * place.sin) / place.semi_height
    v = (-dx * place.sin + dy * place.cos) / place.semi_height
    r2 = (u / scene.identity.aspect) ** 2 + v**2
    angle = np.deg2rad(scene.lighting.face_light_angle_deg)
    side = scene.lighting.face_light * (u * np.cos(angle) + v * np.sin(angle))
    gain = (1.0 - (1.0 - FACE_STYLE.edge_shade) * r2) * (1.0 + side)
    roi = canvas[y0:y1, x0:x1]
    inside = r2 <= 1.0
    roi[inside] = _skin_colour(scene.identity)[None, :] * gain[inside][:, None]


def _draw_features(canvas: np.ndarray, scene: FaceScene, place: _Placement) -> None:
    ident = scene.identity
    shape = _scaled_shape(scene.shape, scene.intensity)
    skin = _skin_colour(ident)
    _draw_nose(canvas, ident, shape, place, skin)
    for side in (-1.0, 1.0):  # -1 = the face's right (image left), +1 = its left
        _draw_eye(canvas, ident, shape, place, side)
        _draw_brow(canvas, ident, shape, place, side)
    _draw_mouth(canvas, ident, shape, place, skin)


def _scaled_shape(shape: ExpressionShape, intensity: float) -> ExpressionShape:
    """Move an expression's continuous parameters towards or past neutral by `intensity`."""
    scaled = {
        name: getattr(NEUTRAL_SHAPE, name) + intensity * (getattr(shape, name) - getattr(NEUTRAL_SHAPE, name))
        for name, field in ExpressionShape.model_fields.items()
        if field.annotation is float
    }
    return shape.model_copy(update=scaled)


def _pixels(canvas_points: np.ndarray) -> np.ndarray:
    """Float frame points -> int32 points for cv2 drawing."""
    return np.round(canvas_points).astype(np.int32)


def _thickness(place: _Placement, face_units: float) -> int:
    return max(1, int(round(face_units * place.semi_height)))


def _stroke(canvas: np.ndarray, place: _Placement, uv: np.ndarray, colour: tuple[float, ...], width: float) -> None:
    """An open polyline through face-unit points, `width` face units thick."""
    cv2.polylines(canvas, [_pixels(place.to_frame(uv))], False, colour, _thickness(place, width), cv2.LINE_AA)


def _draw_eye(canvas: np.ndarray, ident: FaceIdentity, shape: ExpressionShape, place: _Placement, side: float) -> None:
    style = FACE_STYLE
    centre = tuple(int(round(t)) for t in place.to_frame(np.array([side * ident.eye_spacing, ident.eye_height])))
    semi_w = ident.eye_size * place.semi_height
    semi_h = semi_w * style.eye_aspect * shape.eye_opening
    axes = (int(round(semi_w)), max(1, int(round(semi_h))))
    angle = float(np.degrees(np.arctan2(place.sin, place.cos)))
    cv2.ellipse(canvas, centre, axes, angle, 0, 360, style.sclera, -1, cv2.LINE_AA)
    iris = max(1, int(round(min(semi_h, semi_w * style.iris_size))))
    cv2.circle(canvas, centre, iris, style.iris, -1, cv2.LINE_AA)
    cv2.ellipse(canvas, centre, axes, angle, 0, 360, style.eye_line, _thickness(place, style.eye_line_width), cv2.LINE_AA)


def _draw_brow(canvas: np.ndarray, ident: FaceIdentity, shape: ExpressionShape, place: _Placement, side: float) -> None:
    """A thick arched stroke above the eye; its inner end drops for anger, rises for sadness."""
    style = FACE_STYLE
    angle = shape.brow_angle_deg + (shape.brow_asymmetry_deg if side > 0 else 0.0)
    t = np.linspace(0.0, 1.0, 9)  # 0 = inner end, 1 = outer end
    span = ident.brow_length * style.brow_span
    u = ident.eye_spacing - style.brow_inner_start * ident.brow_length + t * span
    base_v = ident.eye_height - ident.eye_size * style.brow_gap - shape.brow_lift
    # inner end lower (larger v) for positive angle; arch bulges upwards in the middle
    v = base_v + np.tan(np.deg2rad(angle)) * (0.5 - t) * span - shape.brow_arch * style.brow_arch_gain * t * (1.0 - t)
    _stroke(canvas, place, np.stack([side * u, v], axis=-1), style.brow, ident.brow_thickness)


#: Nose ridge from its top (u, dv) with dv from the top (0) or the tip (1), in face units.
_NOSE_RIDGE = ((0.03, 0.0, 0.0), (0.06, 1.0, -0.04), (0.0, 1.0, 0.0), (-0.08, 1.0, -0.01))
#: Disgust's wrinkles beside the bridge: (u_in, u_out, dv_in, dv_out) below the nose top, one side.
_WRINKLES = ((0.07, 0.14, 0.02, 0.06), (0.07, 0.14, 0.07, 0.11))


def _draw_nose(canvas: np.ndarray, ident: FaceIdentity, shape: ExpressionShape, place: _Placement, skin: np.ndarray) -> None:
    style = FACE_STYLE
    shadow = tuple(float(c) for c in skin * style.nose_shadow)
    top_v = ident.eye_height + style.nose_start
    ridge = np.array([[u, top_v + at_tip * ident.nose_length + dv] for u, at_tip, dv in _NOSE_RIDGE])
    _stroke(canvas, place, ridge, shadow, style.nose_width)
    if shape.nose_wrinkle:
        for side in (-1.0, 1.0):
            for u0, u1, v0, v1 in _WRINKLES:
                line = np.array([[side * u0, top_v + v0], [side * u1, top_v + v1]])
                _stroke(canvas, place, line, shadow, style.wrinkle_width)


def _draw_mouth(canvas: np.ndarray, ident: FaceIdentity, shape: ExpressionShape, place: _Placement, skin: np.ndarray) -> None:
    """Upper lip line bent by the curve and tilt; an open mouth is filled dark below it."""
    style = FACE_STYLE
    half = ident.mouth_width * shape.mouth_stretch
    s = np.linspace(-1.0, 1.0, 17)
    upper_v = ident.mouth_height - shape.mouth_curve * s**2 - shape.mouth_tilt * s
    upper = np.stack([s * half, upper_v], axis=-1)
    lip = tuple(float(c) for c in skin * np.array(style.lip))
    if shape.mouth_open > 0.0:
        lower = np.stack([s * half, upper_v + shape.mouth_open * (1.0 - s**2)], axis=-1)
        pts = _pixels(place.to_frame(np.concatenate([upper, lower[::-1]], axis=0)))
        cv2.fillPoly(canvas, [pts], style.mouth_inside, cv2.LINE_AA)
        cv2.polylines(canvas, [pts], True, lip, _thickness(place, style.mouth_width_line), cv2.LINE_AA)
    else:
        _stroke(canvas, place, upper, lip, style.mouth_width_line)


def _apply_lighting(frame: np.ndarray, lighting: Lighting, noise_seed: int) -> np.ndarray:
    """Brightness, a linear gain gradient across the frame, and Gaussian sensor noise."""
    h, w = frame.shape[:2]
    a = np.deg2rad(lighting.gradient_angle_deg)
    ramp_x = (np.arange(w, dtype=np.float32) - w / 2) * np.float32(np.cos(a) / w)
    ramp_y = (np.arange(h, dtype=np.float32) - h / 2) * np.float32(np.sin(a) / w)
    gain = lighting.brightness * (1.0 + lighting.gradient * (ramp_y[:, None] + ramp_x[None, :]))
    out = frame * gain[..., None]
    if lighting.noise_sigma > 0:
        noise = np.random.default_rng(noise_seed).standard_normal(out.shape, dtype=np.float32)
        out += np.float32(lighting.noise_sigma) * noise
    return np.clip(out, 0, 255).astype(np.uint8)
