"""The column table of a world's devices or props (:class:`DeviceArrays`): the world's own live views and the
sealed copies MAP-track agents get share this one type, so it lives below both the simulator and the agent API
(an agent host process imports it without the simulator)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class DeviceArrays:
    """Column arrays of devices (or props). The world's own tables are live views of its state (xy / yaw /
    height / knocked move); agents get sealed copies with read-only arrays (wzbench.privileged)."""

    ids: np.ndarray
    types: np.ndarray  # str: device type, or prop kind
    xy: np.ndarray
    yaw: np.ndarray
    length: np.ndarray
    width: np.ndarray
    height: np.ndarray
    knocked: np.ndarray
    blueprints: np.ndarray
    classes: np.ndarray  # "static" | "pedestrian"

    def __len__(self) -> int:
        return len(self.ids)
