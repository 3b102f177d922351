"""Which of the lesson's actions an arm just performed, told by someone who watches it.

The third person of the paper watches the robot's arm (the four perceived joints over a motion,
(T, 4) at the robot's rate) and compares the hand's path with gestures it knows by itself: it
performs every behaviour in the simulator, the nominal way and a few varied ways drawn from its
own seed, and keeps the hand paths as templates. A motion takes the action of its DTW-nearest
template. It never sees the robot's concept memory nor the teacher's labels.

Two watchers use it: the third agent of the simulated setting (``agents/responder``) and the
scripted person beside the ROS 2 stand-in (``sim.ros2_person``), so it lives with the simulator
whose NAO performs its templates rather than in either one's package.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from cil.signals.confidence import margin_confidence
from cil.sim.kinematics import hand_positions
from cil.signals.dtw import dtw_distances
from cil.behaviours.gestures import VARIATION_RANGES, Gesture, VariationRanges, draw_variation, nominal_variation
from cil.sim.nao import NaoSim, SimConfig
from cil.sim.recording import DEFAULT_RATE_HZ, demo_rng, record_demonstration
from cil.runtime.cache import cached_arrays

#: the packages whose code performs and records the templates (digested for the cache)
TEMPLATE_CODE = ("cil.behaviours", "cil.sim")


@dataclass(frozen=True)
class ActionRecognitionParams:
    """How a watcher (the third agent, the scripted person) builds and uses its gesture templates."""

    seed: int = 2000
    #: The nominal performance plus (templates_per_action - 1) varied ones, per action.
    templates_per_action: int = 3
    rate_hz: float = DEFAULT_RATE_HZ
    #: Keep every n-th frame for DTW: gestures are smooth at 25 Hz and DTW costs n^2 less.
    stride: int = 2


DEFAULT_ACTION_PARAMS = ActionRecognitionParams()


class ActionRecogniser:
    """DTW nearest-template classifier over hand paths; build it with `ActionRecogniser.build`."""

    def __init__(self, templates: Sequence[np.ndarray], labels: Sequence[str], stride: int) -> None:
        """`templates` are joint-angle sequences (T_i, 4) with their action labels."""
        if len(templates) != len(labels) or not templates:
            raise ValueError(f"need one label per template, got {len(templates)} templates, {len(labels)} labels")
        if len(set(labels)) < 2:
            raise ValueError(f"need templates of at least 2 actions, got {sorted(set(labels))}")
        if stride < 1:
            raise ValueError(f"stride must be >= 1, got {stride}")
        self.stride = stride
        self.labels = tuple(labels)
        self.actions = tuple(dict.fromkeys(labels))
        self._paths = [self._features(t) for t in templates]

    @classmethod
    def build(
        cls,
        gestures: Mapping[str, Gesture],
        params: ActionRecognitionParams = DEFAULT_ACTION_PARAMS,
        ranges: VariationRanges = VARIATION_RANGES,
        sim_config: SimConfig = SimConfig(),
    ) -> "ActionRecogniser":
        """Perform every gesture (by action name) in a private simulator and keep the recordings as
        templates. The recordings are kept in the cache of derived arrays (``cil.runtime.cache``): a
        later build with the same gestures, parameters and code reads them."""
        if params.templates_per_action < 1:
            raise ValueError(f"templates_per_action must be >= 1, got {params.templates_per_action}")

        def perform() -> dict[str, np.ndarray]:
            templates, labels = [], []
            with NaoSim(sim_config) as sim:
                for action, gesture in gestures.items():
                    variations = [nominal_variation(gesture)] + [
                        draw_variation(gesture, demo_rng(params.seed, action, k), ranges)
                        for k in range(params.templates_per_action - 1)
                    ]
                    for variation in variations:
                        templates.append(record_demonstration(sim, gesture, variation, params.rate_hz, ranges))
                        labels.append(action)
            return {"frames": np.concatenate(templates), "lengths": np.array([len(t) for t in templates]),
                    "labels": np.array(labels)}

        spec = {"gestures": list(gestures.items()), "params": params, "ranges": ranges, "sim": sim_config}
        arrays = cached_arrays("gesture-templates", spec, perform, packages=TEMPLATE_CODE, libraries=("numpy", "pybullet"))
        templates = np.split(arrays["frames"], np.cumsum(arrays["lengths"])[:-1])
        return cls(templates, [str(label) for label in arrays["labels"]], params.stride)

    def _features(self, joint_angles: np.ndarray) -> np.ndarray:
        return hand_positions(joint_angles)[:: self.stride]

    def distances(self, joint_angles: np.ndarray) -> dict[str, float]:
        """Per action, the DTW distance (metres per aligned frame) to its nearest template."""
        per_template = dtw_distances(self._features(joint_angles), self._paths)
        return {
            action: float(min(d for d, label in zip(per_template, self.labels) if label == action))
            for action in self.actions
        }

    def recognise(self, joint_angles: np.ndarray) -> tuple[str, float]:
        """(action, confidence in [0, 1]) for one demonstration's joint angles (T, 4).

        Confidence is `margin_confidence` of the winning and the runner-up action's distances.
        """
        ranked = sorted(self.distances(joint_angles).items(), key=lambda item: item[1])
        (action, best), (_, runner_up) = ranked[0], ranked[1]
        return action, margin_confidence(best, runner_up)
