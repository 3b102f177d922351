"""What the memory agent shows in Rerun: one small function per thing shown.

Timeline ``demonstration``: the count of demonstrations the memory has seen in its episode.
Entities: ``memory/score`` (Fig. 4's +1/-1), ``memory/size/{wm,ltm}``, ``memory/graph`` (the
concept graph of Fig. 2: concepts linked to their prototypes and exemplars),
``memory/protosymbols`` (Fig. 5: classical MDS of the prototypes), ``memory/generated/<effect>``
(the motion each concept regenerated) and ``memory/prototypes/<episode>/<effect>/p<k>`` (the
motion every prototype generates), as joint curves and hand paths.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from cil.evaluation.mds import classical_mds
from cil.sim.kinematics import hand_positions
from cil.messages import MemoryState, RecognitionScore

TIMELINE = "demonstration"
_PALETTE = np.array([[230, 75, 60], [70, 130, 230], [240, 190, 40], [220, 90, 200], [80, 190, 110],
                     [150, 150, 150], [120, 80, 40], [40, 200, 200]], dtype=np.uint8)


def _colour(effects: list[str], effect: str) -> np.ndarray:
    return _PALETTE[effects.index(effect) % len(_PALETTE)]


def log_score(rec: rr.RecordingStream, step: int, score: RecognitionScore) -> None:
    rec.set_time(TIMELINE, sequence=step)
    rec.log("memory/score", rr.Scalars(float(score.score)))


def log_state(rec: rr.RecordingStream, step: int, state: MemoryState, effects: list[str]) -> None:
    rec.set_time(TIMELINE, sequence=step)
    rec.log("memory/size/wm", rr.Scalars(float(state.wm_size)))
    rec.log("memory/size/ltm", rr.Scalars(float(state.ltm_size)))
    nodes = [f"concept/{e}" for e in effects]
    labels = [e for e in effects]
    colours = [_colour(effects, e) for e in effects]
    edges = []
    for kind, owners in (("prototype", state.c_l), ("exemplar", state.c_w)):
        for i, effect in enumerate(owners):
            node = f"{kind}/{i}"
            nodes.append(node)
            labels.append(f"{'P' if kind == 'prototype' else 'E'}{i}")
            colours.append(_colour(effects, effect) // (1 if kind == "prototype" else 2))
            edges.append((f"concept/{effect}", node))
    rec.log("memory/graph", rr.GraphNodes(nodes, labels=labels, colors=np.array(colours)),
            rr.GraphEdges(edges, graph_type="undirected"))
    rec.log("memory/last_event", rr.TextLog(state.last_event))


def log_protosymbols(rec: rr.RecordingStream, step: int, prototype_effects: tuple[str, ...],
                     distances: np.ndarray, effects: list[str]) -> None:
    """Fig. 5: the prototypes placed by classical MDS of their symmetric pseudo-distances."""
    if len(prototype_effects) < 2:
        return
    coords = classical_mds(distances, 3).coords
    coords = np.pad(coords, ((0, 0), (0, 3 - coords.shape[1])))
    rec.set_time(TIMELINE, sequence=step)
    rec.log("memory/protosymbols", rr.Points3D(coords, colors=[_colour(effects, e) for e in prototype_effects],
                                               labels=list(prototype_effects), radii=0.05))


def log_generated(rec: rr.RecordingStream, entity: str, joints: tuple[str, ...], motion: np.ndarray,
                  rate_hz: float) -> None:
    """A generated motion under ``entity``: joint curves on timeline ``generated_time``, hand path."""
    times = np.arange(len(motion)) / rate_hz
    for j, name in enumerate(joints):
        rec.send_columns(f"{entity}/{name}", indexes=[rr.TimeColumn("generated_time", duration=times)],
                         columns=rr.Scalars.columns(scalars=motion[:, j]))
    if motion.shape[1] == 4:
        rec.log(f"{entity}/hand_path", rr.LineStrips3D([hand_positions(motion)]), static=True)
