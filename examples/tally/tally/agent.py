"""The tally's agent: the memory's scores in, the tally out on its topic and its service."""

from cil.messages import Keys
from cil.messages.memory import RecognitionScore
from cil.runtime.agent import Agent
from tally.core import Tally
from tally.messages import GET, STATE, TallyRequest, TallyState


class TallyAgent(Agent):
    """Tallies the memory's scores per concept; attach it to a running system:
    ``cil attach tally.agent:TallyAgent --connect tcp/127.0.0.1:7447``."""

    publishes = (STATE,)
    subscribes = (Keys.SCORES,)
    serves = (GET,)

    async def setup(self) -> None:
        self.tally = Tally()
        # memory/scores is durable: the subscription first gets every score the memory still holds
        self.bus.subscribe(Keys.SCORES, self.on_score)
        self.bus.serve(GET, self.get)
        self.bus.publish(STATE, self.tally.state())

    async def on_score(self, score: RecognitionScore) -> None:
        if self.tally.add(score):
            self.bus.publish(STATE, self.tally.state())

    async def get(self, request: TallyRequest) -> TallyState:
        return self.tally.state(request.concept)
