"""The whole system launched from a config: it learns, recognises held-out demonstrations,
regenerates, agrees exactly with the offline experiment, and records what it did in Rerun."""

from __future__ import annotations

import asyncio
import json
import re
import signal
from pathlib import Path

import numpy as np
import pytest

from cil.experiment.run import run_fold
from cil.agents.memory.params import MemoryParams
from cil.behaviours.lesson import Lesson, default_lesson
from tests.support.lessons import subset_lesson
from cil.behaviours.protocol import fold_plan
from cil.messages import EvalLabel, Keys, MemoryState, RecognitionScore, SnapshotReply
from cil.runtime.schemas import Empty
from cil.sim.recording import record_dataset
from tests.support.ids import assert_opaque
from tests.conftest import eventually
from tests.support.processes import STARTUP_S, CilProcess
from tests.test_runtime_launch import Client

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ACTIONS = ["strike_right", "hit_head", "heart_sign"]  # anger, unhappiness, love
PER_ACTION = 9
FOLDS = 3


def small_config(tmp_path: Path, endpoint: str, *, sink: str = "save", teacher: bool = True,
                 teacher_params: str = "", human_timing: bool = False, actions: list[str] = ACTIONS,
                 lesson: Path | None = None) -> Path:
    """Three actions, nine demonstrations each, one fold of three. The third agent reacts at once
    unless ``human_timing`` (its default delays; timing itself is tested in test_live_reactions).
    With ``lesson``: that lesson, named once in [shared] and served by a lesson agent."""
    responder_params = "" if human_timing else "params = { delay_s = [0, 0] }"
    teacher_block = f"""
[[agents]]
name = "teacher"
class = "cil.agents.teacher.agent:TeacherAgent"
params = {{ per_action = {PER_ACTION}, seed = 0, protocol = "folds", folds = {FOLDS}, fold = 0, actions = {json.dumps(actions)} {teacher_params} }}
""" if teacher else ""
    lesson_block = f"""
[shared]
lesson = "{lesson}"
[[agents]]
name = "lesson"
class = "cil.agents.lesson.agent:LessonAgent"
""" if lesson else ""
    path = tmp_path / "small.toml"
    path.write_text(f"""
namespace = "small"
[zenoh]
listen = ["{endpoint}"]
[rerun]
sink = "{sink}"
[launch]
max_run_s = 240
{lesson_block}
[[agents]]
name = "body"
class = "cil.agents.body.agent:BodyAgent"
[[agents]]
name = "responder"
class = "cil.agents.responder.agent:ResponderAgent"
{responder_params}
[[agents]]
name = "perception"
class = "cil.agents.perception.agent:PerceptionAgent"
params = {{ per_expression = 80 }}
[[agents]]
name = "memory"
class = "cil.agents.memory.agent:MemoryAgent"
[[agents]]
name = "evaluator"
class = "cil.agents.evaluator.agent:EvaluatorAgent"
ends_run = {str(teacher).lower()}
{teacher_block}
""")
    return path


def subset_table() -> Lesson:
    return subset_lesson(ACTIONS)


def entity_rows(rrd: Path) -> dict[str, int]:
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for line in str(RrdReader(rrd).store().summary()).splitlines():
        match = re.match(r"(\S+) rows=(\d+)", line)
        if match:
            rows[match.group(1)] = rows.get(match.group(1), 0) + int(match.group(2))
    return rows


#: What a library prints on its own: banners, warnings, tracebacks. A launch prints none of it.
LIBRARY_NOISE = re.compile(r"pybullet|hmmlearn|degenerate solution|Warning|Traceback|^\s+File \"")
#: A log line of a level a user notices, and the logger that wrote it.
LOUD_LOG = re.compile(r"^\S+ \S+ (\S+) (WARNING|ERROR|CRITICAL) ")


def foreign_lines(lines: list[str]) -> list[str]:
    """Lines of a launch's output that are not the system's own."""
    return [line for line in lines if LIBRARY_NOISE.search(line)
            or ((m := LOUD_LOG.match(line)) and not m.group(1).startswith("cil."))]


def joint_columns(rrd: Path, entity: str, column: str) -> list:
    return list(timed_column(rrd, entity, column).values())


def timed_column(rrd: Path, entity: str, column: str) -> dict:
    """``column``'s values on ``entity`` by their sim_time (ns), in time order."""
    from rerun.chunk import RrdReader

    from cil.agents.body.viz import TIMELINE

    values = {}
    for chunk in RrdReader(rrd).store().stream():
        if str(chunk.entity_path) == entity:
            batch = chunk.to_record_batch()
            times = batch.column(batch.schema.names.index(TIMELINE)).cast("int64").to_pylist()  # ns
            values.update(zip(times, batch.column(batch.schema.names.index(column)).to_pylist()))
    return dict(sorted(values.items()))


