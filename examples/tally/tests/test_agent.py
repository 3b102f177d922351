"""The tally agent on a real Zenoh router, with cil's pytest plugin (cil.testing): the test's client
plays the memory, publishing scores, and reads the tally from the agent's topic and service."""

import pytest

from cil.messages import Keys
from cil.testing import assert_responsive
from tally.agent import TallyAgent
from tally.messages import GET, STATE, ConceptTally, TallyRequest
from test_core import score


@pytest.mark.asyncio
@pytest.mark.parametrize("where", ["loop", "process"])
async def test_the_tally_counts_the_scores_before_and_after_it_came_up(cil_agents, cil_client, where):
    cil_client.publish(Keys.SCORES, score("d1", "anger", "anger"))  # before the tally is up: held in the cache
    await cil_client.drained()
    states = cil_client.subscribe(STATE)
    start = cil_agents.start if where == "loop" else cil_agents.spawn
    await start(TallyAgent, "tally")
    for s in (score("d2", "anger", "love"), score("d3", "love", "love", learned=False)):
        cil_client.publish(Keys.SCORES, s)
    state = await states.until(lambda state: state.scored == 3, timeout=20)
    assert state.concepts == {"anger": ConceptTally(scored=2, right=1, wrong=1, learned=2),
                              "love": ConceptTally(scored=1, right=1, wrong=0, learned=0)}
    assert await cil_client.call(GET, TallyRequest()) == state
    love = await cil_client.call(GET, TallyRequest(concept="love"))
    assert love.concepts == {"love": state.concepts["love"]}
    assert_responsive(await cil_agents.lag())
