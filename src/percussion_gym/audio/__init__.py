"""Shaker sound from simulated impacts, audio features and a normalised similarity."""
