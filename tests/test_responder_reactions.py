"""The third agent's reactions follow Table I; optional mistakes are seeded and counted."""

from __future__ import annotations

from collections import Counter

import pytest

from cil.agents.responder.reactions import ReactionErrors, Reactor, all_reactions, reaction_for
from cil.behaviours.lesson import default_lesson

TABLE_I = {
    "strike_right": ("face", "angry"),
    "strike_left": ("face", "angry"),
    "hit_head": ("face", "unhappy"),
    "hit_chest": ("face", "unhappy"),
    "fist_up_down": ("face", "happy"),
    "heart_sign": ("caress", None),
    "air_kiss": ("caress", None),
    "caress_face": ("caress", None),
    "cut_through": ("face", "disgusted"),
}


@pytest.mark.parametrize("action", TABLE_I)
def test_reactions_follow_table_i(action: str) -> None:
    table = default_lesson()
    assert reaction_for(action, table) == TABLE_I[action]
    assert Reactor(table).react(action) == TABLE_I[action]


def test_unknown_action_is_named() -> None:
    with pytest.raises(KeyError, match="unknown action 'wave'"):
        reaction_for("wave", default_lesson())


def test_every_distinct_reaction_is_listed_once() -> None:
    assert set(all_reactions(default_lesson())) == set(TABLE_I.values())
    assert len(all_reactions(default_lesson())) == 5


def test_error_rate_gives_wrong_and_missing_reactions_at_the_set_rates() -> None:
    reactor = Reactor(default_lesson(), ReactionErrors(error_rate=0.2, missing_share=0.5, seed=1))
    outcomes = Counter()
    for _ in range(4000):
        reaction = reactor.react("hit_head")
        outcomes["missing" if reaction is None else "right" if reaction == TABLE_I["hit_head"] else "wrong"] += 1
    assert outcomes["right"] / 4000 == pytest.approx(0.8, abs=0.03)
    assert outcomes["missing"] / 4000 == pytest.approx(0.1, abs=0.02)
    assert outcomes["wrong"] / 4000 == pytest.approx(0.1, abs=0.02)


def test_errors_are_deterministic_given_the_seed() -> None:
    def run(seed: int) -> list:
        reactor = Reactor(default_lesson(), ReactionErrors(error_rate=0.5, seed=seed))
        return [reactor.react(a) for a in TABLE_I for _ in range(5)]

    assert run(3) == run(3) and run(3) != run(4)


def test_rates_out_of_range_are_refused() -> None:
    with pytest.raises(ValueError, match=r"error_rate must be in \[0, 1\]"):
        ReactionErrors(error_rate=1.5)


def test_reaction_delay_is_a_validated_range() -> None:
    from cil.agents.responder.agent import ResponderAgent

    assert ResponderAgent.Params().delay_s == (0.3, 1.2)  # a human's reaction time by default
    assert ResponderAgent.Params(delay_s=(0, 0)).delay_s == (0, 0)  # at once, for speed
    with pytest.raises(ValueError, match=r"delay_s must be \[low, high\] with 0 <= low <= high"):
        ResponderAgent.Params(delay_s=(1.0, 0.5))
    with pytest.raises(ValueError, match="delay_s"):
        ResponderAgent.Params(delay_s=(-0.1, 0.5))
