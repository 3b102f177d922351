"""Demonstrations cut from the joint-state stream are exactly the frames between the marks."""

from __future__ import annotations

import numpy as np
import pytest

from cil.signals.segmenter import DemoSegmenter, SegmenterParams
from cil.behaviours.lesson import default_lesson
from cil.behaviours.gestures import draw_variation
from cil.sim.nao import NaoSim
from cil.sim.recording import demo_rng, record_demonstration

TABLE_I = default_lesson()
G = TABLE_I.gesture_of  # an action's gesture in Table I

RATE_HZ = 50.0


def stream(n: int, start_seq: int = 0, rng_seed: int = 0) -> list[tuple[float, int, np.ndarray]]:
    """n joint-state samples at 50 Hz: (stamp, seq, positions (4,))."""
    positions = np.random.default_rng(rng_seed).normal(size=(n, 4))
    return [((start_seq + k) / RATE_HZ, start_seq + k, positions[k]) for k in range(n)]


def expected(samples, begin: float, end: float) -> np.ndarray:
    return np.array([p for stamp, _, p in samples if begin <= stamp <= end])


def test_marks_on_time_give_exactly_the_recorded_frames() -> None:
    samples = stream(300)
    seg = DemoSegmenter()
    begin, end = samples[50][0], samples[180][0]
    done = []
    for stamp, seq, pos in samples:
        if seq == 50:
            seg.begin("d1", begin)
        done += seg.feed_joint_state(stamp, seq, pos)
        if seq == 180:
            result = seg.end("d1", end)
            assert result is not None  # the frame stamped at the end is in: nothing more is due
            done.append(result)
    assert len(done) == 1
    assert np.array_equal(done[0].frames, expected(samples, begin, end))
    assert list(done[0].seqs) == list(range(50, 181)) and not done[0].truncated


@pytest.mark.parametrize("begin_delay, end_delay", [(0, 0), (5, 5), (20, -10), (-3, 12), (40, -30)])
def test_marks_arriving_early_or_late_change_nothing(begin_delay: int, end_delay: int) -> None:
    """Delays in frames: positive = the mark arrives after that many more frames."""
    samples = stream(400, rng_seed=1)
    b, e = 100, 250
    begin, end = samples[b][0], samples[e][0]
    seg, done = DemoSegmenter(), []
    for stamp, seq, pos in samples:
        if seq == b + begin_delay:
            seg.begin("demo", begin)
        if seq == e + end_delay:
            result = seg.end("demo", end)
            done += [result] if result else []
        done += seg.feed_joint_state(stamp, seq, pos)
    assert len(done) == 1
    assert np.array_equal(done[0].frames, expected(samples, begin, end))
    assert np.array_equal(done[0].stamps, [s for s, _, _ in samples[b : e + 1]])


def test_end_after_the_frames_completes_at_once() -> None:
    samples = stream(100)
    seg = DemoSegmenter()
    seg.begin(7, samples[10][0])
    for s in samples:
        seg.feed_joint_state(*s)
    segment = seg.end(7, samples[60][0])
    assert segment is not None and segment.demo_id == 7 and len(segment.frames) == 51


def test_consecutive_and_overlapping_demos_have_their_own_frames() -> None:
    samples = stream(500, rng_seed=2)
    seg, done = DemoSegmenter(), []
    marks = {40: ("begin", "a", 40), 140: ("end", "a", 140), 120: ("begin", "b", 120), 300: ("end", "b", 300)}
    for stamp, seq, pos in samples:
        if seq in marks:
            kind, demo, at = marks[seq]
            if kind == "begin":
                seg.begin(demo, samples[at][0])
            else:
                result = seg.end(demo, samples[at][0])
                done += [result] if result else []
        done += seg.feed_joint_state(stamp, seq, pos)
    by_id = {s.demo_id: s for s in done}
    assert np.array_equal(by_id["a"].frames, expected(samples, samples[40][0], samples[140][0]))
    assert np.array_equal(by_id["b"].frames, expected(samples, samples[120][0], samples[300][0]))
    assert seg.open_demos == ()


def test_flush_completes_a_demo_when_the_stream_stops() -> None:
    samples = stream(60)
    seg = DemoSegmenter()
    seg.begin("x", samples[5][0])
    for s in samples:
        seg.feed_joint_state(*s)
    assert seg.end("x", samples[59][0] + 1.0) is None  # frames up to the end may still come
    (segment,) = seg.flush()
    assert len(segment.frames) == 55 and seg.open_demos == ()


