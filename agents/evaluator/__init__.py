"""Evaluation of a live run: the paper's figures and tables from what crossed the bus."""
