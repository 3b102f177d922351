"""The tally's own message, topic and service: defined here, used like cil's own."""

from pydantic import Field

from cil.runtime.schemas import Delivery, Message, Service, Topic


class ConceptTally(Message):
    """What the memory's scores say of one concept so far."""

    scored: int = Field(ge=0, description="demonstrations of this concept the memory scored")
    right: int = Field(ge=0, description="recognised as this concept before being learned (score +1)")
    wrong: int = Field(ge=0, description="recognised as another concept, or as none (score -1)")
    learned: int = Field(ge=0, description="learned after being scored (the others were held out)")


class TallyState(Message):
    """The tally of every demonstration scored so far, per concept (its effect)."""

    scored: int = Field(ge=0, description="demonstrations scored")
    unperceived: int = Field(ge=0, description="scored without an effect (score 0): no concept to count them under")
    concepts: dict[str, ConceptTally] = Field(default_factory=dict)


class TallyRequest(Message):
    """What to tally: one concept, or every one."""

    concept: str | None = Field(default=None, description="only this concept (none: every concept)")


STATE = Topic("tally/state", TallyState, Delivery.LATEST, 1, "the tally after each score", durable=True)
GET = Service("tally/get", TallyRequest, TallyState, "the tally now, of every concept or one")
