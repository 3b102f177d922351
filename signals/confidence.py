"""One confidence for every nearest-neighbour decision the agents make.

Eigenfaces (expressions) and DTW (actions) both pick the class nearest to what they observe.
How sure that pick is shows in how much nearer it is than the best other class, so both report
the same relative margin and a threshold means the same thing for either.
"""

from __future__ import annotations


def margin_confidence(best: float, runner_up: float) -> float:
    """(runner_up - best) / (runner_up + best), in [0, 1]: 0 for a tie, 1 for an exact match.

    `best` is the distance to the chosen class, `runner_up` to the nearest other class.
    """
    if best < 0 or runner_up < best:
        raise ValueError(f"need 0 <= best <= runner_up, got best={best}, runner_up={runner_up}")
    total = best + runner_up
    return float((runner_up - best) / total) if total > 0 else 0.0
