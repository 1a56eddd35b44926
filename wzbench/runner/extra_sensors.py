"""The radar and OpenDRIVE-map sensors of an agent's suite (the others: wzbench.runner.observe, wzbench.sensors).

``ExtraSensors(specs, layout, seed).read(world, frame, timestamp) -> {sensor id: data}`` holds only the sensors
with a reading this tick: every radar each tick (wzbench.sensors.radar), ``sensor.opendrive_map`` on its first
tick and then once more than ``1 / reading_frequency`` s have passed since its last reading (the leaderboard's
OpenDriveMapReader), as ``{"opendrive": <the layout's OpenDRIVE text>}`` (wzbench.scenarios.opendrive).
"""
from __future__ import annotations

from wzbench.api.sensors import OPENDRIVE_MAP, RADAR, SensorSpec


class ExtraSensors:
    def __init__(self, specs: list[SensorSpec], layout, seed: int):
        from wzbench.sensors.radar import Radar

        self.layout = layout
        self.radars = {s.id: Radar(s, seed + 104729 * k) for k, s in enumerate(specs) if s.type == RADAR}
        self.maps = {s.id: float(s.params.get("reading_frequency", 1.0)) for s in specs if s.type == OPENDRIVE_MAP}
        self._last: dict[str, float] = {}
        self._text: str | None = None

    def __bool__(self) -> bool:
        return bool(self.radars or self.maps)

    def read(self, world, frame: int, timestamp: float) -> dict:
        out = {sid: r.measure(world, frame) for sid, r in self.radars.items()}
        for sid, hz in self.maps.items():
            last = self._last.get(sid)
            if last is None or timestamp - last > 1.0 / hz:
                if self._text is None:
                    from wzbench.scenarios.opendrive import xodr_text

                    self._text = xodr_text(self.layout)
                out[sid] = {"opendrive": self._text}
                self._last[sid] = timestamp
        return out
