"""Sensor registry: sensors are chosen by the `type` attribute of <sensor>."""

from __future__ import annotations

from mjnav.registry import Registry
from mjnav.sensors.base import Reading, Sensor, Snapshot

SENSORS: Registry[Sensor] = Registry("sensor", "mjnav.sensors")
register = SENSORS.register

# Register the built-in sensors.
from mjnav.sensors import line_of_sight, range  # noqa: E402,F401

__all__ = ["SENSORS", "Reading", "Sensor", "Snapshot", "register"]
