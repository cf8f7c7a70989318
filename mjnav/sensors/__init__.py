"""Sensor registry: sensors are chosen by the `type` attribute of <sensor>."""

from __future__ import annotations

# Register the built-in sensors.
from mjnav.sensors import line_of_sight, range  # noqa: F401
from mjnav.sensors.base import SENSORS, Reading, Sensor, Snapshot, register

__all__ = ["SENSORS", "Reading", "Sensor", "Snapshot", "register"]
