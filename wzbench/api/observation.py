"""What an agent receives each decision: sensor id -> (frame, data), as the CARLA leaderboard's input_data."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any


class Observation(Mapping):
    """Sensor id -> (frame, data), plus the tick's `frame` and `timestamp` (s)."""

    __slots__ = ("frame", "timestamp", "_data")

    def __init__(self, frame: int, timestamp: float, data: dict[str, tuple[int, Any]]):
        self.frame = frame
        self.timestamp = timestamp
        self._data = data

    def __getitem__(self, key):
        return self._data[key]

    def __iter__(self):
        return iter(self._data)

    def __len__(self):
        return len(self._data)

    def __repr__(self):
        return f"Observation(frame={self.frame}, timestamp={self.timestamp:.2f}, sensors={list(self._data)})"
