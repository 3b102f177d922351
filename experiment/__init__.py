"""The paper's offline experiment on the concept memory: k-fold runs, baselines, condition grids.

A tool, as the benchmarks are: it runs the memory core straight (no bus) and writes the same
results, report and figures as a live run through ``cil.evaluation``. It may import agents'
cores; no agent imports it.
"""

#: The baselines' names (``cil.experiment.baselines.BASELINES`` in this order), here so that the
#: command line checks ``--baselines`` without loading hmmlearn, sklearn and scipy (2 s).
BASELINE_NAMES = ("no_consolidation", "hmm_per_concept", "dtw_1nn")
