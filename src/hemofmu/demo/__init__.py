"""Scenarios run end to end: the paper's figures and the experiments of the demo report."""
