"""A run's bookkeeping, as the paper reports it: per-fold results, Tables II-III, report.md and figures.

Shared by whoever turns the memory's results into the paper's numbers: the live run's evaluator
and fleet coordinator (from the bus traffic), and the offline experiment (``cil experiment``,
straight on the memory core), so all of them write the same files with the same keys. Pure
bookkeeping over results: it imports no agent, and no agent's core.
"""
