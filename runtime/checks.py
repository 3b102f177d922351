"""What an agent class finds wrong with its params before any agent starts (`cil launch --check`).

A ``Params`` model checks each field on its own (type, range, pattern). An agent class may look
further in its ``check`` classmethod: at the files its params name and what those hold (a concept
table naming an action nobody can perform, a recording of joints the body does not take). The
launcher runs every configured agent's check before it starts any agent, and refuses the run with
the file, the field and the fix; without it, such an agent crashed in its setup, was restarted
until its restarts ran out, and the run failed minutes later for a reason one could read at once.

A check must be quick and import no robot, vision or learning library: it runs in the launcher's
process (``runtime.config.parse_config``) and again in the agent's before its setup.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Problem:
    """One thing that stops an agent's params from working."""

    field: str  #: where, as a dotted path inside the agent's params (``seed``, ``exchange.0``)
    what: str  #: what is wrong, naming the file or value at fault
    fix: str  #: what to do about it

    def describe(self, where: str) -> str:
        """Two lines: ``<where>.params.<field>: <what>`` and the fix under it."""
        return f"{where}.params.{self.field}: {self.what}\n    fix: {self.fix}"


class ProblemsFound(ValueError):
    """An agent was asked to start with params its class's check refuses."""

    def __init__(self, where: str, problems: list[Problem]) -> None:
        self.problems = problems
        super().__init__("\n".join(problem.describe(where) for problem in problems))
