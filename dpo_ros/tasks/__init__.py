"""Vectorised numpy tasks of the thesis experiments."""