def assert_model_follows_measured_angles(rrd: Path) -> None:
    """Each joint transform the body logged is the URDF joint at the angle it measured at that time."""
    import rerun.urdf as rru

    from cil.sim.urdf import URDF_PATH

    tree = rru.UrdfTree.from_file_path(URDF_PATH)
    for name in ("RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll"):
        joint = tree.get_joint_by_name(name)
        measured = timed_column(rrd, f"/body/joints/{name}", "Scalars:scalars")
        quaternions = timed_column(rrd, f"/body/transforms/{name}", "Transform3D:quaternion")
        frames = {(p[0], c[0]) for p, c in zip(joint_columns(rrd, f"/body/transforms/{name}", "Transform3D:parent_frame"),
                                                 joint_columns(rrd, f"/body/transforms/{name}", "Transform3D:child_frame"))}
        assert frames == {(joint.parent_link, joint.child_link)}, (name, frames)
        # Angle and transform are paired by their time, not by their place in the file: a loaded
        # suite twice lost the end of one entity's stream and not the other's (2271 transforms for
        # 2272 angles; 2245 for 2202: the batch the body had not flushed yet when it stopped).
        both = sorted(measured.keys() & quaternions.keys())
        assert len(both) > 100 and len(both) >= 0.9 * max(len(measured), len(quaternions)), (name, len(both))
        q = np.array([quaternions[t][0] for t in both])
        angles = 2 * np.arctan2(q[:, :3] @ np.array(joint.axis), q[:, 3])
        assert np.allclose(angles, [measured[t][0] for t in both], atol=1e-5), name


def test_small_live_run_learns_recognises_regenerates_and_matches_offline(tmp_path, endpoint):
    run_dir = tmp_path / "run"
    proc = CilProcess("launch", str(small_config(tmp_path, endpoint)), "--out", str(run_dir))
    try:
        assert proc.wait(200) == 0, proc.output
    finally:
        proc.kill()
    assert not foreign_lines(proc.lines), proc.output
    assert any(re.fullmatch(r"fold1: accuracy .* \(fold 1/1\)", line) for line in proc.lines), proc.output
    for name in ("report.md", "results.json", "fig4_scores.png", "recording.rrd"):
        assert any(line.endswith(str(run_dir / name)) or f"{run_dir / name}  (open" in line for line in proc.lines), name
    live = json.loads((run_dir / "results.json").read_text())
    fold = live["folds"][0]
    assert fold["accuracy"] == 1.0 and fold["n_test"] == len(ACTIONS) * PER_ACTION // FOLDS
    assert live["regeneration_success_rate"] == 1.0
    assert set(fold["regeneration"]) == {"anger", "unhappiness", "love"}
    table = default_lesson()
    assert_opaque([r["command_id"] for r in fold["regeneration"].values()],
                  [(c, next(e.effect for e in table.concept if e.name == c)) for c in fold["regeneration"]])
    assert {k: v for k, v in fold["prototypes_per_concept"].items() if v} and fold["ltm_size"] >= 1
    for name in ("report.md", "fig4_scores.png", "fig5_protosymbols.png", "memory/CURRENT", "memory-fold1.npz",
                 "recording.rrd"):
        assert (run_dir / name).stat().st_size > 0, name

    # the same demonstrations learned offline, in the same order, give the same memory
    dataset = record_dataset(per_action=PER_ACTION, seed=0, lesson=subset_table())
    plan = fold_plan(dataset.action, FOLDS, 0)[0]
    offline = run_fold(0, [(dataset.sequences[i], dataset.effect[i]) for i in plan.train_order],
                       [(dataset.sequences[i], dataset.effect[i]) for i in plan.test],
                       MemoryParams().model_dump(mode="json"), 0)
    assert fold["scores"] == offline["scores"]
    assert (fold["wm_size"], fold["ltm_size"], fold["accuracy"]) == (
        offline["wm_size"], offline["ltm_size"], offline["accuracy"])
    assert {table.entry_for_effect(e).name: n for e, n in offline["prototypes_per_effect"].items()} == {
        c: n for c, n in fold["prototypes_per_concept"].items() if c in {"anger", "unhappiness", "love"}}

    # what the recording holds: memory, body and perception streams
    rows = entity_rows(run_dir / "recording.rrd")
    assert rows["/memory/score"] == len(ACTIONS) * PER_ACTION  # every demonstration scored once
    # the NAO itself: its URDF model once, every measured joint's transform per logged state
    assert any(e.startswith("/body/nao/visual_geometries/RForeArm") for e in rows), sorted(rows)
    assert_model_follows_measured_angles(run_dir / "recording.rrd")
    for entity in ("/memory/size/wm", "/memory/size/ltm", "/memory/graph", "/body/hand",
                   "/body/joints/RShoulderPitch", "/perception/view", "/perception/crop",
                   "/memory/generated/angry/RElbowRoll", "/memory/prototypes/fold1/angry/p0/RElbowRoll"):
        assert rows.get(entity, 0) > 0, (entity, sorted(rows))


