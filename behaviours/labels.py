"""The effect label: what the robot perceives a reaction as, and files a demonstration under.

Declared once here: a lesson's effects must be labels a message on the bus can carry
(``cil.messages`` uses this type in every message that names an effect).
"""

from __future__ import annotations

from typing import Annotated

from pydantic import StringConstraints

#: Short, lower case, no spaces: ``angry``, ``love``, ``surprised``.
EffectLabel = Annotated[str, StringConstraints(pattern=r"^[a-z][a-z0-9_-]{0,31}$")]
