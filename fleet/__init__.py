"""What a fleet of robots shares: moving what one robot knows to another (`cil transfer`).

An application package (it may import ``cil.messages`` and the runtime, never an agent): the
command registers itself with ``cil`` through the entry-point group ``cil.commands``.
"""