def test_the_frame_stamped_at_the_end_completes_the_demo() -> None:
    samples = stream(60)
    seg = DemoSegmenter()
    seg.begin("x", samples[5][0])
    done = [s for sample in samples for s in seg.feed_joint_state(*sample)]
    assert done == []
    segment = seg.end("x", samples[59][0])  # the last frame is the end: nothing more is due
    assert segment is not None and len(segment.frames) == 55


def test_duplicate_and_stale_samples_are_dropped() -> None:
    samples = stream(30)
    seg = DemoSegmenter()
    seg.begin("x", 0.0)
    for s in samples[:20]:
        seg.feed_joint_state(*s)
    seg.feed_joint_state(*samples[15])  # a duplicate
    for s in samples[20:]:
        seg.feed_joint_state(*s)
    segment = seg.end("x", samples[28][0])
    assert segment is not None and list(segment.seqs) == list(range(29)) and seg.dropped_samples == 1


def test_a_restarted_publisher_is_followed() -> None:
    seg = DemoSegmenter()
    seg.begin("x", 0.0)
    for s in stream(10):
        seg.feed_joint_state(*s)
    for stamp, seq, pos in stream(10, rng_seed=1):  # numbering starts again, time goes on
        seg.feed_joint_state(stamp + 1.0, seq, pos)
    segment = seg.end("x", 1.1)
    assert segment is not None and len(segment.frames) == 16 and seg.dropped_samples == 0


def test_a_begin_later_than_the_history_reaches_is_flagged_truncated() -> None:
    samples = stream(100)
    seg = DemoSegmenter(SegmenterParams(history_frames=20))
    for s in samples[:60]:
        seg.feed_joint_state(*s)
    seg.begin("late", samples[10][0])  # frames 10..39 have left the buffer
    for s in samples[60:]:
        seg.feed_joint_state(*s)
    segment = seg.end("late", samples[80][0])
    assert segment is not None and segment.truncated and segment.seqs[0] == 40


def test_mark_errors_are_named() -> None:
    seg = DemoSegmenter()
    with pytest.raises(ValueError, match="'nope' is not open"):
        seg.end("nope", 1.0)
    seg.begin("a", 1.0)
    with pytest.raises(ValueError, match="'a' is already open"):
        seg.begin("a", 2.0)
    with pytest.raises(ValueError, match="before it began"):
        seg.end("a", 0.5)
    seg.feed_joint_state(0.0, 0, [0.0] * 4)
    with pytest.raises(ValueError, match="3 positions, the stream has 4"):
        seg.feed_joint_state(0.02, 1, [0.0] * 3)


def test_recorded_demonstrations_come_back_frame_for_frame() -> None:
    """Three demonstrations recorded in the simulator, streamed between idle frames, with each
    mark arriving up to 4 frames early or late, are segmented back to the recorded arrays."""
    actions = ("hit_head", "heart_sign", "cut_through")
    with NaoSim() as sim:
        recorded = [record_demonstration(sim, G(a), draw_variation(G(a), demo_rng(9, a, 0))) for a in actions]
    rows, marks = [], {}  # marks: arrival seq -> [(kind, demo id, stamp)]
    rng = np.random.default_rng(0)
    for demo_id, frames in zip(actions, recorded):
        rows.extend(np.repeat(frames[:1], 15, axis=0))
        for kind, at in (("begin", len(rows)), ("end", len(rows) + len(frames) - 1)):
            arrival = at + int(rng.integers(-4, 5))
            marks.setdefault(arrival, []).append((kind, demo_id, at / RATE_HZ))
        rows.extend(frames)
    rows.extend(np.repeat(recorded[-1][-1:], 10, axis=0))
    seg, done = DemoSegmenter(), []
    for seq, row in enumerate(rows):
        for kind, demo_id, stamp in marks.get(seq, []):
            if kind == "begin":
                seg.begin(demo_id, stamp)
            elif (result := seg.end(demo_id, stamp)) is not None:
                done.append(result)
        done += seg.feed_joint_state(seq / RATE_HZ, seq, row)
    assert [s.demo_id for s in done] == list(actions)
    for segment, frames in zip(done, recorded):
        assert np.array_equal(segment.frames, frames)
