"""Replication of "Reinforcement Learning Aided Secure UAV Communications against Roaming
Adversaries": tabular Q-learning of a UAV trajectory under a random-walking eavesdropper."""

__version__ = "0.1.0"
