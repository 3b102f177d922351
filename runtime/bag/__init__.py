"""Record the bus to MCAP files, replay them, and describe them (`cil record`, `cil replay`, `cil bag info`).

Framework code: it knows no concrete agent. Which keys exist, their message models and their
delivery policies come from the system's catalog (``runtime.catalog``: the configured classes'
declarations, and what live agents announce); a recording holds one MCAP channel per key
expression seen, with the message model's JSON Schema as its schema, the key's policy in its
metadata, and the payload bytes exactly as they were sent.
"""
