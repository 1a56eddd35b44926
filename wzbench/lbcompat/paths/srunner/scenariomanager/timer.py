"""GameTime (wzbench stand-in): simulation time and frame of the current decision."""
from __future__ import annotations

import datetime

from wzbench.lbcompat.world import WORLD


class GameTime:
    @staticmethod
    def get_time() -> float:
        return WORLD.time

    @staticmethod
    def get_frame() -> int:
        return WORLD.frame

    @staticmethod
    def get_wallclocktime():
        return datetime.datetime.now()
