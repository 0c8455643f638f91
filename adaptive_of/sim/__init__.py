"""Simulation: runs of the continuous, discrete and C loops as trajectories, their summaries and figures."""
