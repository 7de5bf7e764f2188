"""Experiments: parameters, scenarios, assembling a run, metrics, runs, sweeps, comparisons and the reproduction."""
