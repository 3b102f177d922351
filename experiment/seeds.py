"""Which seeds tune and which seeds report: kept apart, so no reported figure was fitted to its data.

A seed fixes the teacher's recorded demonstrations (``sim.recording.record_dataset``), the fold
split, the learning order and the memory's own sampling. The defaults of ``MemoryParams``
(``merge_tolerance``, ``min_covar``, ...) are chosen on ``TUNING_SEEDS`` only; README and
docs/results.md report the mean +- std over ``REPORTED_SEEDS`` x 5 folds. A test checks that the
two never meet and that the published figures name the reported seeds.
"""

from __future__ import annotations

#: Seeds the defaults are chosen on; never reported.
TUNING_SEEDS: tuple[int, ...] = (100, 101, 102, 103, 104)
#: Seeds every published figure is the mean +- std over (x 5 folds each).
REPORTED_SEEDS: tuple[int, ...] = (0, 1, 2, 3, 4)
