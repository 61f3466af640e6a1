"""Figures and text: plots of runs, pulses and sweeps, and the paper report."""
