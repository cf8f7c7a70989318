"""The sensor interface: from the world's ground truth to what each robot perceives.

A sensor type handles every robot that uses it, in one call per control step. It reports, for
each of its robots, which agents (robots, then movers) and which static obstacles it senses;
the observation built from that reading is all the robot's controller ever sees.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from mjnav.params import Param
from mjnav.registry import Registry
from mjnav.spec import SensorSpec
from mjnav.worlds.base import World


@dataclass(frozen=True)
class Snapshot:
    """Ground truth at one control step, as the sensors look at it."""

    time: float
    poses: np.ndarray  # (n, 3) robots
    velocities: np.ndarray  # (n, 2) robots
    agents: np.ndarray  # (n + m, 2) positions of robots, then movers
    agent_velocities: np.ndarray  # (n + m, 2)
    agent_headings: np.ndarray  # (n + m,) robots' yaw; NaN for movers
    agent_yaw_rates: np.ndarray  # (n + m,) robots' yaw rates; NaN for movers


@dataclass(frozen=True)
class Reading:
    """What the sensor's robots perceive: rows follow `Sensor.robots`."""

    agents: sparse.csr_array  # (k, n + m) bool: robot sensed agent j
    obstacles: list[np.ndarray]  # per robot: indices into world.obstacles


class Sensor(abc.ABC):
    """All the robots that use one sensor type. Subclasses declare PARAMS and what they NEED."""

    PARAMS: ClassVar[dict[str, Param]] = {}
    NEEDS: tuple[str, ...] = ()  # World methods beyond poses and velocities, e.g. ("cast_rays",)

    def __init__(self, robots: np.ndarray, specs: list[SensorSpec], seed: int = 0) -> None:
        self.robots = robots  # indices of this sensor's robots in the scenario
        self.radius = np.array([s.radius for s in specs])
        self.specs = specs
        self.seed = seed

    @abc.abstractmethod
    def sense(self, world: World, snap: Snapshot) -> Reading: ...


def in_range(positions: np.ndarray, radii: np.ndarray, agents: np.ndarray, own: np.ndarray) -> sparse.csr_array:
    """(k, n + m) sparse bool: robot `own[i]` at positions[i] has agent j within radii[i] (never itself).

    Two k-d trees, one over the sensing robots and one over the agents: O((n + m) log(n + m)) a step.
    """
    radii = np.asarray(radii, dtype=float)
    shape = (len(positions), len(agents))
    if len(positions) == 0 or len(agents) == 0:
        return rows_to_csr(np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64), shape)
    tree, reach = cKDTree(positions), float(radii.max())
    own = np.asarray(own)
    if positions.shape == agents.shape and np.array_equal(own, np.arange(len(own))) and np.array_equal(
            positions, agents):  # every robot senses and there are no movers: one tree, each pair once
        pairs = tree.query_pairs(reach, output_type="ndarray").astype(np.int64).reshape(-1, 2)
        offset = positions[pairs[:, 0]] - positions[pairs[:, 1]]
        gap = np.sqrt(np.einsum("ij,ij->i", offset, offset))
        rows, columns = np.concatenate([pairs[:, 0], pairs[:, 1]]), np.concatenate([pairs[:, 1], pairs[:, 0]])
        keep = np.concatenate([gap, gap]) <= radii[rows]
        return rows_to_csr(rows[keep], columns[keep], shape)
    near = tree.sparse_distance_matrix(cKDTree(agents), reach, output_type="ndarray")
    rows, columns = near["i"].astype(np.int64), near["j"].astype(np.int64)
    keep = (near["v"] <= radii[rows]) & (columns != own[rows])
    return rows_to_csr(rows[keep], columns[keep], shape)


def rows_to_csr(rows: np.ndarray, columns: np.ndarray, shape: tuple[int, int]) -> sparse.csr_array:
    """A sparse bool matrix with True at (rows, columns), each pair given at most once; columns sorted
    within each row. Built from its index arrays: scipy's (row, column) constructor costs three times more."""
    order = np.lexsort((columns, rows))
    indptr = np.zeros(shape[0] + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=shape[0]), out=indptr[1:])
    matrix = sparse.csr_array((np.ones(len(rows), dtype=bool), np.asarray(columns, dtype=np.int64)[order], indptr),
                              shape=shape)
    matrix.has_sorted_indices = True
    return matrix


SENSORS: Registry[Sensor] = Registry("sensor", "mjnav.sensors")
register = SENSORS.register
