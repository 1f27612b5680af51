"""Analyses of the linearised loop: eigenvalues, the critical-speed search, sweeps and loci,
time responses, and verdicts from signals (observe, records)."""
