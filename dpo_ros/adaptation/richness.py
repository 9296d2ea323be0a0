"""How much a batch's states move through the δ-MDP's grid: the persistent-excitation level of a batch.

A robot orbiting its goal under one policy repeats the same few states: the compass, gyro and velocity
readings are constant, only the magnetometer turns. From such a batch no update can tell any policy from the
one that ran it. This is the persistent-excitation condition of adaptive control: the smallest singular
value of the centred regressors, here the states over the dimensions the grid resolves (more than one bin),
each in units of its bin width, divided by √n — the standard deviation of the batch along its flattest
direction, in cells.

Measured on the robot (factory θ, seed 100, 10 × 200 steps): 0.32–0.52 on every healthy batch and under
±20° faults, episodic or continuous; 0.10–0.14 on the first batch of a ±35° continuous run (the approach,
then the orbit) and ≤ 0.03 once it orbits. Two criteria tried first fail: the same quantity over [s, a]
(a = θ s is linear in s wherever no action saturates, so it is ≈ 0 on every batch of a linear policy), and
the share of samples in cells holding distinct actions (0.41 on an orbit once an update had given the
magnetometer, which still turns, some weight: distinct actions of one policy that all lead round the orbit).
"""
from __future__ import annotations

import numpy as np

from ..core import StateGrid


def excitation_level(states: np.ndarray, grid: StateGrid) -> float:
    """Smallest singular value of the centred states / √n, over the grid's resolved dimensions, in bin widths."""
    width = (grid.high - grid.low) / grid.bins
    resolved = (grid.bins > 1) & (width > 0)
    if not resolved.any() or len(states) < 2:
        return 0.0
    x = (states[:, resolved] - states[:, resolved].mean(axis=0)) / width[resolved]
    return float(np.linalg.svd(x, compute_uv=False).min() / np.sqrt(len(x)))
