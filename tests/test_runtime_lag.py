"""The event-loop lag probe every agent runs (runtime.lag): its histogram's arithmetic, and the
probe on a real loop catching a callback that holds it."""

from __future__ import annotations

import asyncio
import time

import pytest

from cil.runtime.lag import LagHistogram, LagProbe


def test_percentiles_are_bucket_upper_bounds_never_above_the_maximum():
    histogram = LagHistogram()
    for _ in range(98):
        histogram.add(1.0)
    histogram.add(30.0)
    histogram.add(250.0)
    assert histogram.samples == 100
    assert 1.0 <= histogram.percentile_ms(0.5) < 1.19  # within a bucket, four to an octave
    assert 30.0 <= histogram.percentile_ms(0.99) < 35.7
    assert histogram.percentile_ms(1.0) == histogram.max_ms == 250.0
    figures = histogram.figures(0.05)
    assert (figures.samples, figures.max_ms, figures.period_ms) == (100, 250.0, 50.0)


def test_an_empty_histogram_and_extreme_lags():
    histogram = LagHistogram()
    assert histogram.percentile_ms(0.99) == 0.0
    histogram.add(0.0)
    assert histogram.percentile_ms(0.5) == 0.0  # the first bucket, capped by the maximum
    histogram.add(10 ** 7)  # hours: counted in the last bucket
    assert histogram.percentile_ms(1.0) == 10 ** 7
    assert len(histogram.counts) == len(LagHistogram().counts)  # fixed size whatever came


async def test_the_probe_sees_a_callback_that_holds_the_loop():
    probe = LagProbe(period_s=0.01)
    probe.start(asyncio.get_running_loop())
    try:
        await asyncio.sleep(0.3)
        quiet = probe.figures()
        time.sleep(0.2)  # blocks the loop: the tick due meanwhile runs about 0.2 s late
        await asyncio.sleep(0.05)
        held = probe.figures()
    finally:
        probe.stop()
    assert quiet.samples >= 10 and quiet.max_ms < 150
    assert held.samples > quiet.samples
    assert held.max_ms == pytest.approx(200, abs=100) and held.max_ms >= 180
    stopped = probe.figures().samples
    await asyncio.sleep(0.05)
    assert probe.figures().samples == stopped  # stopped: no more ticks
