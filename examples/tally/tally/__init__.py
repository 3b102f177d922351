"""A tally of a cil memory's scores per concept: an agent that attaches to a running system."""
