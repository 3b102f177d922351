"""Can the NAO's right arm follow a gesture at its widest drawn variation? Numpy only.

The teacher's hand path is pulled radially into the arm's shell around the shoulder
(``gestures._within_reach``), so the gestures may place keyframes somewhat outside it (a sweep
over the head, a strike out to the side). What the arm cannot do is follow a path that no joint
angles within their limits reach: the workspace is sampled once by forward kinematics over a grid
of the four perceived joints' ranges into voxels, and each point of the (clamped) path, at every
corner of the variation's size and offset ranges, must have a reached voxel within a tolerance
(a summed-volume table answers that per point in constant time). Numpy only: the launcher runs
this before any agent starts, without scipy or a simulator.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np

from cil.runtime.cache import cached_arrays
from cil.behaviours.gestures import Gesture, Variation, VariationRanges, hand_path_at, keyframes
from cil.sim.kinematics import hand_positions
from cil.sim.nao_model import ARM_REACH, PERCEIVED_JOINTS, RIGHT_ARM_LIMITS, RIGHT_SHOULDER

#: Grid points per joint of the workspace sample: 20**4 = 160,000 hand positions, 3-11 mm apart.
GRID_PER_JOINT = 20
#: Edge of a workspace voxel.
VOXEL_M = 0.005
#: How far (along each axis) the path may pass from everything the arm reaches. The body's inverse
#: kinematics follows a target this close; Table I's farthest is strike_left, 22 mm beyond the
#: shoulder roll's limit.
PATH_TOLERANCE_M = 0.025
#: How far beyond the straight arm a keyframe may lie: beyond it the radial pull deforms the
#: gesture past recognition (and the lesson's units are likely wrong: cm for m).
KEYFRAME_SLACK_M = 0.1
#: Samples of each path checked.
PATH_SAMPLES = 120


@functools.cache
def _workspace() -> tuple[np.ndarray, np.ndarray]:
    """The voxel grid's origin and the summed-volume table of the voxels some joint angles reach.

    Kept in the cache of derived arrays (``cil.runtime.cache``): every agent process that teaches
    by a lesson checks it, and the sample took 0.3 s of CPU in each."""
    spec = {"grid_per_joint": GRID_PER_JOINT, "voxel_m": VOXEL_M, "tolerance_m": PATH_TOLERANCE_M}
    arrays = cached_arrays("arm-workspace", spec, _sample_workspace, packages=("cil.behaviours", "cil.sim"),
                           libraries=("numpy",))
    return arrays["origin"], arrays["table"]


def _sample_workspace() -> dict[str, np.ndarray]:
    grids = [np.linspace(RIGHT_ARM_LIMITS[j].lower, RIGHT_ARM_LIMITS[j].upper, GRID_PER_JOINT) for j in PERCEIVED_JOINTS]
    angles = np.stack(np.meshgrid(*grids, indexing="ij"), axis=-1).reshape(-1, len(PERCEIVED_JOINTS))
    half = ARM_REACH + PATH_TOLERANCE_M
    origin = np.asarray(RIGHT_SHOULDER) - half
    size = int(np.ceil(2 * half / VOXEL_M)) + 1
    voxel = np.floor((hand_positions(angles) - origin) / VOXEL_M).astype(int)
    reached = np.zeros((size, size, size), dtype=np.int32)
    reached[voxel[:, 0], voxel[:, 1], voxel[:, 2]] = 1
    table = np.zeros((size + 1,) * 3, dtype=np.int32)
    table[1:, 1:, 1:] = reached.cumsum(0).cumsum(1).cumsum(2)
    return {"origin": origin, "table": table}


def near_reach(points: np.ndarray) -> np.ndarray:
    """Per point (N, 3), whether the arm reaches some position within the tolerance of it."""
    origin, table = _workspace()
    n = table.shape[0] - 1
    lo = np.clip(np.floor((points - PATH_TOLERANCE_M - origin) / VOXEL_M).astype(int), 0, n)
    hi = np.clip(np.floor((points + PATH_TOLERANCE_M - origin) / VOXEL_M).astype(int) + 1, 0, n)
    total = np.zeros(len(points), dtype=np.int64)
    for corner in itertools.product((0, 1), repeat=3):  # inclusion-exclusion over the box's 8 corners
        sign = (-1) ** (3 - sum(corner))
        x, y, z = (np.where(c, hi[:, k], lo[:, k]) for k, c in enumerate(corner))
        total += sign * table[x, y, z]
    return total > 0


def widest_variations(ranges: VariationRanges) -> list[Variation]:
    """The corners of the size and placement ranges: smallest and largest, shifted to every octant."""
    corners = []
    for sign in (-1.0, 1.0):
        size = 1.0 + sign * ranges.amplitude
        stretch = 1.0 + sign * ranges.stretch
        for offset in itertools.product((-1.0, 1.0), repeat=3):
            corners.append(Variation(amplitude=size, stretch=(stretch,) * 3,
                                     path_offset=tuple(o * ranges.path_offset_m for o in offset),
                                     start_offset=tuple(o * ranges.start_offset_m for o in offset)))
    return corners


@functools.lru_cache(maxsize=256)
def unreachable(gesture: Gesture, ranges: VariationRanges) -> tuple[str, ...]:
    """Why the arm cannot perform ``gesture`` at some widest variation (empty: it can).

    Cached per gesture and ranges (both frozen): a launch checks its lesson once per agent that
    teaches by it, in the launcher's process. The paths of all the corners go through one
    ``near_reach``: Table I's check took 0.07 s with one call per corner, 0.04 s so, and 2 ms again."""
    far, times, paths = 0.0, [], []
    for variation in widest_variations(ranges):
        keytimes, points = keyframes(gesture, variation, ranges)
        far = max(far, float(np.linalg.norm(points[1:] - np.asarray(RIGHT_SHOULDER), axis=1).max()))
        times.append(np.linspace(0.0, keytimes[-1], PATH_SAMPLES))
        paths.append(hand_path_at(gesture, variation, times[-1], ranges))
    outside = ~near_reach(np.concatenate(paths)).reshape(len(paths), PATH_SAMPLES)
    problems = []
    if far > ARM_REACH + KEYFRAME_SLACK_M:
        problems.append(f"a keyframe lies {far:.3f} m from the shoulder, the arm reaches {ARM_REACH:.3f} m "
                        "(points are in metres, relative to centre)")
    if outside.any():
        missed = min(float(t[np.argmax(row)]) for t, row in zip(times, outside) if row.any())  # the first time a path leaves
        problems.append(f"at its widest variation the hand path at {missed:.2f} s is more than "
                        f"{1000 * PATH_TOLERANCE_M:.0f} mm from anything the arm reaches within its joint limits")
    return tuple(problems)
