"""Orchestration: configs, training loops, evaluation, sweeps and plots."""
