"""Scripted agents for the `wave dagger` tests: holds its heading at 6 m/s, so it leaves any shifted option."""
from __future__ import annotations

from wzbench.api import BaseAgent
from wzbench.control import Control


class StraightAgent(BaseAgent):
    def run_step(self, obs, timestamp):
        speed = obs["speed"][1]["speed"]
        return Control(throttle=0.6 if speed < 6.0 else 0.0, steer=0.0, brake=0.0)


class StopAgent(BaseAgent):
    """Drives straight for 4 s, then brakes for good: a rollout of it gets stuck."""

    def run_step(self, obs, timestamp):
        if timestamp >= 4.0:
            return Control(throttle=0.0, steer=0.0, brake=1.0)
        return Control(throttle=0.5, steer=0.0, brake=0.0)
