"""Simulation results: summary, trajectories, stored files."""