async def test_attached_teacher_is_learned_too(tmp_path, endpoint):
    run_dir = tmp_path / "run"
    system = CilProcess("launch", str(small_config(tmp_path, endpoint, sink="off", teacher=False)),
                        "--out", str(run_dir))
    teacher = None
    client = Client(endpoint)
    client.bus.namespace = "small"
    try:
        system.wait_for("up: memory", 60)
        system.wait_for("up: perception", 60)
        teacher = CilProcess("attach", "cil.agents.teacher.agent:TeacherAgent", "--connect", endpoint, "--namespace",
                             "small", "--name", "teacher2", "--param", "per_action=2", "--param", "id_prefix=t2-",
                             "--param", "protocol=train_all", "--param", "announce_episodes=false",
                             "--param", f"actions={json.dumps(ACTIONS)}")
        assert await asyncio.to_thread(teacher.wait, 120) == 0, teacher.output
        snapshot: SnapshotReply = await client.bus.request(Keys.SNAPSHOT, Empty(), timeout=10)
        state: MemoryState = snapshot.state
        assert state.demonstrations == len(ACTIONS) * 2
        assert {c.effect for c in state.concepts} == {"angry", "unhappy", "love"}
        assert Path(snapshot.path).exists()
    finally:
        if teacher is not None:
            teacher.kill()
        system.signal(signal.SIGTERM)
        system.wait(15)
        await client.close()


async def test_a_second_teacher_waits_for_the_arm_and_every_lesson_keeps_its_effect(tmp_path, endpoint):
    """README's `cil attach ... --name teacher2` during a live run: the body lends the arm to one
    teacher at a time, so the two teachers' lessons alternate and never mix. When both guided it
    at once, a reaction to one lesson was filed under the other and the run fell to 66.7-70.4 %."""
    run_dir = tmp_path / "run"
    system = CilProcess("launch", str(small_config(tmp_path, endpoint, sink="off", human_timing=True)),
                        "--out", str(run_dir))
    client = Client(endpoint)
    client.bus.namespace = "small"
    labels: dict[str, EvalLabel] = {}
    scores: dict[str, RecognitionScore] = {}

    async def on_label(label: EvalLabel) -> None:
        labels[label.demo_id] = label

    async def on_score(score: RecognitionScore) -> None:
        scores.setdefault(score.demo_id, score)

    client.bus.subscribe(Keys.EVAL_LABELS, on_label)
    client.bus.subscribe(Keys.SCORES, on_score)
    teacher2 = None
    try:
        system.wait_for("up: teacher", STARTUP_S)
        teacher2 = CilProcess("-v", "attach", "cil.agents.teacher.agent:TeacherAgent", "--connect", endpoint,
                              "--namespace", "small", "--name", "teacher2", "--param", "per_action=2",
                              "--param", "id_prefix=t2-", "--param", "protocol=train_all",
                              "--param", "announce_episodes=false", "--param", f"actions={json.dumps(ACTIONS)}")
        assert await asyncio.to_thread(teacher2.wait, 300) == 0, teacher2.output
        assert await asyncio.to_thread(system.wait, 300) == 0, system.output
        await eventually(lambda: len(labels) == len(ACTIONS) * (PER_ACTION + 2) and set(labels) <= set(scores),
                         timeout=30, what="every lesson's label and score")
    finally:
        if teacher2 is not None:
            teacher2.kill()
        system.kill()
        await client.close()
    table = default_lesson()
    assert {i: (labels[i].action, scores[i].effect) for i in labels
            if scores[i].effect != table.effect_of(labels[i].action)} == {}  # each lesson perceived as given
    assert json.loads((run_dir / "results.json").read_text())["folds"][0]["accuracy"] == 1.0
    assert any(re.search(r"t2-\S+: waiting for the arm: teacher guides it", line) for line in teacher2.lines), \
        teacher2.output  # they did take turns
