"""The tally itself: scores in, counts out. Pure, so its tests need no bus."""

from cil.messages.memory import RecognitionScore
from tally.messages import ConceptTally, TallyState


class Tally:
    """Each demonstration counted once, by its latest score: a memory that resumes a run sends the
    score of a demonstration it learned before again."""

    def __init__(self) -> None:
        self._scores: dict[tuple[str, str], RecognitionScore] = {}

    def add(self, score: RecognitionScore) -> bool:
        """Count ``score``; False when it changes nothing (the same score again)."""
        key = (score.episode, score.demo_id)
        if self._scores.get(key) == score:
            return False
        self._scores[key] = score
        return True

    def state(self, concept: str | None = None) -> TallyState:
        """The tally of every concept, or of ``concept`` alone."""
        counts: dict[str, dict[str, int]] = {}
        unperceived = 0
        for score in self._scores.values():
            if score.effect is None:
                unperceived += 1
                continue
            if concept is not None and score.effect != concept:
                continue
            count = counts.setdefault(score.effect, dict(scored=0, right=0, wrong=0, learned=0))
            count["scored"] += 1
            count["right"] += score.score == 1
            count["wrong"] += score.score == -1
            count["learned"] += score.learned
        return TallyState(scored=len(self._scores), unperceived=unperceived,
                          concepts={name: ConceptTally(**counts[name]) for name in sorted(counts)})
