"""The paper's offline experiment on the concept memory: k-fold runs, results, report and figures.

Shared by `cil experiment` (offline, straight on the core) and the evaluator agent (the same
summary and figures from a live run's traffic), so neither the memory agent nor the evaluator
holds the other's code.
"""
