"""The tally's counting, without a bus."""

from cil.messages.memory import RecognitionScore
from tally.core import Tally
from tally.messages import ConceptTally


def score(demo_id: str, effect: str | None, predicted: str | None, learned: bool = True) -> RecognitionScore:
    value = 0 if effect is None else (1 if predicted == effect else -1)
    return RecognitionScore(demo_id=demo_id, predicted=predicted, effect=effect, score=value,
                            log_likelihood=None, learned=learned)


def test_scores_are_tallied_per_concept():
    tally = Tally()
    for s in (score("d1", "anger", "anger"), score("d2", "anger", "love"), score("d3", "love", "love", learned=False),
              score("d4", None, "love")):
        assert tally.add(s)
    state = tally.state()
    assert (state.scored, state.unperceived) == (4, 1)
    assert state.concepts == {"anger": ConceptTally(scored=2, right=1, wrong=1, learned=2),
                              "love": ConceptTally(scored=1, right=1, wrong=0, learned=0)}
    assert list(tally.state("love").concepts) == ["love"]
    assert tally.state("disgust").concepts == {}


def test_a_demonstration_is_counted_once_by_its_latest_score():
    tally = Tally()
    assert tally.add(score("d1", "anger", "love"))
    assert not tally.add(score("d1", "anger", "love"))  # sent again (a resumed memory): nothing changes
    assert tally.add(score("d1", "anger", "anger"))
    assert tally.state().concepts == {"anger": ConceptTally(scored=1, right=1, wrong=0, learned=1)}
